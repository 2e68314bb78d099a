"""Fonts for drawing instruction text in its own script (Noto, from Debian's fonts-noto-core).

Pillow lays out Telugu, Tamil and Malayalam correctly only with its Raqm layout engine (complex
script shaping: conjuncts, vowel signs); both are checked here, with a message that says how to
install what is missing.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

from PIL import ImageFont, features

from pipeline.core.errors import PipelineError
from pipeline.language.lexicon import Lexicon, default_lexicon

FONT_DIRS = (Path("/usr/share/fonts/truetype/noto"), Path("/usr/share/fonts/noto"))
INSTALL_HINT = "install Debian's fonts-noto-core (`apt-get install fonts-noto-core`; .ci/setup does it)"


class FontError(PipelineError, RuntimeError):
    """A font or the text layout engine needed to draw a script is missing."""


def font_file(script: str) -> Path:
    """The Noto Sans font file for ``script`` (the lexicon's script names: Latin, Telugu, ...)."""
    name = "NotoSans-Regular.ttf" if script == "Latin" else f"NotoSans{script}-Regular.ttf"
    for folder in FONT_DIRS:
        if (folder / name).exists():
            return folder / name
    raise FontError(f"no font {name} for {script} script in {', '.join(map(str, FONT_DIRS))}; {INSTALL_HINT}")


def missing_fonts(lexicon: Lexicon | None = None) -> list[str]:
    """The problems drawing the lexicon's scripts would meet: a font missing per script, or Raqm."""
    lexicon = lexicon or default_lexicon()
    problems = [] if features.check("raqm") else ["Pillow was built without Raqm"]
    for script in dict.fromkeys(lexicon.scripts.values()):
        try:
            font_file(script)
        except FontError as error:
            problems.append(str(error))
    return problems


@cache
def font_for(language: str, size: int = 16, lexicon: Lexicon | None = None) -> ImageFont.FreeTypeFont:
    """A font that draws ``language``'s script, with complex-script shaping."""
    lexicon = lexicon or default_lexicon()
    if not features.check("raqm"):
        raise FontError("Pillow was built without Raqm, so Indic scripts would be laid out wrong")
    script = lexicon.script(language)
    return ImageFont.truetype(str(font_file(script)), size=size, layout_engine=ImageFont.Layout.RAQM)


if __name__ == "__main__":  # `python -m pipeline.language.fonts --check`: .ci/setup's test, exit 1 if a font is missing
    import sys

    missing = missing_fonts()
    print("\n".join(missing) or "every script of the lexicon has its font")
    sys.exit(1 if missing else 0)
