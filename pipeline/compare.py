"""``python -m pipeline compare``: the paper's SAC / PPO / DDPG tables from ``dvc exp show --json``.

Train the three with ``dvc exp run --queue -S algo=sac,ppo,ddpg`` and ``dvc queue start``; this
turns the experiments' evaluation metrics (``reports/eval/<curriculum>/metrics.json``) into one
Markdown table per suite: each path with this project's reward and success per algorithm beside
the paper's reward. Per algorithm the first experiment that has evaluation metrics is used (the
workspace first, then the experiments as ``dvc exp show`` lists them); the table says which.
"""

from __future__ import annotations

import json
import subprocess
from collections.abc import Iterator

from pipeline.lexicon import default_lexicon
from pipeline.params import ALGOS
from pipeline.suites import SEEN, seen_suite, suite, suite_title

METRICS_PREFIX = "reports/eval/"
METRICS_SUFFIX = "/metrics.json"


class CompareError(RuntimeError):
    """The experiments document is not what ``dvc exp show --json`` writes, or has no evaluations."""


def exp_show_document() -> list:
    """Run ``dvc exp show --json`` in the current folder."""
    try:
        done = subprocess.run(["dvc", "exp", "show", "--json"], capture_output=True, text=True, check=True)
    except FileNotFoundError:
        raise CompareError("`dvc` is not on PATH: activate the project's environment") from None
    except subprocess.CalledProcessError as error:
        raise CompareError(f"`dvc exp show --json` failed: {error.stderr.strip()}") from None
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


def evaluated_runs(document) -> list[tuple[str, dict[str, dict], dict]]:
    """Every run with evaluation metrics: (experiment name, curriculum -> its metrics, its params)."""
    found = []
    for run in _runs(document):
        data = run["data"]
        params = ((data.get("params") or {}).get("params.yaml") or {}).get("data") or {}
        evaluations = {
            file[len(METRICS_PREFIX) : -len(METRICS_SUFFIX)]: (entry or {}).get("data")
            for file, entry in (data.get("metrics") or {}).items()
            if file.startswith(METRICS_PREFIX) and file.endswith(METRICS_SUFFIX)
        }
        evaluations = {c: m for c, m in evaluations.items() if m}
        if params.get("algo") in ALGOS and evaluations:
            found.append((run.get("name") or run.get("rev") or "?", evaluations, params))
    if not found:
        raise CompareError(
            "no experiment in the document has evaluation metrics (reports/eval/<curriculum>/metrics.json): "
            "run `dvc repro` or `dvc exp run` first"
        )
    return found


def runs_by_algo(document) -> dict[str, tuple[str, dict[str, dict], dict]]:
    """Algorithm -> its first evaluated run: (experiment name, curriculum -> metrics, params)."""
    chosen: dict[str, tuple[str, dict[str, dict], dict]] = {}
    for run in evaluated_runs(document):
        chosen.setdefault(run[2]["algo"], run)
    return chosen


def seeds_markdown(document) -> str:
    """Per algorithm, curriculum and suite: mean ± standard deviation over the runs' seeds.

    For ``dvc exp run --queue -S seed=0,1,2``: each seed is a whole pipeline (data, encoders,
    agents), so the spread is that of the entire method. A seed met twice counts once (the first run).
    Per algorithm, the first run's params are the reference: a run whose params differ in anything
    but ``seed`` (other steps, shaping, ...) measures another setting and is left out, by name.
    """
    by_algo: dict[str, dict[int, dict[str, dict]]] = {}
    reference: dict[str, dict] = {}
    left_out: list[str] = []
    for name, evaluations, params in evaluated_runs(document):
        algo, setting = params["algo"], {k: v for k, v in params.items() if k != "seed"}
        if reference.setdefault(algo, setting) != setting:
            left_out.append(f"`{name}`")
            continue
        by_algo.setdefault(algo, {}).setdefault(params.get("seed"), evaluations)
    lines = [
        "Mean ± standard deviation (population) over seeds of each suite's success rate and paper reward.",
        *([f"Left out, their params differ in more than the seed: {', '.join(left_out)}."] if left_out else []),
        "",
        "| algo | curriculum | suite | seeds | success | reward |",
        "|---|---|---|---|---:|---:|",
    ]
    for algo in (a for a in ALGOS if a in by_algo):
        seeds = dict(sorted(by_algo[algo].items()))  # in seed order, whatever the document's
        curricula = list(dict.fromkeys(c for evaluations in seeds.values() for c in evaluations))
        for curriculum in curricula:
            suites = list(dict.fromkeys(s for e in seeds.values() for s in e.get(curriculum, {})))
            for name in suites:
                values = {seed: e[curriculum][name] for seed, e in seeds.items() if name in e.get(curriculum, {})}
                success = [v["success_rate"] for v in values.values()]
                reward = [v["reward"] for v in values.values()]
                lines.append(
                    f"| {algo} | {curriculum} | {name} | {', '.join(map(str, values))} | "
                    f"{_mean_std(success, percent=True)} | {_mean_std(reward)} |"
                )
    return "\n".join(lines)


def _mean_std(values: list[float], percent: bool = False) -> str:
    mean = sum(values) / len(values)
    std = (sum((v - mean) ** 2 for v in values) / len(values)) ** 0.5
    return f"{mean:.0%} ± {std:.0%}" if percent else f"{mean:.1f} ± {std:.1f}"


def _cell(entry: dict | None) -> str:
    if not entry:
        return "–"
    return f"{entry['reward']:.1f} ({entry['success_rate']:.0%})"


def _paper(value) -> str:
    return "–" if value is None else f"{value:g}"


def _columns_note(chosen: dict, algos: list[str]) -> str:
    return (
        "Reward is the paper's; ours: mean reward (success rate) over the evaluation episodes. Columns from: "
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
    return " | ".join(f"{_cell(m)} | {_paper((m or {}).get('paper_reward'))}" for m in per_algo.values())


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
    lexicon = default_lexicon()
    header = "| # | path | " + " | ".join(f"{a.upper()} ours | {a.upper()} paper" for a in algos) + " |"
    rule = "|---:|---|" + "---:|---:|" * len(algos)
    lines = [_columns_note(chosen, algos), ""]
    for curriculum, name, per_algo in _suites(chosen, algos):
        lines += [f"### {curriculum}: {suite_title(name)}", "", header, rule]
        if name == SEEN:
            languages = chosen[algos[0]][2].get("curricula", {}).get(curriculum, {}).get("languages", [])
            entries = seen_suite(languages, lexicon) if languages else []
        else:
            entries = suite(name, lexicon)
        numbers = sorted({int(n) for m in per_algo.values() if m for n in m.get("paths", {})})
        for number in numbers:
            known = number <= len(entries)
            text = entries[number - 1].path.instruction if known else f"path {number}"
            paper = entries[number - 1].paper_reward if known else {}
            cells = [
                f"{_cell((per_algo[a] or {}).get('paths', {}).get(str(number)))} | {_paper(paper.get(a))}"
                for a in algos
            ]
            lines.append(f"| {number} | {text} | " + " | ".join(cells) + " |")
        lines += [f"| | **average** | {_averages(per_algo)} |", ""]
    return "\n".join(lines)
