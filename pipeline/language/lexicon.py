"""The instruction language: region phrases per language, text normalization, the path parser.

An instruction is a comma-separated list of waypoints, each a region phrase in any language of
the lexicon, e.g. ``"top center, మధ్య కేంద్రం, கீழ் மையம்"``. The phrases live in
``language/lexicon.json`` (paper Table 7), so adding a language is a data change.

Normalization, applied to instructions and to the lexicon alike:

* Unicode NFC, so precomposed and decomposed spellings compare equal;
* Malayalam chillu letters written the pre-Unicode-5.1 way (consonant + virama + ZWJ) become the
  atomic chillu code points the lexicon uses;
* invisible format characters that some keyboards insert and that do not change how a phrase reads
  (zero-width non-joiner, zero-width joiner outside a chillu, zero-width space, word joiner, byte
  order mark) are removed;
* case folding (only Latin text has case among the lexicon's scripts);
* runs of whitespace collapse to one space, and the ends are stripped.
"""

from __future__ import annotations

import difflib
import json
import unicodedata
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cache, cached_property
from importlib import resources
from pathlib import Path

from pipeline.core.errors import PipelineError
from pipeline.grid.regions import GOAL_REGION, REGIONS, START_REGION
from pipeline.grid.routes import route_problem

WAYPOINT_SEPARATOR = ","
# Written between waypoints by mistake: an unknown waypoint holding one gets a hint to use commas.
OTHER_SEPARATORS = (";", "|", "/", "→", "->", "、", "،", "，", "；")
CLOSEST_MATCHES = 3  # how many valid phrases an unknown-phrase error suggests
CLOSE_ENOUGH = 0.5  # difflib's similarity ratio from which a phrase is suggested at all
QUOTED_CHARS = 80  # an error quotes at most this much of what was typed
MAX_INSTRUCTION_CHARS = 1000  # far above the longest valid path (8 waypoints of at most ~30 characters)

_ZWJ = "\u200d"
_INVISIBLE = dict.fromkeys(map(ord, "\u200b\u200c\u200d\u2060\ufeff"))  # ZWSP, ZWNJ, ZWJ, WJ, BOM
_VIRAMA_ML = "\u0d4d"
# Atomic chillu letters and the consonant each one is the dead form of (Unicode 5.1, table 9-17).
_CHILLU_OF_CONSONANT = {
    "\u0d23": "\u0d7a",  # ṇa -> chillu ṇ
    "\u0d28": "\u0d7b",  # na -> chillu n
    "\u0d30": "\u0d7c",  # ra -> chillu rr
    "\u0d32": "\u0d7d",  # la -> chillu l
    "\u0d33": "\u0d7e",  # ḷa -> chillu ll
    "\u0d15": "\u0d7f",  # ka -> chillu k
}


class InstructionError(PipelineError, ValueError):
    """An instruction that does not describe a valid path; the message says what to fix."""


def normalize(text: str) -> str:
    """Return ``text`` in the canonical form the lexicon is compared in (see module docstring)."""
    if not isinstance(text, str):
        raise TypeError(f"an instruction is text (str), not {type(text).__name__}")
    text = unicodedata.normalize("NFC", text)
    if _ZWJ in text:
        for consonant, chillu in _CHILLU_OF_CONSONANT.items():
            text = text.replace(consonant + _VIRAMA_ML + _ZWJ, chillu)
    text = unicodedata.normalize("NFC", text.translate(_INVISIBLE))
    return " ".join(text.casefold().split())


def quoted(text: str, limit: int = QUOTED_CHARS) -> str:
    """``text`` quoted for an error message, cut to ``limit`` characters (its length said)."""
    text = str(text)
    if len(text) <= limit:
        return repr(text)
    return f"{text[:limit]!r}... ({len(text):,} characters)"


def scripts_of(text: str) -> set[str]:
    """The writing systems of the letters in ``text``, by their Unicode names ("Latin", "Kannada")."""
    return {
        unicodedata.name(ch, "UNKNOWN").split()[0].title()
        for ch in text
        if ch.isalpha() or unicodedata.category(ch).startswith("M")
    }


@dataclass(frozen=True)
class Waypoint:
    """One waypoint of a path: the region it names and how it was written."""

    region: str
    """Canonical region name, e.g. ``"top center"`` (see :attr:`Lexicon.regions`)."""
    language: str
    """ISO 639-1 code of the language the waypoint was written in."""
    text: str
    """The waypoint's text, normalized."""


@dataclass(frozen=True)
class Instruction:
    """A parsed instruction: the waypoints the lander must pass through, in order."""

    waypoints: tuple[Waypoint, ...]

    @property
    def regions(self) -> tuple[str, ...]:
        return tuple(w.region for w in self.waypoints)

    @property
    def languages(self) -> tuple[str, ...]:
        return tuple(w.language for w in self.waypoints)

    @cached_property
    def instruction(self) -> str:
        """The path written back as an instruction (normalized text, ``", "`` between waypoints)."""
        return (WAYPOINT_SEPARATOR + " ").join(w.text for w in self.waypoints)

    def __len__(self) -> int:
        return len(self.waypoints)

    def __str__(self) -> str:
        return self.instruction


def _spellings(phrase: str, variants: dict[str, list[str]]) -> list[str]:
    """The other spellings of ``phrase`` that ``variants`` (word -> its other spellings) allow, one
    word replaced at a time, normalized."""
    words = phrase.split()
    return [
        normalize(" ".join(words[:i] + [other] + words[i + 1 :]))
        for i, word in enumerate(words)
        for other in variants.get(word, [])
    ]


class Lexicon:
    """Region phrases per language and the parser from instructions to :class:`Instruction`.

    :param data: the lexicon document (the structure of ``language/lexicon.json``).
    """

    def __init__(self, data: dict) -> None:
        self.regions: tuple[str, ...] = REGIONS
        self.start_region: str = START_REGION
        self.goal_region: str = GOAL_REGION
        self.language_names: dict[str, str] = {}
        self.scripts: dict[str, str] = {}
        self._phrases: dict[str, dict[str, str]] = {}  # language -> region -> normalized phrase
        self._lookup: dict[str, tuple[str, str]] = {}  # normalized phrase -> (region, language)
        self._variants: dict[str, str] = {}  # another spelling of a phrase -> the phrase (normalized)
        for code, entry in data["languages"].items():
            phrases = entry["phrases"]
            missing = set(self.regions) - set(phrases)
            unknown = set(phrases) - set(self.regions)
            if missing or unknown:
                raise ValueError(
                    f"lexicon language {code!r}: missing regions {sorted(missing)}, unknown regions {sorted(unknown)}"
                )
            self.language_names[code] = entry["name"]
            self.scripts[code] = entry["script"]
            self._phrases[code] = {r: normalize(p) for r, p in phrases.items()}
            for region, phrase in self._phrases[code].items():
                if phrase in self._lookup and self._lookup[phrase][0] != region:
                    raise ValueError(f"lexicon phrase {phrase!r} names two regions")
                # A phrase shared by two languages (none today) keeps the first language listed.
                self._lookup.setdefault(phrase, (region, code))
            for region, phrase in self._phrases[code].items():
                for spelling in _spellings(phrase, entry.get("variants", {})):
                    if spelling in self._lookup and self._lookup[spelling][0] != region:
                        raise ValueError(f"lexicon variant {spelling!r} of {phrase!r} names another region")
                    self._variants.setdefault(spelling, phrase)

    @classmethod
    def from_file(cls, path: str | Path) -> Lexicon:
        with open(path, encoding="utf-8") as f:
            return cls(json.load(f))

    @property
    def languages(self) -> tuple[str, ...]:
        return tuple(self._phrases)

    def check_languages(self, languages: Iterable[str]) -> tuple[str, ...]:
        """Return ``languages`` as a tuple, or raise naming the valid codes."""
        languages = tuple(languages)
        unknown = [code for code in languages if code not in self._phrases]
        if unknown or not languages:
            raise InstructionError(
                f"unknown language(s) {unknown or '(none given)'}; valid languages: {', '.join(self.languages)}"
            )
        return languages

    def script(self, language: str) -> str:
        """The writing system of ``language`` (Latin, Telugu, Tamil, Malayalam, ...)."""
        return self.scripts[self.check_languages([language])[0]]

    def check_region(self, region: str) -> str:
        if region not in self.regions:
            raise InstructionError(f"unknown region {quoted(region)}; valid regions: {', '.join(self.regions)}")
        return region

    def phrase(self, region: str, language: str) -> str:
        """The normalized phrase for ``region`` in ``language``."""
        self.check_languages([language])
        return self._phrases[language][self.check_region(region)]

    def phrases(self, language: str) -> dict[str, str]:
        """All region phrases of ``language``, region -> normalized phrase, in region order."""
        self.check_languages([language])
        return dict(self._phrases[language])

    def every_phrase(self) -> list[str]:
        """Every region's phrase in every language: language by language, each in region order."""
        return [self.phrase(region, language) for language in self.languages for region in REGIONS]

    def waypoint(self, text: str) -> Waypoint:
        """Look up one waypoint phrase; an unknown phrase names the closest valid ones."""
        phrase = normalize(text)
        phrase = self._variants.get(phrase, phrase)  # read as the phrase the encoders learned
        if phrase not in self._lookup:
            separator = next((sep for sep in OTHER_SEPARATORS if sep in phrase), None)
            if separator is not None:
                raise InstructionError(
                    f"unknown waypoint {quoted(text.strip())}: separate waypoints with commas, not {separator!r}"
                )
            foreign = sorted(scripts_of(phrase) - set(self.scripts.values()))
            if foreign:
                supported = ", ".join(f"{self.language_names[c]} ({self.scripts[c]} script)" for c in self.languages)
                raise InstructionError(
                    f"unknown waypoint {quoted(text.strip())}: no phrases in {' or '.join(foreign[:3])} script "
                    f"(supported: {supported})"
                )
            spellings = [*self._lookup, *self._variants]
            close = difflib.get_close_matches(phrase, spellings, n=CLOSEST_MATCHES, cutoff=CLOSE_ENOUGH)
            close = list(dict.fromkeys(self._variants.get(c, c) for c in close))
            if not close:
                raise InstructionError(
                    f"unknown waypoint {quoted(text.strip())}: no phrase of the lexicon is close to it; "
                    f"`guided-lander phrases` lists them ({', '.join(self.languages)})"
                )
            raise InstructionError(
                f"unknown waypoint {quoted(text.strip())}; closest valid phrases: "
                + ", ".join(f"{c!r} ({self._lookup[c][1]}: {self._lookup[c][0]})" for c in close)
            )
        region, language = self._lookup[phrase]
        return Waypoint(region=region, language=language, text=phrase)

    def parse(self, instruction: str) -> Instruction:
        """Parse an instruction into an :class:`Instruction`, checking that it is a valid path.

        A valid path starts at the start region (top center), ends at the goal region
        (bottom center), and never names the same region twice in a row.

        :raises InstructionError: with a message that says what is wrong.
        :raises TypeError: if ``instruction`` is not a str.
        """
        if isinstance(instruction, str) and len(instruction) > MAX_INSTRUCTION_CHARS:
            raise InstructionError(
                f"instruction of {len(instruction):,} characters; a path is at most {MAX_INSTRUCTION_CHARS:,}: "
                f"{quoted(instruction)}"
            )
        if not normalize(instruction):
            raise InstructionError(
                "empty instruction; write waypoints separated by commas, e.g. "
                f"{self.start_region!r}, ..., {self.goal_region!r}"
            )
        parts = instruction.split(WAYPOINT_SEPARATOR)
        for position, part in enumerate(parts, start=1):
            if not normalize(part):
                raise InstructionError(
                    f"empty waypoint at position {position} of {quoted(instruction)} (two commas in a row?)"
                )
        return self.path(self.waypoint(part) for part in parts)

    def path(self, waypoints: Iterable[Waypoint]) -> Instruction:
        """Check a sequence of waypoints and return it as an :class:`Instruction`."""
        waypoints = tuple(waypoints)
        if not waypoints:
            raise InstructionError("empty path: it needs at least a start and a goal waypoint")
        if waypoints[0].region != self.start_region:
            raise InstructionError(
                f"a path must start at {self.start_region!r}, not {waypoints[0].region!r} "
                f"(written {waypoints[0].text!r})"
            )
        if waypoints[-1].region != self.goal_region:
            raise InstructionError(
                f"a path must end at {self.goal_region!r} (the landing pad), "
                f"not {waypoints[-1].region!r} (written {waypoints[-1].text!r})"
            )
        for position, (a, b) in enumerate(zip(waypoints, waypoints[1:], strict=False), start=2):
            if a.region == b.region:
                raise InstructionError(
                    f"waypoints {position - 1} and {position} both name {a.region!r} "
                    f"({a.text!r}, {b.text!r}); consecutive waypoints must differ"
                )
        problem = route_problem([w.region for w in waypoints])
        if problem is not None:
            raise InstructionError(problem)
        return Instruction(waypoints)

    def make_path(self, regions: Sequence[str], languages: str | Sequence[str]) -> Instruction:
        """Write a path from its regions, in one language or one language per waypoint."""
        if isinstance(languages, str):
            languages = [languages] * len(regions)
        if len(languages) != len(regions):
            raise InstructionError(f"{len(regions)} regions but {len(languages)} languages: give one per waypoint")
        return self.path(
            Waypoint(region=r, language=lang, text=self.phrase(r, lang))
            for r, lang in zip(regions, languages, strict=True)
        )


@cache
def default_lexicon() -> Lexicon:
    """The lexicon shipped with the package (``pipeline/language/lexicon.json``)."""
    source = resources.files("pipeline").joinpath("language/lexicon.json")
    return Lexicon(json.loads(source.read_text(encoding="utf-8")))


def parse_instruction(instruction: str) -> Instruction:
    """Parse ``instruction`` with the default lexicon (see :meth:`Lexicon.parse`)."""
    return default_lexicon().parse(instruction)
