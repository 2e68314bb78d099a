"""Summaries of many runs, as JSON documents: per algorithm and suite over seeds, per path over runs, and a
language never trained on beside the same routes in the agent's own."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.config.params import ALGOS
from pipeline.evaluation.evaluate import (
    BASELINES,
    HOLDOUT_PARTS,
    TOUR_BASELINE,
)
from pipeline.evaluation.layout import SAME_START_FILE
from pipeline.evaluation.policies import ABLATIONS
from pipeline.language.lexicon import default_lexicon
from pipeline.language.suites import (
    HOLDOUT,
    SEEN,
    holdout_language,
    listed_suite_names,
    suite_languages,
    suite_names,
)
from pipeline.results.runs import (
    EMBEDDING_METRICS,
    CompareError,
    by_seed,
    experiment_runs,
    name_and_params,
    paths_tables,
    trained_on,
)
from pipeline.results.statistics import mean_interval, over_runs_and_paths, suite_estimates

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
    for run in experiment_runs(document):
        name, params = name_and_params(run)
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


def summary_document(document) -> dict:
    """``reports/summary.json``: per algorithm, curriculum and suite, the mean over seeds with its
    95% bootstrap interval and each seed's value, of success, faithful success and the paper's
    reward; each baseline's and each ablation's the same way, under ``"pilot"``, ``"tour"`` and ``"ablations"``;
    the encoders' test-pair measures under ``"encoders"``."""
    agents, left_out = by_seed(document)
    summary: dict = {}
    for algo in (a for a in ALGOS if a in agents):
        summary[algo] = _suite_summaries(agents[algo])
        for condition in (*BASELINES, *ABLATIONS):
            seeds = by_seed(document, condition)[0].get(algo)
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


PER_PATH_RATES = {"faithful_rate": "faithful", "success_rate": "success"}  # faithful first: the headline
PER_PATH_REWARDS = {"reward": "reward", "reward_strict": "reward_strict"}  # the paper reading, the strict one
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


def per_path_summary(runs: dict[str, Path]) -> dict:
    """Per curriculum and suite, :func:`~pipeline.results.statistics.suite_estimates` of the agent's
    faithful success and success per path (``paths.csv``) over ``runs`` (a label, such as ``"seed 5"``,
    -> a run's ``reports/eval`` folder, or a copy of it): the stratified bootstrap for the paper's fixed
    paths, the two-level one for drawn paths (the holdout, its parts, its one-language rewritings).
    Every run must have flown the same paths."""
    summary: dict = {
        "runs": list(runs),
        "machines": {label: trained_on(Path(folder)) for label, folder in runs.items()},
    }
    for curriculum, by_run in paths_tables(runs).items():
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
            drawn = is_drawn(name)
            entry = {**_stratified_entry(matrix, drawn), **_same_start_over_runs(runs, curriculum, name)}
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
                        summary[curriculum][part] = _stratified_entry(subset, drawn=True)
    return summary


def is_drawn(suite_name: str) -> bool:
    """Whether a suite's paths are a random draw (the holdout and its one-language rewritings), not a list."""
    return suite_name == HOLDOUT or holdout_language(suite_name) is not None


def _stratified_entry(matrix: dict[str, pd.DataFrame], drawn: bool = False) -> dict:
    """A suite's rows of ``paths.csv`` per run -> its number of paths and the estimates
    (:func:`~pipeline.results.statistics.suite_estimates`, two-level where the paths are ``drawn``) of
    each rate, and of each reading of the reward, where the rows have it; under ``checks``, the same
    for each ablation and baseline rate (:data:`PER_PATH_CHECKS`)."""
    first = next(iter(matrix.values()))

    def estimates(column: str) -> dict:
        return suite_estimates(np.stack([rows[column].to_numpy() for rows in matrix.values()]), drawn)

    entry: dict = {"paths": len(first)}
    for column, measure in {**PER_PATH_RATES, **PER_PATH_REWARDS}.items():
        if column in first:
            entry[measure] = estimates(column)
    entry["checks"] = {column: estimates(column) for column in PER_PATH_CHECKS if column in first}
    return entry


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
    for curriculum, by_run in paths_tables(runs).items():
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
                    entry[f"{measure}_{side}"] = over_runs_and_paths(matrix, episodes, drawn=is_drawn(name))
                own_mean, zero_shot = entry[f"{measure}_own"]["mean"], entry[f"{measure}_zero_shot"]["mean"]
                entry[f"{measure}_ratio"] = None if own_mean == 0 else round(zero_shot / own_mean, 4)
            out["curricula"].setdefault(curriculum, {})[name] = entry
    if not out["curricula"]:
        raise CompareError(
            f"no run flew a suite in {language} ({', '.join(zero_shot_suites) or 'none has it'}): add it to "
            "evaluate.suites, with the language in pairs.languages"
        )
    return out


def paired_summary(runs: dict[str, Path], baseline: dict[str, Path], curricula: Iterable[str] | None = None) -> dict:
    """Per curriculum and suite that both flew, ``runs`` against ``baseline`` (label -> a run's
    ``reports/eval`` folder, the same seeds in the same order): each one's mean faithful success and
    success, and their difference paired by seed and path (run ``i`` of one against run ``i`` of the
    other, path by path), with its interval (:func:`~pipeline.results.statistics.suite_estimates` of
    the differences: two-level for drawn paths); only ``curricula`` if given."""
    if len(runs) != len(baseline):
        raise CompareError(
            f"a paired difference needs as many runs on each side, the same seeds in the same order: "
            f"{len(runs)} against {len(baseline)}"
        )
    ours, theirs = paths_tables(runs, curricula), paths_tables(baseline, curricula)
    out: dict = {"runs": list(runs), "baseline": list(baseline), "curricula": {}}
    for curriculum in (c for c in ours if c in theirs):
        for name in ours[curriculum][next(iter(runs))].suite.unique():
            sides = []
            for tables in (ours[curriculum], theirs[curriculum]):
                rows = [table[table.suite == name] for table in tables.values()]
                sides.append(rows)
            if any(r.empty for r in sides[1]) or any(
                r.path.tolist() != sides[0][0].path.tolist() for r in [*sides[0], *sides[1]]
            ):
                continue  # a suite the baseline did not fly, or on other paths: nothing to pair
            parts = {name: None}
            if name == HOLDOUT and "through_bottom_sides" in sides[0][0]:  # and its parts, as per_path_summary
                parts.update(HOLDOUT_PARTS)
            for part, through in parts.items():
                chosen = [
                    [r if through is None else r[r.through_bottom_sides == through] for r in rows] for rows in sides
                ]
                if chosen[0][0].empty:
                    continue
                out["curricula"].setdefault(curriculum, {})[part] = _paired_entry(*chosen, drawn=is_drawn(name))
    if not out["curricula"]:
        raise CompareError("the two sides share no curriculum and suite flown on the same paths")
    return out


def _paired_entry(ours: list[pd.DataFrame], theirs: list[pd.DataFrame], drawn: bool) -> dict:
    """One suite's rows of ``paths.csv`` per run on each side -> both means and the paired difference."""
    entry: dict = {"paths": len(ours[0])}
    for column, measure in PER_PATH_RATES.items():
        a, b = (np.stack([r[column].to_numpy(dtype=float) for r in rows]) for rows in (ours, theirs))
        difference = suite_estimates(a - b, drawn)
        entry[measure] = {
            "runs": round(float(a.mean()), 4),
            "baseline": round(float(b.mean()), 4),
            "difference": difference["mean"],
            "ci95": difference["mean_ci95"],
        }
    return entry
