"""Where each stage writes: one output folder per stage, named once here for all stages."""

from pathlib import Path

RAW = Path("data/raw")  # stage collect
FRAMES_INDEX = RAW / "frames.parquet"
FRAMES_DIR = "frames"  # PNG files, relative to RAW (the index stores relative paths)
PAIRS = Path("data/pairs")  # stage pairs
PAIRS_FILE = PAIRS / "pairs.parquet"
DATA_REPORT = Path("reports/data")  # stage data_report
ENCODERS = Path("models/encoders")  # stage train_encoders
ENCODERS_REPORT = Path("reports/encoders")  # its training curves (dvclive)
EMBEDDINGS_REPORT = Path("reports/embeddings")  # stage embedding_report
AGENTS = Path("models/agents")  # stage train_agent: one folder per curriculum
TRAINING_REPORT = Path("reports/training")  # its curves, one folder per curriculum
CHECKPOINTS = Path("models/checkpoints")  # resumable checkpoints (git-ignored, not a DVC output)
EVAL_REPORT = Path("reports/eval")  # stage evaluate: metrics and per-path tables, per curriculum
EVAL_EPISODES = Path("data/eval")  # stage evaluate: every episode flown, per curriculum
REPORT = Path("reports/README.md")  # stage report: the results page
FIGURES = Path("reports/figures")  # stage report: its pictures


def agent_dirs(curriculum: str) -> tuple[Path, Path, Path]:
    """(model folder, training report folder, checkpoint folder) of a curriculum."""
    return AGENTS / curriculum, TRAINING_REPORT / curriculum, CHECKPOINTS / curriculum
