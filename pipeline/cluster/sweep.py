"""A sweep: the experiments of a grid of overrides run as tasks on a Ray cluster, pulled back here.

``python -m pipeline sweep -S seed=10,11,12,13,14 -S algo=sac,ppo`` checks every experiment's params
and the remotes before any task starts, then runs each experiment not yet on the git remote as one
Ray task (:func:`pipeline.cluster.task.run_experiment`), ``--retries`` times again if its worker
dies. One line per task says where it is (queued, running with its stage and steps/s, pushed,
failed) as it changes; one failed experiment leaves the others running. When every task has ended,
the pushed experiments are pulled (``dvc exp pull``), so that ``dvc exp show`` and ``python -m
pipeline compare`` see them as if they had been queued here; the sweep writes their comparison and
a summary of each task: its state, attempts, machine and wall time.

Without ``--address`` Ray starts on this machine (``--num-cpus``), so the same command runs on a
laptop; ``--address auto`` joins the cluster this machine belongs to (``ray start``), and
``ray://host:10001`` one reached through Ray Client. The workers need the project's environment,
the git remote and the DVC remote; and, for a retried training to resume rather than start again,
the checkpoint folder and key (docs/pipeline.md, "Many machines").
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from pipeline.cluster.grid import Experiment, check_experiments, grid
from pipeline.cluster.task import TaskFailed, TaskSpec, dvc_command, git_env, pushed_experiments, run_experiment
from pipeline.config.params import PARAMS_FILE
from pipeline.core.errors import PipelineError

DEFAULT_WORKDIR = Path(tempfile.gettempdir()) / "guided-lander-sweep"  # each worker's clones and logs
DEFAULT_CHECKPOINTS = "~/.cache/guided-lander/checkpoints"  # when $GUIDED_LANDER_CHECKPOINTS is not set
POLL_S = 1.0  # seconds between looks at the tasks
PROGRESS_EVERY_S = 30.0  # a running task's progress line at most this often (a change of state at once)


class SweepError(PipelineError):
    """The sweep cannot start: a remote, the workspace or an override is not as it must be."""


@dataclass
class SweepSettings:
    """What ``python -m pipeline sweep`` was given (see its ``--help``)."""

    overrides: Sequence[str]
    targets: Sequence[str] = ()
    prefix: str = "sweep"
    address: str | None = None
    num_cpus: int | None = None
    cpus_per_task: float = 2
    gpus_per_task: float = 0
    retries: int = 3
    git_remote: str = "origin"
    dvc_remote: str | None = None
    checkpoints: str | None = None
    workdir: str = str(DEFAULT_WORKDIR)
    report: str | None = None
    summary: str | None = None
    progress_every_s: float = PROGRESS_EVERY_S


@dataclass
class Remotes:
    """The sweep's commit and where the workers find it and put their experiments."""

    commit: str
    git_url: str
    dvc_remote: str
    dvc_url: str


class Board:
    """The sweep's progress board, a Ray actor: each task's state, attempts, machine and detail."""

    def __init__(self) -> None:
        self.tasks: dict[str, dict] = {}

    def start(self, name: str, host: str, pid: int) -> int:
        task = self.tasks.setdefault(name, {"attempts": 0})
        task.update(attempts=task["attempts"] + 1, state="running", host=host, pid=pid, detail="started")
        return task["attempts"]

    def update(self, name: str, state: str, detail: str) -> None:
        self.tasks.setdefault(name, {"attempts": 0}).update(state=state, detail=detail)

    def snapshot(self) -> dict[str, dict]:
        return self.tasks


def _command(args: list[str], cwd: Path, what: str) -> str:
    done = subprocess.run(args, cwd=cwd, capture_output=True, text=True, env=git_env())
    if done.returncode != 0:
        raise SweepError(f"{what}: `{' '.join(args)}` failed: {(done.stderr or done.stdout).strip()}")
    return done.stdout


def find_remotes(root: Path, git_remote: str, dvc_remote: str | None) -> Remotes:
    """The commit the sweep runs (HEAD, with nothing of the workspace uncommitted), the git remote's URL
    (which must hold that commit) and the DVC remote's name and URL: each refused with what to do."""
    commit = _command(["git", "rev-parse", "HEAD"], root, "the sweep's commit").strip()
    changed = _command(["git", "status", "--porcelain", "--untracked-files=no"], root, "the workspace").splitlines()
    if changed:
        files = ", ".join(line[3:] for line in changed[:5]) + (" ..." if len(changed) > 5 else "")
        raise SweepError(
            f"the sweep runs commit {commit[:7]} on every worker, and this workspace changes {files}: commit "
            f"(and push) the changes first, or stash them"
        )
    try:
        git_url = _command(["git", "remote", "get-url", git_remote], root, "the git remote").strip()
    except SweepError:
        raise SweepError(
            f"no git remote {git_remote!r}: the workers clone the sweep's commit from it and push their "
            f"experiments to it; `git remote add {git_remote} URL` (a bare repository on shared storage will do)"
        ) from None
    if "://" not in git_url and not git_url.partition(":")[0].count("@") and Path(git_url).expanduser().exists():
        git_url = str((root / Path(git_url).expanduser()).resolve())  # a path: the same on every worker that mounts it
    heads = [
        line.split("\t")[0] for line in _command(["git", "ls-remote", git_url], root, "the git remote").splitlines()
    ]
    if not any(
        subprocess.run(["git", "merge-base", "--is-ancestor", commit, head], cwd=root, capture_output=True).returncode
        == 0
        for head in heads
    ):
        raise SweepError(
            f"commit {commit[:7]} is on no branch of the git remote {git_remote!r} ({git_url}), where the workers "
            f"clone it: `git push {git_remote} HEAD` first"
        )
    from dvc.repo import Repo  # its config merged from every level (project, local, user), paths resolved

    with Repo(str(root)) as repo:
        config = repo.config
    remotes = {name: str(remote["url"]) for name, remote in config.get("remote", {}).items()}
    dvc_remote = dvc_remote or config.get("core", {}).get("remote")
    if dvc_remote is None:
        raise SweepError(
            "no DVC remote: the workers push their experiments' outputs to it, and the sweep pulls them from "
            "it; `dvc remote add -d NAME URL` (S3, SSH, a shared folder), or give --dvc-remote NAME"
        )
    if dvc_remote not in remotes:
        raise SweepError(f"no DVC remote {dvc_remote!r}; the project's: {', '.join(sorted(remotes)) or 'none'}")
    dvc_url = remotes[dvc_remote]
    return Remotes(commit, git_url, dvc_remote, dvc_url)


def check_targets(root: Path, targets: Sequence[str]) -> None:
    """Every target a stage of ``dvc.yaml`` (``evaluate@telugu`` as DVC names it), or a refusal naming them."""
    if not targets:
        return
    stages = _command(dvc_command("stage", "list", "--name-only"), root, "the stages").split()
    unknown = [target for target in targets if target not in stages]
    if unknown:
        raise SweepError(f"no stage {', '.join(map(repr, unknown))} in dvc.yaml; its stages: {', '.join(stages)}")


def _checkpoints(settings: SweepSettings) -> str:
    from pipeline.stages.train_agent import CHECKPOINTS_VARIABLE

    chosen = settings.checkpoints or os.environ.get(CHECKPOINTS_VARIABLE) or DEFAULT_CHECKPOINTS
    return str(Path(chosen).expanduser().resolve())


@dataclass
class TaskState:
    """The sweep's view of one experiment."""

    experiment: Experiment
    state: str = "queued"
    detail: str = ""
    attempts: int = 0
    host: str = ""
    machine: str = ""
    wall_s: float | None = None
    error: str = ""
    shown: tuple = field(default=(), repr=False)
    shown_at: float = field(default=0.0, repr=False)

    def row(self) -> dict:
        return {
            "name": self.experiment.name,
            "overrides": list(self.experiment.overrides),
            "state": self.state,
            "attempts": self.attempts,
            "host": self.host,
            "machine": self.machine,
            "wall_s": self.wall_s,
            **({"error": self.error} if self.error else {}),
        }


def _start_ray(settings: SweepSettings):
    import ray

    if settings.address:
        ray.init(address=settings.address, logging_level=logging.WARNING, log_to_driver=False)
    else:
        ray.init(
            num_cpus=settings.num_cpus, include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False
        )
    return ray


def _failure(error: BaseException) -> str:
    """A task's error as one message: Ray wraps what the task raised; a lost worker is said so."""
    cause = getattr(error, "cause", None)
    if isinstance(cause, TaskFailed | PipelineError):
        return str(cause)
    return f"{type(error).__name__}: {str(error).strip().splitlines()[0] if str(error).strip() else ''}"


def run_sweep(settings: SweepSettings, root: Path, task: Callable[[TaskSpec], dict] = run_experiment, out=print) -> int:
    """Run the sweep ``settings`` describes from the project in ``root``; 0 when every experiment was
    pushed (by now or before), 1 when one failed."""
    with open(root / PARAMS_FILE, encoding="utf-8") as f:
        document = yaml.safe_load(f)
    experiments = grid(settings.overrides, settings.targets, settings.prefix)
    check_experiments(document, experiments)
    check_targets(root, settings.targets)
    remotes = find_remotes(root, settings.git_remote, settings.dvc_remote)
    already = pushed_experiments(remotes.git_url, remotes.commit)
    states = {e.name: TaskState(e) for e in experiments}
    for name in already & set(states):
        states[name].state = "pushed earlier"
    todo = [e for e in experiments if e.name not in already]
    out(
        f"sweep: {_experiments(len(experiments))} of commit {remotes.commit[:7]}, "
        f"{len(experiments) - len(todo)} pushed earlier; git remote {remotes.git_url}, "
        f"DVC remote {remotes.dvc_remote} ({remotes.dvc_url})"
    )
    if todo:
        run_tasks(settings, remotes, todo, states, task, out)
    pushed = [e.name for e in experiments if states[e.name].state in ("pushed", "pushed earlier")]
    if pushed:
        _command(
            dvc_command("exp", "pull", "-r", remotes.dvc_remote, settings.git_remote, *pushed), root, "dvc exp pull"
        )
        out(f"sweep: pulled {_experiments(len(pushed))}: `dvc exp show` lists them")
        _write_comparison(settings, pushed, out)
    rows = [states[e.name].row() for e in experiments]
    out(summary_markdown(rows))
    if settings.summary:
        Path(settings.summary).write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    return 0 if all(row["state"].startswith("pushed") for row in rows) else 1


def _experiments(count: int) -> str:
    return f"{count} experiment{'s' * (count != 1)}"


def run_tasks(settings, remotes: Remotes, todo: list[Experiment], states: dict, task, out) -> None:
    """Every experiment of ``todo`` a Ray task; ``states`` follows them until each has ended."""
    ray = _start_ray(settings)
    try:
        board = ray.remote(Board).options(num_cpus=0).remote()
        runner = ray.remote(task).options(
            num_cpus=settings.cpus_per_task, num_gpus=settings.gpus_per_task, max_retries=settings.retries
        )
        checkpoints = _checkpoints(settings)
        pending = {}
        for experiment in todo:
            spec = TaskSpec(
                experiment.name,
                experiment.overrides,
                tuple(settings.targets),
                remotes.commit,
                remotes.git_url,
                remotes.dvc_remote,
                remotes.dvc_url,
                checkpoints,
                settings.workdir,
                board,
            )
            pending[runner.remote(spec)] = experiment.name
            _show(states[experiment.name], out, settings.progress_every_s, force=True)
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=POLL_S)
            try:
                board_view = ray.get(board.snapshot.remote(), timeout=30)
            except Exception:  # noqa: BLE001 - the board's node died: the tasks go on without it
                board_view = {}
            for name, view in board_view.items():
                state = states[name]
                if state.state in ("queued", "running"):
                    state.state, state.detail = view.get("state", state.state), view.get("detail", "")
                state.attempts, state.host = view.get("attempts", state.attempts), view.get("host", state.host)
            for ref in ready:
                state = states[pending.pop(ref)]
                try:
                    result = ray.get(ref)
                    state.state, state.detail = result["state"], result.get("log", "")
                    state.host, state.machine, state.wall_s = result["host"], result["machine"], result["wall_s"]
                    state.attempts = max(state.attempts, result["attempt"])
                except Exception as error:  # noqa: BLE001 - one failed experiment leaves the others running
                    state.state, state.error = "failed", _failure(error)
                    state.detail = state.error.splitlines()[0]
            for name in states:
                _show(states[name], out, settings.progress_every_s)
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    finally:
        ray.shutdown()


def _show(state: TaskState, out, every_s: float, force: bool = False) -> None:
    """One progress line for ``state``: at once for a new state or attempt, at most every ``every_s``
    seconds for a running task's new detail (its stage, its steps/s)."""
    now = time.monotonic()
    new_state = (state.state, state.attempts) != state.shown[:2]
    new_detail = state.detail != (state.shown[2] if state.shown else None) and now - state.shown_at >= every_s
    if not (force or new_state or new_detail):
        return
    where = f" on {state.host}" if state.host else ""
    attempt = f" (attempt {state.attempts})" if state.attempts > 1 else ""
    out(f"sweep: {state.experiment.name}: {state.state}{attempt}{where}{': ' + state.detail if state.detail else ''}")
    state.shown, state.shown_at = (state.state, state.attempts, state.detail), now


def _write_comparison(settings: SweepSettings, names: list[str], out) -> None:
    """The pulled experiments' comparison (``python -m pipeline compare``'s tables), to ``--report``
    or the screen; experiments that ran no evaluation are said to have none."""
    from pipeline.results.runs import CompareError, exp_show_document, select_runs
    from pipeline.results.tables import comparison_markdown

    try:
        runs = [
            run
            for run in select_runs(exp_show_document(all_commits=True), f"{settings.prefix}-*")
            if run.get("name") in names
        ]
        text = comparison_markdown(runs)
    except (CompareError, KeyError, ValueError) as error:
        text = f"(no comparison: {error})\n"
    if settings.report:
        Path(settings.report).write_text(text, encoding="utf-8")
        out(f"sweep: comparison written to {settings.report}")
    else:
        out(text)


def summary_markdown(rows: list[dict]) -> str:
    """The sweep's summary: a row an experiment."""
    lines = ["| experiment | overrides | state | attempts | machine | wall time |", "|---|---|---|---:|---|---:|"]
    for row in rows:
        wall = f"{row['wall_s'] / 60:.1f} min" if row["wall_s"] is not None else ""
        machine = f"{row['host']}: {row['machine']}" if row["machine"] else row["host"]
        state = row["state"] + (f" ({row['error'].splitlines()[0][:80]})" if row.get("error") else "")
        lines.append(
            f"| {row['name']} | {' '.join(row['overrides'])} | {state} | {row['attempts']} | {machine} | {wall} |"
        )
    return "\n".join(lines)
