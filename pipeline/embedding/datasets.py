"""The pipeline's tables: their Parquet schemas, and reading them back with a clear error.

Tables are written with an explicit pyarrow schema and no pandas index, so that the same rows
give the same bytes. A reader states which stage makes the file, so that a missing, corrupt or
outdated file gets an error that says what to rerun.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.config.params import SPLITS
from pipeline.core.errors import PipelineError

FRAMES_SCHEMA = pa.schema(
    [
        pa.field("frame_id", pa.int32(), nullable=False),
        pa.field("file", pa.string(), nullable=False),  # PNG path relative to the index file
        pa.field("region", pa.string(), nullable=False),
        pa.field("x", pa.float32(), nullable=False),  # world units, as pipeline.grid.regions
        pa.field("y", pa.float32(), nullable=False),
        # LunarLander's 8 sensors at that step
        pa.field("sensor_x", pa.float32(), nullable=False),
        pa.field("sensor_y", pa.float32(), nullable=False),
        pa.field("velocity_x", pa.float32(), nullable=False),
        pa.field("velocity_y", pa.float32(), nullable=False),
        pa.field("angle", pa.float32(), nullable=False),
        pa.field("angular_velocity", pa.float32(), nullable=False),
        pa.field("left_leg_contact", pa.bool_(), nullable=False),
        pa.field("right_leg_contact", pa.bool_(), nullable=False),
        pa.field("engine_particles", pa.int16(), nullable=False),  # flames visible in the frame
        pa.field("episode", pa.int32(), nullable=False),
        pa.field("step", pa.int16(), nullable=False),
        pa.field("env_seed", pa.int64(), nullable=False),
        pa.field("route", pa.string(), nullable=False),
    ]
)

PAIRS_SCHEMA = pa.schema(
    [
        pa.field("pair_id", pa.int32(), nullable=False),
        pa.field("frame_id", pa.int32(), nullable=False),
        pa.field("language", pa.string(), nullable=False),
        pa.field("text", pa.string(), nullable=False),
        pa.field("frame_region", pa.string(), nullable=False),
        pa.field("text_region", pa.string(), nullable=False),
        pa.field("label", pa.int8(), nullable=False),  # 1: the text names the frame's region, -1: it does not
        pa.field("split", pa.string(), nullable=False),
    ]
)


class DatasetError(PipelineError, RuntimeError):
    """A pipeline table is missing, unreadable or not what its stage writes."""


def write_table(table: pa.Table, path: str | Path, schema: pa.Schema) -> None:
    """Write ``table`` (cast to ``schema``) as Parquet, deterministically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table.select(schema.names).cast(schema), path, compression="zstd", write_statistics=False)


def read_table(path: str | Path, schema: pa.Schema, made_by: str) -> pa.Table:
    """Read a Parquet table and check it against ``schema``.

    :param made_by: the DVC stage that writes the file, named in errors ("run `dvc repro <stage>`").
    """
    path = Path(path)
    hint = f"it is made by the '{made_by}' stage: run `dvc repro {made_by}`"
    if not path.exists():
        raise DatasetError(f"{path} does not exist; {hint}")
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as error:
        raise DatasetError(f"{path} is not a readable Parquet file ({error}); {hint}") from None
    if not table.schema.equals(schema, check_metadata=False):
        expected = ", ".join(f"{f.name}: {f.type}" for f in schema)
        found = ", ".join(f"{f.name}: {f.type}" for f in table.schema)
        raise DatasetError(f"{path} has columns [{found}], expected [{expected}]; {hint}")
    return table


def check_pairs(pairs: pd.DataFrame, frames: pd.DataFrame) -> pd.DataFrame:
    """``pairs`` (a pair table) if its values are what the ``pairs`` stage writes for ``frames``:
    splits among ``SPLITS``, labels 1 or -1, frame ids of the frames table; else a DatasetError."""
    hint = "it is made by the 'pairs' stage: run `dvc repro pairs`"
    problems = []
    splits = sorted(set(pairs.split) - set(SPLITS))
    if splits:
        problems.append(f"unknown split values {splits} (valid: {', '.join(SPLITS)})")
    labels = sorted(set(pairs.label.tolist()) - {1, -1})
    if labels:
        problems.append(f"labels {labels} (valid: 1, -1)")
    strangers = sorted(set(pairs.frame_id.tolist()) - set(frames.frame_id.tolist()))
    if strangers:
        shown = ", ".join(map(str, strangers[:5])) + (", ..." if len(strangers) > 5 else "")
        problems.append(f"{len(strangers)} frame ids not in the frames table ({shown})")
    if problems:
        raise DatasetError(f"the pair table has {'; '.join(problems)}; {hint}")
    return pairs


def load_frames(frames: pd.DataFrame, raw_dir: Path) -> np.ndarray:
    """Decode the PNG frames listed in a frames index, as RGB ``uint8``."""
    images = np.empty((len(frames), 200, 300, 3), dtype=np.uint8)
    for row, file in enumerate(frames.file):
        image = cv2.imread(str(raw_dir / file), cv2.IMREAD_COLOR)
        if image is None:
            raise FileNotFoundError(f"{raw_dir / file} is missing or unreadable; run `dvc repro collect`")
        images[row] = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    return images
