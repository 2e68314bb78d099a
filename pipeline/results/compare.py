"""``python -m pipeline compare``: the paper's SAC / PPO / DDPG tables from ``dvc exp show --json``.

Train the three with ``dvc exp run --queue -S algo=sac,ppo,ddpg`` and ``dvc queue start``; this
turns the experiments' evaluation metrics (``reports/eval/<curriculum>/metrics.json``) into one
Markdown table per suite: each path with this project's reward and success per algorithm beside
the paper's reward. Per algorithm the first experiment that has evaluation metrics is used (the
workspace first, then the experiments as ``dvc exp show`` lists them); the table says which.
"""

from __future__ import annotations

import fnmatch
import json
import subprocess
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import bootstrap, trim_mean

from pipeline.config.params import ALGOS
from pipeline.core.errors import PipelineError
from pipeline.evaluation.evaluate import (
    ABLATIONS_DIR,
    AGENT,
    BASELINES,
    HOLDOUT_PARTS,
    TOUR_BASELINE,
    title,
    wilson_interval,
)
from pipeline.evaluation.layout import MACHINE_FILE, PARTS_FILE, SAME_START_FILE, metrics_file
from pipeline.evaluation.policies import ABLATIONS
from pipeline.language.lexicon import default_lexicon
from pipeline.language.suites import (
    HOLDOUT,
    SEEN,
    listed_suite_names,
    paper_average,
    seen_suite,
    suite,
    suite_languages,
    suite_names,
)

METRICS_PREFIX = "reports/eval/"
# The confirmation run (docs/evaluation.md, "Protocol"): seeds and a holdout that no default was chosen on.
CONFIRMATION_SEEDS = (5, 6, 7, 8, 9)
CONFIRMATION_HOLDOUT_SEED = 33429
EMBEDDING_METRICS = "reports/embeddings/metrics.json"
# The encoders' test-pair measures (stage embedding_report) summarized over seeds, with their labels.
PER_LANGUAGE_MEASURES = {  # embedding_report's measures with one value per language -> their label
    "pair_accuracy_by_language": "pair accuracy",
    "retrieval_top1": "retrieval top-1",
}
ENCODER_MEASURES = {
    "pair_accuracy": "pair accuracy",
    "pair_accuracy_min": "pair accuracy, worst language",
    "pair_roc_auc": "pair ROC AUC",
    "retrieval_top1_min": "retrieval top-1, worst language",
    "cross_language_agreement": "cross-language agreement",
}


class CompareError(PipelineError, RuntimeError):
    """The experiments document is not what ``dvc exp show --json`` writes, or has no evaluations."""


def exp_show_document(all_commits: bool = False) -> list:
    """Run ``dvc exp show --json`` in the current folder (``--all-commits``: every commit's experiments)."""
    command = ["dvc", "exp", "show", "--json", *(["--all-commits"] if all_commits else [])]
    try:
        done = subprocess.run(command, capture_output=True, text=True, check=True)
    except FileNotFoundError:
        raise CompareError("`dvc` is not on PATH: activate the project's environment") from None
    except subprocess.CalledProcessError as error:
        raise CompareError(f"`{' '.join(command)}` failed: {error.stderr.strip()}") from None
    return json.loads(done.stdout)


# `dvc exp show` lists queued, running and failed experiments too, with the baseline's metrics files.
UNFINISHED_STATES = {"queued", "running", "failed"}


def _runs(node) -> Iterator[dict]:
    """Every finished ``{"rev", "name", "data": {"params", "metrics"}}`` entry, depth first, in
    document order."""
    if isinstance(node, list):
        for item in node:
            yield from _runs(item)
    elif isinstance(node, dict):
        if (node.get("executor") or {}).get("state") in UNFINISHED_STATES:
            return
        data = node.get("data")
        if isinstance(data, dict) and "params" in data:
            yield node
        for key in ("experiments", "revs"):
            if node.get(key):
                yield from _runs(node[key])


def _name_and_params(run: dict) -> tuple[str, dict]:
    """A run's experiment name (or revision) and its ``params.yaml`` values."""
    params = (((run["data"].get("params") or {}).get("params.yaml") or {}).get("data")) or {}
    return run.get("name") or run.get("rev") or "?", params


def select_runs(document, pattern: str) -> list[dict]:
    """The finished experiments whose name matches ``pattern`` (``fnmatch``: ``"pilot20k-seed*"``),
    as a document of their own, without the commits they were queued on: a trial's runs.

    ``dvc exp show`` gives an experiment the baseline's metrics files for every stage it did not
    run (a trial of ``evaluate@telugu`` keeps the baseline's multi-language evaluation), so what
    equals the baseline is left out: a curriculum's evaluation files whose agent metrics equal the
    baseline's (its pilot's may rightly be equal: the same episodes), any other file equal to it.
    """
    chosen, finished = [], set()
    for entry in document if isinstance(document, list) else [document]:
        if entry.get("experiments"):  # a commit of `dvc exp show`, with the experiments queued on it
            baseline, runs = (entry.get("data") or {}).get("metrics") or {}, _runs(entry["experiments"])
        else:  # a commit without experiments, or a run of a document this function wrote (`--save`)
            baseline, runs = {}, _runs([entry] if entry.get("name") else [])
        for run in runs:
            name = run.get("name")
            finished.add(name or run.get("rev") or "?")
            if not (name and fnmatch.fnmatchcase(name, pattern)):
                continue
            own = run["data"].get("metrics") or {}
            data = {**run["data"], "metrics": {f: e for f, e in own.items() if not _inherited(f, own, baseline)}}
            chosen.append({**{k: v for k, v in run.items() if k not in ("experiments", "revs")}, "data": data})
    if not chosen:
        raise CompareError(
            f"no finished experiment is named like {pattern!r}; finished: {', '.join(sorted(finished)) or 'none'}"
        )
    return chosen


def _inherited(file: str, metrics: dict, baseline: dict) -> bool:
    """Whether a run's metrics ``file`` is its baseline's, not rebuilt (see :func:`select_runs`)."""
    kind = _evaluation_file(file)
    decisive = f"{METRICS_PREFIX}{kind[0]}/metrics.json" if kind is not None else file
    return decisive in baseline and metrics.get(decisive) == baseline[decisive]


def _evaluation_file(file: str) -> tuple[str, str] | None:
    """``(curriculum, condition)`` of an ``evaluate`` metrics file, None for any other file:
    ``reports/eval/<c>/metrics.json`` (the agent), ``pilot.json``, ``tour.json``, ``ablations/<ablation>.json``."""
    if not file.startswith(METRICS_PREFIX):
        return None
    parts = file[len(METRICS_PREFIX) :].split("/")
    if parts[1:] == ["metrics.json"]:
        return parts[0], AGENT
    if len(parts) == 2 and parts[1].removesuffix(".json") in BASELINES:
        return parts[0], parts[1].removesuffix(".json")
    if len(parts) == 3 and parts[1] == ABLATIONS_DIR and parts[2].removesuffix(".json") in ABLATIONS:
        return parts[0], parts[2].removesuffix(".json")
    return None


def evaluated_runs(document, condition: str = AGENT) -> list[tuple[str, dict[str, dict], dict]]:
    """Every run with evaluation metrics: (experiment name, curriculum -> its metrics, its params);
    ``condition`` picks the agent's (default), the pilot's or an ablation's metrics."""
    found = []
    for run in _runs(document):
        name, params = _name_and_params(run)
        evaluations = {}
        for file, entry in (run["data"].get("metrics") or {}).items():
            kind = _evaluation_file(file)
            if kind is not None and kind[1] == condition and (entry or {}).get("data"):
                evaluations[kind[0]] = {suite: _with_readings(metrics) for suite, metrics in entry["data"].items()}
        if params.get("algo") in ALGOS and evaluations:
            found.append((name, evaluations, params))
    if not found and condition == AGENT:
        raise CompareError(
            "no experiment in the document has evaluation metrics (reports/eval/<curriculum>/metrics.json): "
            "run `dvc repro` or `dvc exp run` first"
        )
    return found


def _with_readings(metrics):
    """A suite's metrics with the reward under each reading: a run made before the two readings has
    the strict one alone, under ``reward`` (and the paper's number under ``paper_reward``)."""
    if not isinstance(metrics, dict) or "reward_strict" in metrics or "reward" not in metrics:
        return metrics
    renamed = {"reward": "reward_strict", "reward_std": "reward_strict_std", "paper_reward": "paper_published"}
    old = {renamed.get(key, key): value for key, value in metrics.items()}
    if isinstance(old.get("paths"), dict):
        old["paths"] = {number: _with_readings(entry) for number, entry in old["paths"].items()}
    return old


def runs_by_algo(document) -> dict[str, tuple[str, dict[str, dict], dict]]:
    """Algorithm -> its first evaluated run: (experiment name, curriculum -> metrics, params)."""
    chosen: dict[str, tuple[str, dict[str, dict], dict]] = {}
    for run in evaluated_runs(document):
        chosen.setdefault(run[2]["algo"], run)
    return chosen


def trained_with(params: dict) -> dict:
    """The params a run trains and evaluates with: the other algorithms' sections left out, as the
    stages leave them out (``${algo}`` in dvc.yaml), so that tuning SAC does not date a PPO run; and
    the selected one's ``per_backend`` hyperparameters of its backend merged into ``hyperparameters``,
    as ``pipeline.config.params`` merges them (a run from before ``per_backend`` held them there)."""
    kept = {key: value for key, value in params.items() if key not in ALGOS or key == params["algo"]}
    section = kept.get(params["algo"])
    if isinstance(section, dict) and "per_backend" in section:
        section = dict(section)
        own = (section.pop("per_backend") or {}).get(section.get("backend", "sb3")) or {}
        section["hyperparameters"] = {**section.get("hyperparameters", {}), **own}
        kept[params["algo"]] = section
    return kept


def confirmation_params(defaults: dict, seed: int) -> dict:
    """The params a confirmation seed runs with: ``defaults`` with ``seed`` and the confirmation
    holdout (``dvc exp run -S seed=<seed> -S evaluate.holdout.seed=33429``)."""
    if seed not in CONFIRMATION_SEEDS:
        raise CompareError(
            f"seed {seed} is not a confirmation seed; those are {', '.join(map(str, CONFIRMATION_SEEDS))}"
        )
    evaluate = {
        **defaults["evaluate"],
        "holdout": {**defaults["evaluate"]["holdout"], "seed": CONFIRMATION_HOLDOUT_SEED},
    }
    return {**defaults, "seed": seed, "evaluate": evaluate}


PAPER_PROTOCOL_SEED = 5  # one run: a confirmation seed, on the confirmation holdout
PAPER_PROTOCOL_GENERATED_STEPS = 10_000  # away_start is not the generated curriculum's: its row is seed 5's


def paper_protocol_params(defaults: dict) -> dict:
    """The params of the paper-protocol run: :func:`confirmation_params` of seed 5 with every paper
    curriculum (one that trains the paper's routes, not drawn ones) starting each episode at top
    center (``away_start: 0``), so that no leg of an unseen path is ever practised; the generated
    curriculum, which ``away_start`` does not touch and whose row is the confirmation run's, trained
    for a token number of steps."""
    params = confirmation_params(defaults, PAPER_PROTOCOL_SEED)
    curricula = {
        name: curriculum if "generate" in curriculum else {**curriculum, "away_start": 0}
        for name, curriculum in defaults["curricula"].items()
    }
    algo = defaults["algo"]
    steps = {
        **defaults[algo]["steps"],
        **{n: PAPER_PROTOCOL_GENERATED_STEPS for n, c in curricula.items() if "generate" in c},
    }
    return {**params, "curricula": curricula, algo: {**defaults[algo], "steps": steps}}


def _by_seed(document, condition: str = AGENT) -> tuple[dict[str, dict[int, dict[str, dict]]], list[str]]:
    """Algorithm -> seed -> curriculum -> suite metrics, and the runs left out (by name).

    For ``dvc exp run --queue -S seed=0,1,2,3,4``: each seed is a whole pipeline (data, encoders,
    agents), so the spread is that of the entire method. A seed met twice counts once (the first run).
    Per algorithm, the first run's params are the reference: a run whose params differ in anything
    but ``seed`` (other steps, shaping, ...) measures another setting and is left out, by name; the
    other algorithms' sections do not count (:func:`trained_with`).
    """
    by_algo: dict[str, dict[int, dict[str, dict]]] = {}
    reference: dict[str, dict] = {}
    left_out: list[str] = []
    for name, evaluations, params in evaluated_runs(document, condition):
        algo, setting = params["algo"], {k: v for k, v in trained_with(params).items() if k != "seed"}
        if reference.setdefault(algo, setting) != setting:
            left_out.append(name)
            continue
        by_algo.setdefault(algo, {}).setdefault(params.get("seed"), evaluations)
    return {a: dict(sorted(seeds.items())) for a, seeds in by_algo.items()}, left_out


def mean_interval(values: list[float], seed: int = 0) -> dict:
    """Mean over seeds, its 95% percentile-bootstrap interval (``scipy.stats.bootstrap``, 10,000
    resamples of the seeds; None for a single seed), and the values themselves."""
    values = [float(v) for v in values]
    mean = float(np.mean(values))
    ci = None
    if len(values) > 1:
        if len(set(values)) == 1:  # every resample has this mean
            ci = [values[0], values[0]]
        else:
            result = bootstrap(
                (np.asarray(values),),
                np.mean,
                confidence_level=0.95,
                n_resamples=10_000,
                method="percentile",
                rng=np.random.default_rng(seed),
            )
            ci = [float(result.confidence_interval.low), float(result.confidence_interval.high)]
    digits = 4 if all(0 <= v <= 1 for v in values) else 2
    return {
        "mean": round(mean, digits),
        "ci95": None if ci is None else [round(v, digits) for v in ci],
        "per_seed": [round(v, digits) for v in values],
    }


SUMMARY_MEASURES = {
    "success": "success_rate",
    "faithful": "faithful_rate",
    "reward": "reward",
    "reward_strict": "reward_strict",
    "went_to_shown": "went_to_shown_rate",  # text_swapped's only
}


def _suite_summaries(seeds: dict[int, dict[str, dict]]) -> dict[str, dict[str, dict]]:
    """Curriculum -> suite -> ``{"seeds", "episodes", "success", "faithful", "reward"}`` over seeds."""
    out: dict[str, dict[str, dict]] = {}
    curricula = list(dict.fromkeys(c for evaluations in seeds.values() for c in evaluations))
    for curriculum in curricula:
        suites = list(dict.fromkeys(s for e in seeds.values() for s in e.get(curriculum, {})))
        for name in suites:
            values = {seed: e[curriculum][name] for seed, e in seeds.items() if name in e.get(curriculum, {})}
            entry = {"seeds": list(values), "episodes": sum(int(v["episodes"]) for v in values.values())}
            for measure, key in SUMMARY_MEASURES.items():
                if all(key in v for v in values.values()):
                    entry[measure] = mean_interval([v[key] for v in values.values()])
            out.setdefault(curriculum, {})[name] = entry
    return out


def _encoder_summary(document, left_out: list[str]) -> dict | None:
    """The encoders' test-pair measures over seeds (each seed's first run that was not left out):
    data and encoders depend on the seed alone, whichever algorithm trained on them."""
    by_seed: dict = {}
    for run in _runs(document):
        name, params = _name_and_params(run)
        measures = ((run["data"].get("metrics") or {}).get(EMBEDDING_METRICS) or {}).get("data")
        if name not in left_out and measures and params.get("algo") in ALGOS:
            by_seed.setdefault(params.get("seed"), measures)
    if not by_seed:
        return None
    seeds = sorted(by_seed)
    summary: dict = {"seeds": seeds}
    for key in ENCODER_MEASURES:
        if all(key in by_seed[seed] for seed in seeds):
            summary[key] = mean_interval([by_seed[seed][key] for seed in seeds])
    return summary


def encoders_markdown(document) -> str:
    """The encoders' test-pair measures (stage ``embedding_report``) of each run in ``document``,
    pair accuracy and text-to-image retrieval per language where the runs have them, and their mean
    over the runs [95% bootstrap interval over runs]: for runs that stop at the encoders
    (``dvc exp run embedding_report``) as for whole ones. The runs are ordered by seed."""
    runs = []
    codes: dict[str, dict] = {key: {} for key in PER_LANGUAGE_MEASURES}  # the languages each one has, in order
    for run in _runs(document):
        name, params = _name_and_params(run)
        measures = ((run["data"].get("metrics") or {}).get(EMBEDDING_METRICS) or {}).get("data")
        if measures:
            flat = {key: value for key, value in measures.items() if not isinstance(value, dict)}
            for key in PER_LANGUAGE_MEASURES:
                values = measures.get(key) or {}
                codes[key] |= dict.fromkeys(values)
                flat |= {(key, code): value for code, value in values.items()}
            runs.append((name, params.get("seed"), flat))
    if not runs:
        raise CompareError(
            f"no run in the document has encoder metrics ({EMBEDDING_METRICS}): run `dvc exp run embedding_report`"
        )
    runs.sort(key=lambda run: run[1] if isinstance(run[1], int) else -1)  # by seed
    found = {key for _, _, measures in runs for key in measures}

    def per_language(key: str) -> dict:
        return {(key, code): f"{PER_LANGUAGE_MEASURES[key]}, {code}" for code in codes[key]}

    columns = {
        "pair_accuracy": ENCODER_MEASURES["pair_accuracy"],
        **per_language("pair_accuracy_by_language"),
        **{key: ENCODER_MEASURES[key] for key in ("pair_accuracy_min", "pair_roc_auc", "cross_language_agreement")},
        **per_language("retrieval_top1"),
        "retrieval_top1_min": ENCODER_MEASURES["retrieval_top1_min"],
    }
    columns = {key: label for key, label in columns.items() if key in found}
    lines = [
        "| run | seed | " + " | ".join(columns.values()) + " |",
        "|---|---|" + "---:|" * len(columns),
    ]
    for name, seed, measures in runs:
        cells = [f"{measures[key]:.3f}" if key in measures else "–" for key in columns]
        lines.append(f"| {name} | {seed} | " + " | ".join(cells) + " |")
    over = [
        mean_interval([m[key] for _, _, m in runs]) if all(key in m for _, _, m in runs) else None for key in columns
    ]
    seeds = ", ".join(str(seed) for _, seed, _ in runs)
    lines.append(
        f"| mean [95% interval over runs] | {seeds} | "
        + " | ".join(_interval_cell(entry, ".3f") for entry in over)
        + " |"
    )
    return "\n".join(lines)


def summary_document(document) -> dict:
    """``reports/summary.json``: per algorithm, curriculum and suite, the mean over seeds with its
    95% bootstrap interval and each seed's value, of success, faithful success and the paper's
    reward; each baseline's and each ablation's the same way, under ``"pilot"``, ``"tour"`` and ``"ablations"``;
    the encoders' test-pair measures under ``"encoders"``."""
    agents, left_out = _by_seed(document)
    summary: dict = {}
    for algo in (a for a in ALGOS if a in agents):
        summary[algo] = _suite_summaries(agents[algo])
        for condition in (*BASELINES, *ABLATIONS):
            seeds = _by_seed(document, condition)[0].get(algo)
            if not seeds:
                continue
            entry = _suite_summaries(seeds)
            if condition in BASELINES:
                summary[algo][condition] = entry
            else:
                summary[algo].setdefault("ablations", {})[condition] = entry
    encoders = _encoder_summary(document, left_out)
    if encoders is not None:
        summary["encoders"] = encoders
    if left_out:
        summary["left_out"] = left_out
    return summary


def _value_cell(value: float, ci: Sequence[float] | None, spec: str) -> str:
    """``value [low, high]`` formatted with ``spec``; the value alone where there is no interval."""
    return f"{value:{spec}}" + ("" if ci is None else f" [{ci[0]:{spec}}, {ci[1]:{spec}}]")


def _interval_cell(entry: dict | None, spec: str) -> str:
    """``mean [low, high]`` of a :func:`mean_interval` entry, formatted with ``spec``; "–" for none."""
    return "–" if not entry else _value_cell(entry["mean"], entry["ci95"], spec)


def _percent_cell(entry: dict | None) -> str:
    return _interval_cell(entry, ".0%")


def _estimate_cell(entry: dict | None, key: str = "mean", spec: str = ".0%") -> str:
    """``key`` (``mean`` or ``iqm``) of a :func:`stratified_estimates` entry with its interval; "–" for none."""
    return "–" if entry is None else _value_cell(entry[key], entry[f"{key}_ci95"], spec)


def summary_markdown(summary: dict) -> str:
    """The headline table of ``reports/summary.json``: per algorithm, curriculum and suite, success,
    faithful success (first: the headline measure), success and reward over seeds, the success of
    each ablation and baseline and the tour's faithful success ("–" where a run has none: runs before
    the tour and the text_mean and text_swapped ablations)."""
    lines = [
        "Mean over seeds [95% bootstrap interval over seeds]; each seed's evaluation pools its episodes. "
        "A row of one seed has no interval over seeds: its interval over episodes is in that run's "
        "`reports/eval/<curriculum>/metrics.json`.",
        *(
            [f"Left out, their params differ in more than the seed: {', '.join(summary['left_out'])}."]
            if summary.get("left_out")
            else []
        ),
        "",
        "| algo | curriculum | suite | seeds | faithful | success | reward | strict reward | "
        + " | ".join(f"{c} success" for c in ABLATIONS)
        + " | text_swapped went to the region shown | "
        + " | ".join(f"{c} success" for c in BASELINES)
        + f" | {TOUR_BASELINE} faithful |",
        "|---|---|---|---|---:|---:|---:|---:|" + "---:|" * (len(ABLATIONS) + len(BASELINES) + 2),
    ]
    for algo in (a for a in ALGOS if a in summary):
        per_algo = summary[algo]
        for curriculum, suites in per_algo.items():
            if curriculum in (*BASELINES, "ablations"):
                continue
            for name, entry in suites.items():
                ablated = [
                    _percent_cell(
                        per_algo.get("ablations", {}).get(a, {}).get(curriculum, {}).get(name, {}).get("success")
                    )
                    for a in ABLATIONS
                ]
                swapped = per_algo.get("ablations", {}).get("text_swapped", {}).get(curriculum, {}).get(name, {})
                ablated.append(_percent_cell(swapped.get("went_to_shown")))
                baselines = [
                    _percent_cell(per_algo.get(b, {}).get(curriculum, {}).get(name, {}).get(rate))
                    for b, rate in (*((b, "success") for b in BASELINES), (TOUR_BASELINE, "faithful"))
                ]
                lines.append(
                    f"| {algo} | {curriculum} | {name} | {', '.join(map(str, entry['seeds']))} | "
                    f"{_percent_cell(entry.get('faithful'))} | {_percent_cell(entry.get('success'))} | "
                    f"{_interval_cell(entry.get('reward'), '.1f')} | "
                    f"{_interval_cell(entry.get('reward_strict'), '.1f')} | " + " | ".join(ablated + baselines) + " |"
                )
    encoders = summary.get("encoders")
    if encoders:
        measures = [key for key in ENCODER_MEASURES if key in encoders]
        lines += [
            "",
            "Encoders, on each seed's test pairs (stage `embedding_report`):",
            "",
            "| seeds | " + " | ".join(ENCODER_MEASURES[key] for key in measures) + " |",
            "|---|" + "---:|" * len(measures),
            f"| {', '.join(map(str, encoders['seeds']))} | "
            + " | ".join(_interval_cell(encoders[key], ".3f") for key in measures)
            + " |",
        ]
    return "\n".join(lines)


def _cell(entry: dict | None) -> str:
    if not entry:
        return "–"
    rewards = [entry.get(key) for key in ("reward", "reward_strict")]
    paper, strict = ("–" if value is None else f"{value:.1f}" for value in rewards)
    return f"{paper} / {strict} ({entry['success_rate']:.0%})"


def _paper(value) -> str:
    return "–" if value is None else f"{value:g}"


def _columns_note(chosen: dict, algos: list[str]) -> str:
    return (
        "Reward is the paper's; ours: mean reward in the paper reading / in the strict reading (success rate) "
        "over the evaluation episodes (a run made before the two readings has the strict one alone). Columns from: "
        + ", ".join(f"{a.upper()} = `{chosen[a][0]}`" for a in algos)
        + "."
    )


def _suites(chosen: dict, algos: list[str]) -> Iterator[tuple[str, str, dict[str, dict | None]]]:
    """(curriculum, suite, algorithm -> that suite's metrics) in the runs' order."""
    curricula = list(dict.fromkeys(c for a in algos for c in chosen[a][1]))
    for curriculum in curricula:
        suites = list(dict.fromkeys(s for a in algos for s in (chosen[a][1].get(curriculum) or {})))
        for name in suites:
            yield curriculum, name, {a: (chosen[a][1].get(curriculum) or {}).get(name) for a in algos}


def _averages(per_algo: dict[str, dict | None]) -> str:
    return " | ".join(f"{_cell(m)} | {_paper((m or {}).get('paper_published'))}" for m in per_algo.values())


def averages_markdown(document) -> str:
    """One table: per curriculum and suite, each algorithm's average beside the paper's."""
    chosen = runs_by_algo(document)
    algos = [a for a in ALGOS if a in chosen]
    lines = [
        _columns_note(chosen, algos),
        "",
        "| curriculum | suite | " + " | ".join(f"{a.upper()} ours | {a.upper()} paper" for a in algos) + " |",
        "|---|---|" + "---:|---:|" * len(algos),
    ]
    for curriculum, name, per_algo in _suites(chosen, algos):
        lines.append(f"| {curriculum} | {name} | {_averages(per_algo)} |")
    return "\n".join(lines)


def comparison_markdown(document) -> str:
    """The Markdown tables: per curriculum and suite, each path and the suite's average."""
    chosen = runs_by_algo(document)
    algos = [a for a in ALGOS if a in chosen]
    suites = [
        suite for _, evaluations, _ in chosen.values() for metrics in evaluations.values() for suite in metrics.values()
    ]
    if not any(isinstance(suite, dict) and "paths" in suite for suite in suites):
        # The evaluate stage keeps per-path numbers in each run's paths.csv, which `dvc exp show` does not carry.
        return (
            averages_markdown(document)
            + "\nPer path: each run's reports/eval folder, `python -m pipeline compare --per-path FOLDER ...`.\n"
        )
    lexicon = default_lexicon()
    header = "| # | path | " + " | ".join(f"{a.upper()} ours | {a.upper()} paper" for a in algos) + " |"
    rule = "|---:|---|" + "---:|---:|" * len(algos)
    lines = [_columns_note(chosen, algos), ""]
    for curriculum, name, per_algo in _suites(chosen, algos):
        lines += [f"### {curriculum}: {title(name)}", "", header, rule]
        if name == SEEN:
            languages = chosen[algos[0]][2].get("curricula", {}).get(curriculum, {}).get("languages", [])
            entries = seen_suite(languages, lexicon) if languages else []
        else:  # the holdout paths are drawn by the evaluate stage: no per-path numbers in the metrics
            entries = suite(name, lexicon) if name in listed_suite_names() else []
        numbers = sorted({int(n) for m in per_algo.values() if m for n in m.get("paths", {})})
        for number in numbers:
            known = number <= len(entries)
            text = entries[number - 1].path.instruction if known else f"path {number}"
            paper = entries[number - 1].paper_published if known else {}
            cells = [
                f"{_cell((per_algo[a] or {}).get('paths', {}).get(str(number)))} | {_paper(paper.get(a))}"
                for a in algos
            ]
            lines.append(f"| {number} | {text} | " + " | ".join(cells) + " |")
        lines += [f"| | **average** | {_averages(per_algo)} |", ""]
    return "\n".join(lines)


# --- Per path over seeds: the stratified bootstrap and the interquartile mean -----------------------

PER_PATH_RATES = {"faithful_rate": "faithful", "success_rate": "success"}  # faithful first: the headline
PER_PATH_REWARDS = {"reward": "reward", "reward_strict": "reward_strict"}  # the paper reading, the strict one
PATHS_FILE = "paths.csv"
PER_PATH_CHECKS = {  # paths.csv's column of each ablation and baseline rate -> its column in checks_table
    **{f"{a}_success_rate": f"{a} success" for a in ABLATIONS},
    "text_swapped_went_to_shown_rate": "text_swapped went to the region shown",
    **{f"{b}_success_rate": f"{b} success" for b in BASELINES},
    f"{TOUR_BASELINE}_faithful_rate": f"{TOUR_BASELINE} faithful",
}
PER_PATH_MEASURES = {  # paths.csv's column of each measure that the per-path tables show over runs
    "reward": "reward",
    "reward_strict": "reward_strict",
    "faithful": "faithful_rate",
    "success": "success_rate",
}


def _iqm(scores: np.ndarray, axis: int = -1) -> np.ndarray:
    """The interquartile mean: the mean of the middle half of the scores (rliable's ``aggregate_iqm``)."""
    return trim_mean(scores, 0.25, axis=axis)


def stratified_estimates(scores: np.ndarray, seed: int = 0, resamples: int = 10_000) -> dict:
    """The mean and the interquartile mean of a ``(seeds, paths)`` score matrix, each with its 95%
    percentile interval under the stratified bootstrap of Agarwal et al. (2021, rliable): the seeds
    resampled with replacement within each path, independently, so that the interval holds the spread
    between seeds and between paths. ``scipy.stats.bootstrap`` with one sample per path is that
    bootstrap (rliable's own needs ``arch<8``, which does not run on pandas 3). One seed: no interval."""
    scores = np.asarray(scores, dtype=float)
    seeds, paths = scores.shape
    if seeds < 1 or paths < 1:
        raise ValueError("stratified_estimates needs at least one seed and one path")
    estimates = {"mean": float(scores.mean()), "iqm": float(_iqm(scores.ravel()))}
    intervals: dict[str, list[float] | None] = {"mean": None, "iqm": None}
    if seeds > 1:
        samples = tuple(scores[:, column] for column in range(paths))

        def flat(stacked: tuple[np.ndarray, ...]) -> np.ndarray:  # (..., seeds * paths)
            joined = np.stack(stacked, axis=-1)
            return joined.reshape(*joined.shape[:-2], -1)

        statistics = {
            "mean": lambda *s, axis=-1: flat(s).mean(axis=-1),
            "iqm": lambda *s, axis=-1: _iqm(flat(s)),
        }
        for name, statistic in statistics.items():
            if np.ptp(scores) == 0:  # every resample gives the same value
                intervals[name] = [estimates[name]] * 2
                continue
            result = bootstrap(
                samples,
                statistic,
                n_resamples=resamples,
                vectorized=True,
                paired=False,
                method="percentile",
                confidence_level=0.95,
                rng=np.random.default_rng(seed),
            )
            intervals[name] = [float(result.confidence_interval.low), float(result.confidence_interval.high)]
    return {
        "mean": round(estimates["mean"], 4),
        "mean_ci95": None if intervals["mean"] is None else [round(v, 4) for v in intervals["mean"]],
        "iqm": round(estimates["iqm"], 4),
        "iqm_ci95": None if intervals["iqm"] is None else [round(v, 4) for v in intervals["iqm"]],
        "per_seed": [round(float(v), 4) for v in scores.mean(axis=1)],
    }


def _trained_on(folder: Path) -> str | None:
    """The machine a run's agents trained on (``machine.json`` of its first curriculum), or None."""
    for file in sorted(folder.glob(f"*/{MACHINE_FILE}")):
        return json.loads(file.read_text()).get("trained_on")
    return None


SAME_START_KINDS = {  # same_start.json's rate -> the per-path summary's key
    "first_target_differs_parted_rate": "same_start_parted",
    "same_route_parted_rate": "same_route_parted",
}


def _same_start_over_runs(runs: dict[str, Path], curriculum: str, name: str) -> dict:
    """Per kind of pair, :func:`mean_interval` over runs of the share of same-start flight pairs that
    parted (``same_start.json``), where every run has it for this suite; {} otherwise."""
    files = [Path(folder) / curriculum / SAME_START_FILE for folder in runs.values()]
    if not all(file.exists() for file in files):
        return {}
    suites = [json.loads(file.read_text()).get(name) or {} for file in files]
    out = {}
    for key, measure in SAME_START_KINDS.items():
        values = [entry.get(key) for entry in suites]
        if values and all(value is not None for value in values):
            out[measure] = mean_interval(values)
    return out


def machines_line(machines: dict[str, str | None]) -> str:
    """ "Trained on: 4 runs on A; 1 run on B": how many of the runs trained on each machine."""
    counts = Counter(machine or "a machine not recorded" for machine in machines.values())
    parts = [f"{n} run{'s' if n > 1 else ''} on {machine}" for machine, n in counts.items()]
    return "Trained on: " + "; ".join(parts) + "."


def _paths_tables(runs: dict[str, Path]) -> dict[str, dict[str, pd.DataFrame]]:
    """Curriculum -> run label -> its ``paths.csv``, for every curriculum that each run flew."""
    if not runs:
        raise CompareError("no runs given: name the reports/eval folders of the seeds")
    tables: dict[str, dict[str, pd.DataFrame]] = {}
    for label, folder in runs.items():
        found = sorted(Path(folder).glob(f"*/{PATHS_FILE}"))
        if not found:
            raise CompareError(f"{folder} has no <curriculum>/{PATHS_FILE}: give a run's reports/eval folder")
        for file in found:
            tables.setdefault(file.parent.name, {})[label] = pd.read_csv(file)
    for curriculum, by_run in tables.items():
        missing = [label for label in runs if label not in by_run]
        if missing:
            raise CompareError(f"{curriculum}: no {PATHS_FILE} in {', '.join(missing)}")
    return tables


def per_path_summary(runs: dict[str, Path]) -> dict:
    """Per curriculum and suite, :func:`stratified_estimates` of the agent's faithful success and
    success per path (``paths.csv``) over ``runs`` (a label, such as ``"seed 5"``, -> a run's
    ``reports/eval`` folder, or a copy of it). Every run must have flown the same paths."""
    summary: dict = {
        "runs": list(runs),
        "machines": {label: _trained_on(Path(folder)) for label, folder in runs.items()},
    }
    for curriculum, by_run in _paths_tables(runs).items():
        summary[curriculum] = {}
        first = next(iter(by_run.values()))
        for name in first.suite.unique():
            paths = first[first.suite == name].path.tolist()
            matrix = {}
            for label, table in by_run.items():
                rows = table[table.suite == name]
                if rows.path.tolist() != paths:
                    raise CompareError(
                        f"{curriculum} {name}: {label} flew other paths than {next(iter(by_run))} "
                        "(another holdout seed?): the paths must be the same to stratify by them"
                    )
                matrix[label] = rows
            entry = {**_stratified_entry(matrix), **_same_start_over_runs(runs, curriculum, name)}
            if name in listed_suite_names():  # a paper suite: each path over the runs, beside the paper's numbers
                entry["per_path"] = [
                    {
                        "path": path,
                        **{
                            measure: mean_interval([float(rows[column].iloc[i]) for rows in matrix.values()])
                            for measure, column in PER_PATH_MEASURES.items()
                        },
                    }
                    for i, path in enumerate(paths)
                ]
            summary[curriculum][name] = entry
            if name == HOLDOUT and "through_bottom_sides" in first:  # its parts, as the evaluate stage reports them
                for part, through in HOLDOUT_PARTS.items():
                    subset = {label: rows[rows.through_bottom_sides == through] for label, rows in matrix.items()}
                    if len(next(iter(subset.values()))):
                        summary[curriculum][part] = _stratified_entry(subset)
    return summary


def _stratified_entry(matrix: dict[str, pd.DataFrame]) -> dict:
    """A suite's rows of ``paths.csv`` per run -> its number of paths and :func:`stratified_estimates`
    of each rate, and of each reading of the reward, where the rows have it; under ``checks``, the
    same for each ablation and baseline rate (:data:`PER_PATH_CHECKS`)."""
    first = next(iter(matrix.values()))

    def estimates(column: str) -> dict:
        return stratified_estimates(np.stack([rows[column].to_numpy() for rows in matrix.values()]))

    entry: dict = {"paths": len(first)}
    for column, measure in {**PER_PATH_RATES, **PER_PATH_REWARDS}.items():
        if column in first:
            entry[measure] = estimates(column)
    entry["checks"] = {column: estimates(column) for column in PER_PATH_CHECKS if column in first}
    return entry


def _curricula(summary: dict) -> dict[str, dict]:
    """The curricula of a :func:`per_path_summary`, without its ``runs`` and ``machines``."""
    return {c: suites for c, suites in summary.items() if c not in ("runs", "machines")}


def per_path_table(summary: dict) -> str:
    """The suites of :func:`per_path_summary`, one row each: faithful success and success, mean and
    IQM, each with its 95% stratified-bootstrap interval over runs and paths; both readings of the
    reward (mean and interval); the same-start share of parted pairs; each run's faithful success."""

    lines = [
        f"Runs: {', '.join(summary['runs'])}. Per path, each run's rate over its episodes; mean and interquartile "
        "mean (IQM) over runs and paths, with 95% stratified-bootstrap intervals (runs resampled within each path). "
        "Same start: of the pairs of flights from one env seed whose instructions name other first targets, the "
        "share that parted (mean over runs [bootstrap interval over runs]).",
        *([machines_line(summary["machines"])] if "machines" in summary else []),
        "",
        "| curriculum | suite | paths | faithful mean | faithful IQM | success mean | success IQM | reward | "
        "strict reward | same start: parted | faithful per run |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for curriculum, suites in _curricula(summary).items():
        for name, entry in suites.items():
            faithful, success, parted = entry["faithful"], entry["success"], entry.get("same_start_parted")
            rewards = [_estimate_cell(entry.get(key), spec=".1f") for key in PER_PATH_REWARDS.values()]
            lines.append(
                f"| {curriculum} | {name} | {entry['paths']} | {_estimate_cell(faithful)} | "
                f"{_estimate_cell(faithful, 'iqm')} | {_estimate_cell(success)} | {_estimate_cell(success, 'iqm')} | "
                f"{' | '.join(rewards)} | {_percent_cell(parted)} | "
                + ", ".join(f"{v:.0%}" for v in faithful["per_seed"])
                + " |"
            )
    return "\n".join(lines)


HEADLINE_CHECKS = {  # checks_table's columns the headline keeps: is the text what the agent flies by?
    "text_mean_success_rate": "text set to the mean: success",
    "text_swapped_went_to_shown_rate": "shown another region's phrase: went there",
    f"{TOUR_BASELINE}_faithful_rate": "text-blind tour: faithful",
    "pilot_success_rate": "scripted pilot: success",
}


def headline_table(summary: dict) -> str:
    """The README's headline: per curriculum and suite of :func:`per_path_summary`, faithful success,
    success and the reward's paper reading (mean over runs and paths, 95% stratified-bootstrap
    interval), and four of :func:`checks_table`'s columns (:data:`HEADLINE_CHECKS`); the rest on the
    results page."""
    lines = [
        f"{machines_line(summary['machines'])} Mean over {len(summary['runs'])} runs and the paths [95% stratified-"
        "bootstrap interval].",
        "",
        "| curriculum | suite | paths | faithful | success | reward | " + " | ".join(HEADLINE_CHECKS.values()) + " |",
        "|---|---|---:|---:|---:|---:|" + "---:|" * len(HEADLINE_CHECKS),
    ]
    for curriculum, suites in _curricula(summary).items():
        for name, entry in suites.items():
            checks = [_estimate_cell(entry.get("checks", {}).get(column)) for column in HEADLINE_CHECKS]
            cells = [_estimate_cell(entry["faithful"]), _estimate_cell(entry["success"])]
            cells += [_estimate_cell(entry.get("reward"), spec=".1f"), *checks]
            lines.append(f"| {curriculum} | {name} | {entry['paths']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def run_suites(folder: Path, curriculum: str) -> dict[str, dict]:
    """One run's suites for ``curriculum`` from its ``reports/eval`` folder: ``metrics.json`` and the
    holdout's parts (``holdout_parts.json``), each rate with its Wilson interval over the episodes."""
    base = Path(folder) / curriculum
    try:
        suites = json.loads(metrics_file(curriculum, AGENT, base).read_text(encoding="utf-8"))
        parts = base / PARTS_FILE
        return {**suites, **(json.loads(parts.read_text(encoding="utf-8")) if parts.exists() else {})}
    except (OSError, json.JSONDecodeError) as error:
        raise CompareError(f"cannot read {base}'s metrics (stage evaluate makes them): {error}") from None


def _summary_cells(entry: dict) -> list[str]:
    """A suite of :func:`per_path_summary` as table cells: faithful success, success, reward."""
    cells = [_estimate_cell(entry["faithful"]), _estimate_cell(entry["success"])]
    return cells + [_estimate_cell(entry.get("reward"), spec=".1f")]


def protocol_table(summary: dict, label: str, runs: Mapping[str, Path], curricula: Sequence[str]) -> str:
    """For each of ``curricula`` and each suite of :func:`per_path_summary` but ``seen``, the summary's
    row (called ``label``: over its runs and paths) beside each of ``runs`` (label -> a run's
    ``reports/eval`` folder: one seed, its rates with Wilson intervals over the episodes): the default
    protocol beside another."""
    lines = [
        "| curriculum | suite | run | faithful | success | reward |",
        "|---|---|---|---:|---:|---:|",
    ]
    for curriculum in curricula:
        flown = {label: run_suites(folder, curriculum) for label, folder in runs.items()}
        for name, entry in _curricula(summary)[curriculum].items():
            if name == SEEN:
                continue
            lines.append(f"| {curriculum} | {name} | {label} | " + " | ".join(_summary_cells(entry)) + " |")
            for run, suites in flown.items():
                if name not in suites:
                    raise CompareError(f"{run}: its {curriculum} agent did not fly {name}")
                m = suites[name]
                cells = [_value_cell(m[f"{k}_rate"], m[f"{k}_ci95"], ".0%") for k in ("faithful", "success")]
                lines.append(f"| {curriculum} | {name} | {run} | " + " | ".join(cells) + f" | {m['reward']:.1f} |")
    return "\n".join(lines)


def algorithms_table(
    summaries: Mapping[str, dict], algos: Mapping[str, str], curricula: Mapping[str, Sequence[str]]
) -> str:
    """For each of ``curricula`` (name -> its languages) and each suite of the first summary, one row
    per :func:`per_path_summary` of ``summaries`` (label -> summary, each over its runs and paths,
    all on the same paths): faithful success, success and the paper reading's reward, beside the
    paper's average reward for that row's algorithm (``algos``: label -> algorithm; ``–`` where the
    paper has none, as on the holdout). The paper's table for several algorithms, over seeds."""
    if not summaries:
        raise CompareError("no summaries given: one per algorithm's runs (per_path_summary)")
    lines = [
        "| curriculum | suite | run | faithful | success | reward | the paper's reward |",
        "|---|---|---|---:|---:|---:|---:|",
    ]
    first = next(iter(summaries.values()))
    for curriculum in curricula:
        for name in _curricula(first)[curriculum]:
            for label, summary in summaries.items():
                entry = _curricula(summary).get(curriculum, {}).get(name)
                if entry is None:
                    raise CompareError(f"{label}: its {curriculum} agent did not fly {name}")
                cells = _summary_cells(entry)
                paper = None
                if name == SEEN or name in listed_suite_names():
                    paper = paper_average(name, curricula[curriculum], algos[label])
                cells.append(_paper(paper))
                lines.append(f"| {curriculum} | {name} | {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def checks_table(summary: dict) -> str:
    """The ablations and baselines of :func:`per_path_summary`, one row a suite: each one's rate, mean
    over runs and paths with its 95% stratified-bootstrap interval, beside the agent's faithful success
    and success ("–" where the runs have no such column)."""
    columns = list(PER_PATH_CHECKS)
    lines = [
        "Ablations and baselines: each one's rate per path and run, mean over runs and paths [95% stratified-"
        "bootstrap interval], flown from the agent's episode seeds.",
        "",
        "| curriculum | suite | paths | faithful | success | " + " | ".join(PER_PATH_CHECKS.values()) + " |",
        "|---|---|---:|---:|---:|" + "---:|" * len(columns),
    ]
    for curriculum, suites in _curricula(summary).items():
        for name, entry in suites.items():
            checks = entry.get("checks", {})
            cells = [entry["faithful"], entry["success"], *(checks.get(column) for column in columns)]
            lines.append(
                f"| {curriculum} | {name} | {entry['paths']} | " + " | ".join(map(_estimate_cell, cells)) + " |"
            )
    return "\n".join(lines)


def paper_tables(summary: dict) -> str:
    """Each paper suite of :func:`per_path_summary` laid out as the paper's table: every path with the
    paper's SAC, PPO and DDPG rewards beside this project's two readings, faithful success and success
    (mean over runs [bootstrap interval over runs])."""
    lexicon = default_lexicon()
    lines: list[str] = []
    for curriculum, suites in _curricula(summary).items():
        for name, entry in suites.items():
            if "per_path" not in entry:
                continue
            entries = suite(name, lexicon)
            lines += [
                "",
                f"### {curriculum}: {title(name)}",
                "",
                "| # | path | " + " | ".join(f"paper {a.upper()}" for a in ALGOS) + " | reward | strict reward "
                "| faithful | success |",
                "|---:|---|" + "---:|" * (len(ALGOS) + 4),
            ]
            for number, row in enumerate(entry["per_path"], start=1):
                paper = entries[number - 1].paper_published if number <= len(entries) else {}
                lines.append(
                    f"| {number} | {row['path']} | "
                    + " | ".join(_paper(paper.get(a)) for a in ALGOS)
                    + f" | {_interval_cell(row['reward'], '.1f')} | {_interval_cell(row['reward_strict'], '.1f')} "
                    f"| {_percent_cell(row['faithful'])} | {_percent_cell(row['success'])} |"
                )
    return "\n".join(lines).strip()


ZERO_SHOT_TARGET = 0.9  # on a language never trained, >= 90% of the agent's own rate on the same routes


def _over_runs_and_paths(matrix: np.ndarray, episodes: np.ndarray) -> dict:
    """A ``(runs, paths)`` matrix of per-path rates -> its mean and 95% interval: the stratified
    bootstrap (:func:`stratified_estimates`) over several runs; over one run, the Wilson interval of
    its pooled episodes (``episodes``, the same shape), since one run's paths give no spread of runs."""
    if len(matrix) > 1:
        estimates = stratified_estimates(matrix)
        return {"mean": estimates["mean"], "ci95": estimates["mean_ci95"]}
    successes = int(round(float((matrix * episodes).sum())))
    trials = int(episodes.sum())
    return {"mean": round(successes / trials, 4), "ci95": [round(v, 4) for v in wilson_interval(successes, trials)]}


def _with_routes(table: pd.DataFrame, lexicon) -> pd.DataFrame:
    """A ``paths.csv`` with each instruction's regions (``route``, whatever its languages) and which
    time the suite names that route (``occurrence``: a suite may fly one route in two wordings)."""
    table = table.assign(route=[", ".join(lexicon.parse(path).regions) for path in table.path])
    return table.assign(occurrence=table.groupby(["suite", "route"]).cumcount())


def _route_rows(table: pd.DataFrame, wanted: list[tuple[str, str, int]]) -> pd.DataFrame:
    """The rows of a :func:`_with_routes` table for each (suite, route, occurrence) of ``wanted``, in order."""
    key = pd.MultiIndex.from_frame(table[["suite", "route", "occurrence"]])
    found = key.get_indexer(pd.MultiIndex.from_tuples(wanted))
    if (found < 0).any():
        suite_name, route, _ = wanted[int(np.argmax(found < 0))]
        raise CompareError(f"a run never flew {route!r} in {suite_name}: the runs must fly the same paths")
    return table.iloc[found]


def zero_shot_summary(runs: dict[str, Path], language: str) -> dict:
    """Per curriculum and per suite written partly or wholly in ``language`` (a lexicon code the
    curriculum never trained on), faithful success and success on its paths beside the same routes
    flown in the curriculum's own languages (the other suites' paths with the same regions; its
    training paths, ``seen``, only for a route no other suite flies), over
    ``runs`` (label -> a run's ``reports/eval`` folder), and the ratio of the two means."""
    lexicon = default_lexicon()
    language = lexicon.check_languages([language])[0]
    zero_shot_suites = [name for name in suite_names() if language in suite_languages(name)]
    out: dict = {"runs": list(runs), "language": language, "curricula": {}}
    for curriculum, by_run in _paths_tables(runs).items():
        by_run = {label: _with_routes(table, lexicon) for label, table in by_run.items()}
        first = next(iter(by_run.values()))
        own = first[~first.suite.isin(zero_shot_suites)]  # the routes in its own languages (the holdout's too),
        own = pd.concat([own[own.suite != SEEN], own[own.suite == SEEN]])  # its training paths the last resort
        for name in (n for n in zero_shot_suites if n in set(first.suite)):
            flown = first[first.suite == name]
            wanted, twins = [], []  # each path's row, and its route's row in the agent's own languages
            for route, occurrence in zip(flown.route, flown.occurrence, strict=True):
                same = own[own.route == route]
                if same.empty:
                    raise CompareError(
                        f"{curriculum} {name}: no suite in its own languages flies {route!r}; fly one with "
                        "that route too (evaluate.suites)"
                    )
                twin = same[same.occurrence == occurrence] if occurrence in set(same.occurrence) else same
                wanted.append((name, route, occurrence))
                twins.append(tuple(twin[["suite", "route", "occurrence"]].iloc[0]))
            sides = {
                "zero_shot": [_route_rows(t, wanted) for t in by_run.values()],
                "own": [_route_rows(t, twins) for t in by_run.values()],
            }
            entry: dict = {"paths": len(wanted), "own_suites": list(dict.fromkeys(twin[0] for twin in twins))}
            for column, measure in PER_PATH_RATES.items():
                for side, parts in sides.items():
                    matrix = np.stack([part[column].to_numpy(dtype=float) for part in parts])
                    episodes = np.stack([part.episodes.to_numpy(dtype=float) for part in parts])
                    entry[f"{measure}_{side}"] = _over_runs_and_paths(matrix, episodes)
                own_mean, zero_shot = entry[f"{measure}_own"]["mean"], entry[f"{measure}_zero_shot"]["mean"]
                entry[f"{measure}_ratio"] = None if own_mean == 0 else round(zero_shot / own_mean, 4)
            out["curricula"].setdefault(curriculum, {})[name] = entry
    if not out["curricula"]:
        raise CompareError(
            f"no run flew a suite in {language} ({', '.join(zero_shot_suites) or 'none has it'}): add it to "
            "evaluate.suites, with the language in pairs.languages"
        )
    return out


def zero_shot_table(summary: dict) -> str:
    """:func:`zero_shot_summary` as a table: each zero-shot suite beside its routes in the curriculum's
    own languages, and the ratio against :data:`ZERO_SHOT_TARGET`."""
    runs = len(summary["runs"])
    interval = "stratified bootstrap over runs and paths" if runs > 1 else "Wilson, over the run's episodes"
    lines = [
        f"Zero-shot in {summary['language']}: {runs} run{'s' if runs > 1 else ''} ({', '.join(summary['runs'])}); "
        f"mean over paths [95% interval: {interval}]; the ratio of the means, against the target "
        f">= {ZERO_SHOT_TARGET:.0%} of the agent's own.",
        "",
        "| curriculum | suite | paths | the same routes in | faithful | own faithful | ratio "
        "| success | own success | ratio |",
        "|---|---|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for curriculum, suites in summary["curricula"].items():
        for name, entry in suites.items():
            cells = []
            for measure in PER_PATH_RATES.values():
                ratio = entry[f"{measure}_ratio"]
                cells += [
                    _interval_cell(entry[f"{measure}_zero_shot"], ".0%"),
                    _interval_cell(entry[f"{measure}_own"], ".0%"),
                    "–" if ratio is None else f"{ratio:.2f} ({'met' if ratio >= ZERO_SHOT_TARGET else 'not met'})",
                ]
            own_suites = ", ".join(entry["own_suites"])
            lines.append(f"| {curriculum} | {name} | {entry['paths']} | {own_suites} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def per_path_markdown(summary: dict) -> str:
    """:func:`per_path_table`, :func:`checks_table`, then :func:`paper_tables`."""
    return per_path_table(summary) + "\n\n" + checks_table(summary) + "\n\n" + paper_tables(summary)


@dataclass(frozen=True)
class Target:
    """A number the confirmation run sets out to reach on one curriculum's suite, read against the
    mean over seeds and paths (:func:`per_path_summary`)."""

    curriculum: str
    suite: str
    measure: str
    """``faithful``, ``success`` or ``reward`` (the paper reading)."""
    threshold: float
    above: bool = False
    """Strictly above (the paper's own reward) rather than at least."""
    source: str = ""
    """Where the number comes from."""


def confirmation_targets(curricula: Mapping[str, Sequence[str]]) -> list[Target]:
    """The targets of the confirmation run (SAC defaults): every region flown by the generated
    curriculum's agent, and the paper's SAC reward beaten on each of its suites (``curricula``: the
    paper curricula's languages, which pick the paper's seen-paths number)."""
    targets = [
        Target("generated", HOLDOUT, "success", 0.95, source="every region"),
        Target("generated", HOLDOUT, "faithful", 0.90, source="every region"),
        Target("generated", "holdout_sides", "success", 0.90, source="every region"),
    ]
    for curriculum, name in (
        ("telugu", SEEN),
        ("telugu", "unseen_telugu"),
        ("multi", SEEN),
        ("multi", "mixed"),
        ("multi", "unseen_multi"),
    ):
        paper = paper_average(name, curricula[curriculum], "sac")
        targets.append(Target(curriculum, name, "reward", paper, above=True, source="the paper's SAC"))
    return targets


def targets_markdown(summary: dict, targets: Sequence[Target]) -> str:
    """Each target beside its suite's mean over runs and paths with the stratified-bootstrap
    interval: met by the mean, and by the whole interval."""

    def reaches(value: float, target: Target) -> bool:
        return value > target.threshold if target.above else value >= target.threshold

    lines = [
        "| curriculum | suite | measure | target | mean [95% interval] | met | the interval's low end too |",
        "|---|---|---|---|---:|---|---|",
    ]
    for target in targets:
        entry = summary.get(target.curriculum, {}).get(target.suite, {}).get(target.measure)
        rate = target.measure != "reward"
        spec = ".0%" if rate else ".1f"
        threshold = f"{target.threshold:.0%}" if rate else f"{target.threshold:g}"  # the paper's digits
        wanted = ("> " if target.above else ">= ") + f"{threshold} ({target.source})"
        if entry is None:
            lines.append(f"| {target.curriculum} | {target.suite} | {target.measure} | {wanted} | not run | – | – |")
            continue
        ci = entry["mean_ci95"]
        value = _value_cell(entry["mean"], ci, spec)
        low = "–" if ci is None else ("yes" if reaches(ci[0], target) else "no")
        met = "yes" if reaches(entry["mean"], target) else "no"
        lines.append(
            f"| {target.curriculum} | {target.suite} | {target.measure} | {wanted} | {value} | {met} | {low} |"
        )
    return "\n".join(lines)
