"""Where an evaluation's files lie: ``reports/eval/<curriculum>/``, written by the ``evaluate`` stage and
read by the report and by ``compare``."""

from __future__ import annotations

from pipeline.core import outputs
from pipeline.evaluation.evaluate import ABLATIONS_DIR, AGENT, BASELINES, HOLDOUT_PARTS

EPISODES_FILE = "episodes.parquet"
# The agent's success and faithful success per suite, one small metrics file each (DVC metrics).
HEADLINE_FILES = {"success_rate": "success.json", "faithful_rate": "faithful.json"}
HOLDOUT_REST = next(name for name, through in HOLDOUT_PARTS.items() if not through)  # in PARTS_FILE only
MACHINE_FILE = "machine.json"  # where the agent trained and where it was evaluated
PARTS_FILE = "holdout_parts.json"  # the agent on the holdout's paths through bottom left or right, and the rest
SAME_START = "same_start"  # the job of the agent's flights from one env seed per episode (pipeline.evaluation.parting)
SAME_START_FILE = "same_start.json"


def metrics_file(curriculum: str, condition: str, folder=None):
    """Where the summary of one condition (the agent, a baseline or an ablation) of a curriculum is
    written (in its report folder, or in ``folder`` while the stage builds it)."""
    folder = outputs.EVAL_REPORT / curriculum if folder is None else folder
    if condition == AGENT:
        return folder / "metrics.json"
    if condition in BASELINES:
        return folder / f"{condition}.json"
    return folder / ABLATIONS_DIR / f"{condition}.json"
