"""The Markdown tables of ``python -m pipeline compare``, each made from a summary (``pipeline.results.summaries``)
or a ``dvc exp show`` document: what the README, docs/ and the results page quote."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

from pipeline.config.params import ALGOS
from pipeline.evaluation.evaluate import (
    BASELINES,
    HOLDOUT_PARTS,
    TOUR_BASELINE,
    title,
)
from pipeline.evaluation.policies import ABLATIONS
from pipeline.language.lexicon import default_lexicon
from pipeline.language.suites import (
    SEEN,
    listed_suite_names,
    paper_average,
    seen_suite,
    suite,
)
from pipeline.results.protocols import ZERO_SHOT_TARGET, Target
from pipeline.results.runs import (
    EMBEDDING_METRICS,
    CompareError,
    experiment_runs,
    name_and_params,
    run_suites,
    runs_by_algo,
)
from pipeline.results.statistics import mean_interval
from pipeline.results.summaries import (
    ENCODER_MEASURES,
    PER_LANGUAGE_MEASURES,
    PER_PATH_CHECKS,
    PER_PATH_RATES,
    PER_PATH_REWARDS,
    is_drawn,
    per_path_summary,
)

# What the intervals over runs and paths hold (pipeline.results.statistics.suite_estimates).
INTERVALS = (
    "stratified for the paper's paths (runs resampled within each path), two-level for drawn ones (paths, then "
    "whole runs)"
)


def encoders_markdown(document) -> str:
    """The encoders' test-pair measures (stage ``embedding_report``) of each run in ``document``,
    pair accuracy and text-to-image retrieval per language where the runs have them, and their mean
    over the runs [95% bootstrap interval over runs]: for runs that stop at the encoders
    (``dvc exp run embedding_report``) as for whole ones. The runs are ordered by seed."""
    runs = []
    codes: dict[str, dict] = {key: {} for key in PER_LANGUAGE_MEASURES}  # the languages each one has, in order
    for run in experiment_runs(document):
        name, params = name_and_params(run)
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


def _value_cell(value: float, ci: Sequence[float] | None, spec: str) -> str:
    """``value [low, high]`` formatted with ``spec``; the value alone where there is no interval."""
    return f"{value:{spec}}" + ("" if ci is None else f" [{ci[0]:{spec}}, {ci[1]:{spec}}]")


def _interval_cell(entry: dict | None, spec: str) -> str:
    """``mean [low, high]`` of a :func:`mean_interval` entry, formatted with ``spec``; "–" for none."""
    return "–" if not entry else _value_cell(entry["mean"], entry["ci95"], spec)


def _percent_cell(entry: dict | None) -> str:
    return _interval_cell(entry, ".0%")


def _estimate_cell(entry: dict | None, key: str = "mean", spec: str = ".0%") -> str:
    """``key`` (``mean`` or ``iqm``) of a ``suite_estimates`` entry with its interval; "–" for none."""
    return "–" if entry is None else _value_cell(entry[key], entry[f"{key}_ci95"], spec)


def rate_cell(metrics: Mapping, rate: str) -> str:
    """A suite's ``success`` or ``faithful`` rate with its 95% Wilson interval, from evaluation metrics
    (:func:`pipeline.evaluation.evaluate.summarize`'s keys): ``94% [88%, 98%]``."""
    return _value_cell(metrics[f"{rate}_rate"], metrics[f"{rate}_ci95"], ".0%")


RATES_COLUMNS = ("suite", "faithful", "success", "reward (paper reading)", "strict reward", "episodes")


def rates_table(labels: Sequence[str], runs: Sequence[tuple[Sequence[str], Mapping]], suites: Sequence[str]) -> str:
    """A row a run and suite: the run's ``labels`` cells, the suite, faithful success and success with
    their 95% Wilson intervals over its episodes, both readings' mean reward and the episodes; ``runs``:
    each run's label cells and its evaluation metrics (suite -> :func:`summarize`'s keys)."""
    columns = (*labels, *RATES_COLUMNS)
    numeric = [all(cells[i].isdigit() for cells, _ in runs) for i in range(len(labels))]  # seeds: right-aligned
    rule = (
        "|" + "".join("---:|" if right else "---|" for right in numeric) + "---|" + "---:|" * (len(RATES_COLUMNS) - 1)
    )
    lines = ["| " + " | ".join(columns) + " |", rule]
    for cells, metrics in runs:
        for name in suites:
            m = metrics[name]
            row = [*cells, name, rate_cell(m, "faithful"), rate_cell(m, "success")]
            row += [f"{m['reward']:.1f}", f"{m['reward_strict']:.1f}", str(m["episodes"])]
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def mean_rates_table(columns: Mapping[str, Sequence[Mapping]], suites: Sequence[str]) -> str:
    """A row a suite, a column a setting: the mean over that setting's runs of faithful success,
    success and the paper reading's reward (``faithful / success / reward``)."""
    lines = ["| suite | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    for name in suites:
        cells = []
        for runs in columns.values():
            means = [sum(m[name][key] for m in runs) / len(runs) for key in ("faithful_rate", "success_rate", "reward")]
            cells.append(f"{means[0]:.0%} / {means[1]:.0%} / {means[2]:.1f}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def budgets_table(agents: Mapping[str, Mapping[str, Mapping]]) -> str:
    """What each run's agents trained with and how long it took, from their records (``agent.json``):
    run label -> curriculum -> record."""
    lines = [
        "| run | curriculum | algorithm | env steps | envs | network | training wall time | env steps/s | machine |",
        "|---|---|---|---:|---:|---|---:|---:|---|",
    ]
    for label, by_curriculum in agents.items():
        for curriculum, record in by_curriculum.items():
            settings = record["settings"]
            cells = [label, curriculum, f"{record['algo'].upper()} ({settings.get('backend', 'sb3')})"]
            cells += [f"{record['steps']:,}", str(settings["n_envs"]), str(settings["net_arch"])]
            cells += [f"{record['wall_time_s'] / 60:.1f} min", f"{record['env_steps_per_s']:.0f}", record["machine"]]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def selection_table(selection: dict) -> str:
    """:func:`pipeline.results.selection.select` as Markdown: a row a candidate, then the one chosen."""
    lines = [
        f"| candidate | {selection['chosen_on']}: faithful | per seed | paired against the best | encoders, worst "
        "| training wall time a seed | eligible |",
        "|---|---:|---|---:|---:|---:|---|",
    ]
    for name, row in selection["candidates"].items():
        against = row.get("against_best")
        cells = [
            name + (" (default)" if name == selection["default"] else ""),
            _value_cell(row["faithful"], row["faithful_ci95"], ".0%"),
            ", ".join(f"{v:.0%}" for v in row["per_seed"]),
            "–"
            if against is None
            else f"[{against[0]:+.0%}, {against[1]:+.0%}]" + (" (tie)" if row.get("tied_with_best") else ""),
            "–" if row["encoders_min"] is None else f"{row['encoders_min']:.3f}",
            "–" if row["training_minutes"] is None else f"{row['training_minutes']:.0f} min",
            "yes" if row["eligible"] else "no: " + "; ".join(row["reasons"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    chosen = selection["chosen"]
    lines += ["", f"Chosen: **{chosen}**." if chosen else "Chosen: none (no candidate is eligible)."]
    return "\n".join(lines)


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


def machines_line(machines: dict[str, str | None]) -> str:
    """ "Trained on: 4 runs on A; 1 run on B": how many of the runs trained on each machine."""
    counts = Counter(machine or "a machine not recorded" for machine in machines.values())
    parts = [f"{n} run{'s' if n > 1 else ''} on {machine}" for machine, n in counts.items()]
    return "Trained on: " + "; ".join(parts) + "."


def _curricula(summary: dict) -> dict[str, dict]:
    """The curricula of a :func:`per_path_summary`, without its ``runs`` and ``machines``."""
    return {c: suites for c, suites in summary.items() if c not in ("runs", "machines")}


def per_path_table(summary: dict) -> str:
    """The suites of :func:`per_path_summary`, one row each: faithful success and success, mean and
    IQM, each with its 95% bootstrap interval over runs and paths (:data:`INTERVALS`); both readings of the
    reward (mean and interval); the same-start share of parted pairs; each run's faithful success."""

    lines = [
        f"Runs: {', '.join(summary['runs'])}. Per path, each run's rate over its episodes; mean and interquartile "
        f"mean (IQM) over runs and paths, with 95% bootstrap intervals, {INTERVALS}. "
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
    success and the reward's paper reading (mean over runs and paths, 95% bootstrap
    interval), and four of :func:`checks_table`'s columns (:data:`HEADLINE_CHECKS`); the rest on the
    results page."""
    lines = [
        f"{machines_line(summary['machines'])} Mean over {len(summary['runs'])} runs and the paths [95% bootstrap "
        f"interval: {INTERVALS}].",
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


def _summary_cells(entry: dict) -> list[str]:
    """A suite of :func:`per_path_summary` as table cells: faithful success, success, reward."""
    cells = [_estimate_cell(entry["faithful"]), _estimate_cell(entry["success"])]
    return cells + [_estimate_cell(entry.get("reward"), spec=".1f")]


def protocol_table(summary: dict, label: str, runs: Mapping[str, Path], curricula: Sequence[str]) -> str:
    """For each of ``curricula`` and each suite of :func:`per_path_summary` but ``seen``, the summary's
    row (called ``label``: over its runs and paths) beside each of ``runs`` (label -> a run's
    ``reports/eval`` folder: one seed; its rates on the paper's paths with Wilson intervals over the
    episodes, on drawn paths with the two-level bootstrap's over the paths): the default protocol
    beside another."""
    lines = [
        "| curriculum | suite | run | faithful | success | reward |",
        "|---|---|---|---:|---:|---:|",
    ]
    over_paths: dict[str, dict] = {}  # each run's per_path_summary, every curriculum, made once
    for curriculum in curricula:
        flown = {label: run_suites(folder, curriculum) for label, folder in runs.items()}
        for run, folder in runs.items():
            if run not in over_paths:
                over_paths[run] = per_path_summary({run: folder})
        for name, entry in _curricula(summary)[curriculum].items():
            if name == SEEN:
                continue
            lines.append(f"| {curriculum} | {name} | {label} | " + " | ".join(_summary_cells(entry)) + " |")
            for run, suites in flown.items():
                if name not in suites:
                    raise CompareError(f"{run}: its {curriculum} agent did not fly {name}")
                m = suites[name]
                if is_drawn(name) or name in HOLDOUT_PARTS:
                    cells = [_estimate_cell(over_paths[run][curriculum][name][k]) for k in ("faithful", "success")]
                else:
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
    over runs and paths with its 95% bootstrap interval, beside the agent's faithful success
    and success ("–" where the runs have no such column)."""
    columns = list(PER_PATH_CHECKS)
    lines = [
        f"Ablations and baselines: each one's rate per path and run, mean over runs and paths [95% bootstrap "
        f"interval: {INTERVALS}], flown from the agent's episode seeds.",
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


def zero_shot_table(summary: dict) -> str:
    """:func:`zero_shot_summary` as a table: each zero-shot suite beside its routes in the curriculum's
    own languages, and the ratio against :data:`ZERO_SHOT_TARGET`."""
    runs = len(summary["runs"])
    interval = (
        f"bootstrap over runs and paths, {INTERVALS}"
        if runs > 1
        else "Wilson, over the run's episodes; two-level over the drawn paths"
    )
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


def targets_markdown(summary: dict, targets: Sequence[Target]) -> str:
    """Each target beside its suite's mean over runs and paths with the bootstrap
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


def paired_table(summary: dict) -> str:
    """:func:`~pipeline.results.summaries.paired_summary` as Markdown: per curriculum and suite, both
    sides' means and their paired difference with its 95% interval."""
    lines = [
        f"Runs: {', '.join(summary['runs'])}; against: {', '.join(summary['baseline'])}. The difference of "
        "the means, paired by seed (the runs in order) and path, with its 95% bootstrap interval "
        "(stratified for the paper's paths, two-level for drawn ones).",
        "",
        "| curriculum | suite | paths | faithful | against | difference | success | against | difference |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for curriculum, suites in summary["curricula"].items():
        for name, entry in suites.items():
            cells = [curriculum, name, str(entry["paths"])]
            for measure in PER_PATH_RATES.values():
                e = entry[measure]
                difference = _value_cell(e["difference"], e["ci95"], "+.0%")
                cells += [f"{e['runs']:.0%}", f"{e['baseline']:.0%}", difference]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
