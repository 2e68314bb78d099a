"""Reading runs: ``dvc exp show --json`` documents (each experiment's params and evaluation metrics) and
runs' ``reports/eval`` folders (their per-path tables). Any error is a :class:`CompareError`."""

from __future__ import annotations

import base64
import fnmatch
import json
import re
import subprocess
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

import pandas as pd

from pipeline.config.params import ALGOS
from pipeline.core.errors import PipelineError
from pipeline.evaluation.evaluate import (
    ABLATIONS_DIR,
    AGENT,
    BASELINES,
)
from pipeline.evaluation.layout import MACHINE_FILE, PARTS_FILE, metrics_file
from pipeline.evaluation.policies import ABLATIONS

METRICS_PREFIX = "reports/eval/"
EMBEDDING_METRICS = "reports/embeddings/metrics.json"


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


def experiment_runs(node) -> Iterator[dict]:
    """Every finished ``{"rev", "name", "data": {"params", "metrics"}}`` entry, depth first, in
    document order."""
    if isinstance(node, list):
        for item in node:
            yield from experiment_runs(item)
    elif isinstance(node, dict):
        if (node.get("executor") or {}).get("state") in UNFINISHED_STATES:
            return
        data = node.get("data")
        if isinstance(data, dict) and "params" in data:
            yield node
        for key in ("experiments", "revs"):
            if node.get(key):
                yield from experiment_runs(node[key])


def name_and_params(run: dict) -> tuple[str, dict]:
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
            baseline, runs = (entry.get("data") or {}).get("metrics") or {}, experiment_runs(entry["experiments"])
        else:  # a commit without experiments, or a run of a document this function wrote (`--save`)
            baseline, runs = {}, experiment_runs([entry] if entry.get("name") else [])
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
    for run in experiment_runs(document):
        name, params = name_and_params(run)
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


def by_seed(document, condition: str = AGENT) -> tuple[dict[str, dict[int, dict[str, dict]]], list[str]]:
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


PATHS_FILE = "paths.csv"


def trained_on(folder: Path) -> str | None:
    """The machine a run's agents trained on (``machine.json`` of its first curriculum), or None."""
    for file in sorted(folder.glob(f"*/{MACHINE_FILE}")):
        return json.loads(file.read_text()).get("trained_on")
    return None


def paths_tables(runs: dict[str, Path], curricula: Iterable[str] | None = None) -> dict[str, dict[str, pd.DataFrame]]:
    """Curriculum -> run label -> its ``paths.csv``, for every curriculum (of ``curricula`` if given)
    that each run flew."""
    if not runs:
        raise CompareError("no runs given: name the reports/eval folders of the seeds")
    wanted = None if curricula is None else set(curricula)
    tables: dict[str, dict[str, pd.DataFrame]] = {}
    for label, folder in runs.items():
        found = sorted(Path(folder).glob(f"*/{PATHS_FILE}"))
        if not found:
            raise CompareError(f"{folder} has no <curriculum>/{PATHS_FILE}: give a run's reports/eval folder")
        for file in found:
            if wanted is None or file.parent.name in wanted:
                tables.setdefault(file.parent.name, {})[label] = pd.read_csv(file)
    for curriculum, by_run in tables.items():
        missing = [label for label in runs if label not in by_run]
        if missing:
            raise CompareError(f"{curriculum}: no {PATHS_FILE} in {', '.join(missing)}")
    return tables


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


# --- A trial's folders, kept as one file --------------------------------------------------------------

BUNDLE_SUFFIX = ".files.json"  # reports/trials/<trial>.files.json: the files of a trial's folder
BUNDLE_FORMAT = "guided-lander files 1"
_unpacked: dict[Path, tempfile.TemporaryDirectory] = {}  # bundle -> where this process unpacked it


def pack_folder(folder: Path, bundle: Path) -> int:
    """Write every file under ``folder`` into the one JSON file ``bundle`` (text as text, anything
    else as base64), paths relative to ``folder``; the number of files."""
    files = {}
    for file in sorted(Path(folder).rglob("*")):
        if file.is_file():
            data = file.read_bytes()
            try:
                files[file.relative_to(folder).as_posix()] = data.decode("utf-8")
            except UnicodeDecodeError:
                files[file.relative_to(folder).as_posix()] = {"base64": base64.b64encode(data).decode("ascii")}
    document = {"format": BUNDLE_FORMAT, "files": files}
    Path(bundle).write_text(json.dumps(document, indent=0, ensure_ascii=False, sort_keys=True) + "\n", encoding="utf-8")
    return len(files)


def unpack_folder(bundle: Path, into: Path) -> Path:
    """Write the files of ``bundle`` (:func:`pack_folder`) under ``into``, as they were; ``into``."""
    try:
        document = json.loads(Path(bundle).read_text(encoding="utf-8"))
        if document.get("format") != BUNDLE_FORMAT:
            raise ValueError(f"not a {BUNDLE_FORMAT!r} file")
        files = document["files"]
    except (OSError, ValueError, KeyError, AttributeError) as error:
        raise CompareError(f"cannot read {bundle} as a folder's files: {error}") from None
    for name, content in files.items():
        target = Path(into) / name
        if Path(name).is_absolute() or ".." in Path(name).parts:
            raise CompareError(f"{bundle} names a file outside its folder: {name!r}")
        target.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, dict):
            target.write_bytes(base64.b64decode(content["base64"]))
        else:
            target.write_text(content, encoding="utf-8")
    return Path(into)


def kept_agents(eval_folder: Path) -> dict[str, dict]:
    """Curriculum -> the agent record (``agent.json``: settings, steps, wall time, machine) a run keeps
    beside its evaluation folder as ``agents/<curriculum>/agent.json``; empty where it keeps none."""
    files = sorted((Path(eval_folder).parent / "agents").glob("*/agent.json"))
    return {f.parent.name: json.loads(f.read_text(encoding="utf-8")) for f in files}


def run_folders(pattern: str, root: Path = Path()) -> dict[str, Path]:
    """The folders ``pattern`` (relative to ``root``) names, by label (the folder as named here): a
    folder, a glob of folders (``reports/confirmation/seed*/eval``), or ``BUNDLE:INNER``, folders inside
    a bundle of files (``reports/trials/kannada_zero_shot.files.json:seed*/eval``), unpacked once."""
    if BUNDLE_SUFFIX + ":" in pattern:
        name, inner = pattern.split(BUNDLE_SUFFIX + ":", 1)
        bundle = Path(root) / (name + BUNDLE_SUFFIX)
        key = bundle.resolve()
        if key not in _unpacked:
            _unpacked[key] = tempfile.TemporaryDirectory(prefix="guided-lander-")
            unpack_folder(bundle, Path(_unpacked[key].name))
        inside = Path(_unpacked[key].name)
        found = sorted(inside.glob(inner), key=_seed_order) if inner else [inside]
        return {f"{name}{BUNDLE_SUFFIX}:{f.relative_to(inside).as_posix()}": f for f in found if f.is_dir()}
    if any(c in pattern for c in "*?["):
        if Path(pattern).is_absolute():  # Path.glob takes relative patterns: glob from the filesystem's root
            found = sorted(Path(Path(pattern).anchor).glob(pattern.lstrip("/")), key=_seed_order)
            return {f.as_posix(): f for f in found if f.is_dir()}
        found = sorted(Path(root).glob(pattern), key=_seed_order)
        return {f.relative_to(root).as_posix(): f for f in found if f.is_dir()}
    return {pattern: Path(root) / pattern}


def _seed_order(folder: Path) -> tuple:
    """Folders in the order of the seeds in their names (seed10 after seed9)."""
    return tuple(int(part) if part.isdigit() else part for part in re.split(r"(\d+)", folder.as_posix()))
