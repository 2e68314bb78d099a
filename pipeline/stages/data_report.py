"""Stage ``data_report``: a picture of sample pairs and the dataset's counts, to ``reports/data/``.

Outputs: ``pairs.png`` (sample true and false pairs, the paper's Figures 4 and 5, each text in
its own script), ``counts.md`` (counts by region, language, label and split, as Markdown tables)
and ``counts.csv`` (the same counts in long form).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from PIL import Image, ImageDraw

from pipeline.config.params import SPLITS, load_params
from pipeline.core import outputs
from pipeline.embedding.datasets import FRAMES_SCHEMA, PAIRS_SCHEMA, check_pairs, read_table
from pipeline.grid.regions import REGIONS
from pipeline.language.fonts import font_for
from pipeline.language.lexicon import default_lexicon
from pipeline.stages import run_stage

COLUMNS_PER_ROW = 4
CAPTION_H = 58
TRUE_COLOR, FALSE_COLOR, CAPTION_COLOR = (16, 128, 48), (192, 32, 32), (40, 40, 40)


def sample_pairs(pair_table: pd.DataFrame, samples: int, languages: tuple[str, ...], seed: int) -> pd.DataFrame:
    """``samples`` pairs cycling through the languages, one row of true pairs then one of false."""
    rng = np.random.default_rng([seed, 3])
    picked = []
    for i in range(samples):
        language, label = languages[i % len(languages)], 1 if (i // len(languages)) % 2 == 0 else -1
        candidates = pair_table[(pair_table.language == language) & (pair_table.label == label)]
        candidates = candidates[~candidates.pair_id.isin([p.pair_id for p in picked])]
        picked.append(candidates.iloc[int(rng.integers(len(candidates)))])
    return pd.DataFrame(picked)


def pairs_picture(samples: pd.DataFrame, frames: pd.DataFrame, frames_dir: Path) -> Image.Image:
    """A grid of frames, each captioned with its text, language, label and true region."""
    lexicon = default_lexicon()
    files = frames.set_index("frame_id").file
    width, height = 300, 200 + CAPTION_H
    rows = -(-len(samples) // COLUMNS_PER_ROW)
    sheet = Image.new("RGB", (COLUMNS_PER_ROW * width, rows * height), "white")
    draw = ImageDraw.Draw(sheet)
    small = font_for("en", 13)
    for i, pair in enumerate(samples.itertuples()):
        x, y = (i % COLUMNS_PER_ROW) * width, (i // COLUMNS_PER_ROW) * height
        sheet.paste(Image.open(frames_dir / files[pair.frame_id]).convert("RGB"), (x, y))
        true = pair.label == 1
        draw.rectangle([x, y, x + width - 1, y + 199], outline=TRUE_COLOR if true else FALSE_COLOR, width=3)
        draw.text((x + 6, y + 202), pair.text, font=font_for(pair.language, 20), fill=CAPTION_COLOR)
        verdict = "true (y = 1)" if true else "false (y = -1)"
        note = f"{lexicon.language_names[pair.language]} · {verdict} · frame: {pair.frame_region}"
        draw.text((x + 6, y + 236), note, font=small, fill=TRUE_COLOR if true else FALSE_COLOR)
    return sheet


def count_tables(pair_table: pd.DataFrame, frames: pd.DataFrame) -> tuple[str, pd.DataFrame]:
    """Counts as Markdown (a few cross-tables) and in long form."""
    labelled = pair_table.assign(label=pair_table.label.map({1: "true", -1: "false"}))
    long = (
        labelled.groupby(["frame_region", "language", "label", "split"], observed=True)
        .size()
        .rename("pairs")
        .reset_index()
    )
    orders = {
        "frame_region": REGIONS,
        "text_region": REGIONS,
        "region": REGIONS,
        "split": (*SPLITS, "unused"),
        "label": ("true", "false"),
        "language": default_lexicon().languages,
    }
    frame_splits = pair_table.drop_duplicates("frame_id").set_index("frame_id").split
    frames = frames.assign(split=frames.frame_id.map(frame_splits).fillna("unused"))

    def table(index: str, columns: str, data: pd.DataFrame = labelled) -> str:
        data = data.assign(**{c: pd.Categorical(data[c], orders[c]) for c in (index, columns) if c in orders})
        return pd.crosstab(data[index], data[columns], margins=True, margins_name="all").to_markdown()

    text = "\n\n".join(
        [
            "# Pair dataset counts",
            f"{len(pair_table)} pairs over {pair_table.frame_id.nunique()} frames ({len(frames)} collected frames).",
            "## Pairs by language and label\n\n" + table("language", "label"),
            "## Pairs by frame region and label\n\n" + table("frame_region", "label"),
            "## Pairs by split and label\n\n" + table("split", "label"),
            "## False pairs by frame region and text region\n\n"
            + table("frame_region", "text_region", labelled[labelled.label == "false"]),
            "## Collected frames by region and split\n\n" + table("region", "split", frames),
        ]
    )
    return text + "\n", long


def main() -> None:
    params = load_params()
    frames = read_table(outputs.FRAMES_INDEX, FRAMES_SCHEMA, made_by="collect").to_pandas()
    pair_table = check_pairs(read_table(outputs.PAIRS_FILE, PAIRS_SCHEMA, made_by="pairs").to_pandas(), frames)
    with outputs.replacing(outputs.DATA_REPORT) as (out,):
        write_report(out, pair_table, frames, params)
    print(f"data_report: {outputs.DATA_REPORT / 'pairs.png'}, {outputs.DATA_REPORT / 'counts.md'}")


def write_report(out, pair_table, frames, params) -> None:
    samples = sample_pairs(pair_table, params.data_report.samples, params.pairs.languages, params.seed)
    pairs_picture(samples, frames, outputs.RAW).save(out / "pairs.png", optimize=True)
    markdown, long = count_tables(pair_table, frames)
    (out / "counts.md").write_text(markdown, encoding="utf-8")
    long.to_csv(out / "counts.csv", index=False)


if __name__ == "__main__":
    run_stage(main)
