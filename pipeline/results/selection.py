"""Round 2's selection rule (docs/evaluation.md, *Round 2: its protocol*), applied to the candidates'
development runs, so that the rule written before the runs is the one that chooses.

Each candidate is its runs' ``reports/eval`` folders, one a development seed, the same seeds in the
same order for every candidate; beside each folder, as the confirmation run keeps them,
``embeddings/metrics.json`` (the encoders' measures) and, where kept, ``agents/<curriculum>/agent.json``
(the trainings' wall times). The rule:

1. a candidate is eligible when no paper suite's faithful success is worse than the default's (the
   difference paired by seed and path has an interval wholly below zero), and its encoders reach
   :data:`ENCODER_FLOOR` pair accuracy and text-to-image retrieval (worst language) on every seed;
2. among the eligible, the highest mean faithful success of the generated curriculum on the holdout;
3. an eligible candidate whose paired difference from that one on the generated holdout has an
   interval that holds zero ties with it, and of those the one whose trainings took least wall time
   is chosen.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

from pipeline.language.suites import HOLDOUT
from pipeline.results.runs import CompareError, kept_agents
from pipeline.results.summaries import paired_summary, per_path_summary

ENCODER_FLOOR = 0.97  # pair accuracy and retrieval on every seed
PAPER_SUITES = {"telugu": ("seen", "unseen_telugu"), "multi": ("seen", "mixed", "unseen_multi")}
CHOSEN_ON = ("generated", HOLDOUT)  # the curriculum and suite whose faithful success chooses


def encoder_measures(eval_folder: Path) -> dict | None:
    """A run's pair accuracy and worst-language retrieval, from the ``embeddings/metrics.json`` beside
    its evaluation folder; None where the run kept none."""
    file = Path(eval_folder).parent / "embeddings" / "metrics.json"
    if not file.is_file():
        return None
    metrics = json.loads(file.read_text(encoding="utf-8"))
    return {"pair_accuracy": metrics["pair_accuracy"], "retrieval": min(metrics["retrieval_top1"].values())}


def training_minutes(eval_folder: Path) -> float | None:
    """The wall time of a run's trainings (every curriculum's, summed), from the agent records kept
    beside its evaluation folder; None where it kept none."""
    agents = kept_agents(eval_folder)
    return sum(record["wall_time_s"] for record in agents.values()) / 60 if agents else None


def _faithful(entry: dict) -> dict:
    return entry["faithful"]


def _interval(difference: dict) -> tuple[float, float]:
    """A paired difference's interval; the difference itself where every path differs alike (no interval)."""
    ci = difference["ci95"]
    return (difference["difference"],) * 2 if ci is None else tuple(ci)


def select(candidates: Mapping[str, Mapping[str, Path]], default: str) -> dict:
    """The rule applied: each candidate's measures and whether it is eligible (and why not), and the
    one chosen. ``candidates``: name -> its runs (label -> ``reports/eval`` folder); ``default``: the
    name of today's defaults among them."""
    if default not in candidates:
        raise CompareError(f"the default {default!r} is not among the candidates: {', '.join(candidates)}")
    counts = {name: len(runs) for name, runs in candidates.items()}
    if len(set(counts.values())) != 1:
        raise CompareError(f"every candidate needs the same seeds, in the same order: runs per candidate {counts}")
    curriculum, suite = CHOSEN_ON
    rows: dict[str, dict] = {}
    for name, runs in candidates.items():
        summary = per_path_summary(dict(runs))
        if suite not in summary.get(curriculum, {}):
            raise CompareError(f"{name}: its runs did not fly the {curriculum} curriculum's {suite}")
        chosen_on = _faithful(summary[curriculum][suite])
        encoders = [encoder_measures(folder) for folder in runs.values()]
        minutes = [training_minutes(folder) for folder in runs.values()]
        worse = []
        if name != default:
            paired = paired_summary(dict(runs), dict(candidates[default]))["curricula"]
            for paper_curriculum, suites in PAPER_SUITES.items():
                for paper_suite in suites:
                    entry = paired.get(paper_curriculum, {}).get(paper_suite)
                    if entry is not None and _interval(_faithful(entry))[1] < 0:
                        worse.append(f"{paper_curriculum} {paper_suite} {_faithful(entry)['difference']:+.0%}")
        reasons = [f"worse than the default on {', '.join(worse)}"] if worse else []
        if any(e is None for e in encoders):
            reasons.append("encoder measures not kept for every seed")
        elif any(min(e.values()) < ENCODER_FLOOR for e in encoders):
            low = min(min(e.values()) for e in encoders)
            reasons.append(f"encoders under {ENCODER_FLOOR} on a seed ({low:.3f})")
        rows[name] = {
            "faithful": chosen_on["mean"],
            "faithful_ci95": chosen_on["mean_ci95"],
            "per_seed": chosen_on["per_seed"],
            "encoders_min": None if any(e is None for e in encoders) else min(min(e.values()) for e in encoders),
            "training_minutes": None if any(m is None for m in minutes) else sum(minutes) / len(minutes),
            "eligible": not reasons,
            "reasons": reasons,
        }
    eligible = [name for name, row in rows.items() if row["eligible"]]
    chosen = None
    if eligible:
        best = max(eligible, key=lambda name: rows[name]["faithful"])
        tied = [best]
        for name in eligible:
            if name != best:
                paired = paired_summary(dict(candidates[name]), dict(candidates[best]))["curricula"]
                low, high = _interval(_faithful(paired[curriculum][suite]))
                rows[name]["against_best"] = [low, high]
                if low <= 0 <= high:
                    tied.append(name)
        timed = [name for name in tied if rows[name]["training_minutes"] is not None]
        chosen = min(timed, key=lambda name: rows[name]["training_minutes"]) if len(timed) == len(tied) else best
        for name in tied:
            rows[name]["tied_with_best"] = True
    return {"default": default, "chosen_on": f"{curriculum} {suite}", "candidates": rows, "chosen": chosen}
