"""One experiment of a sweep, on whichever worker Ray gives it (:func:`run_experiment`).

The task clones the sweep's commit from the git remote into a folder of its own, runs ``dvc exp run``
there with the experiment's overrides, and pushes the experiment (``dvc exp push``: its outputs to
the DVC remote, its git ref to the git remote). Everything it prints goes to ``<workdir>/<name>.log``
on the worker, an attempt after another, each under a line naming the attempt, its process and its
machine; the stage and the progress bars' steps/s go to the sweep's progress board as they change.

Trainings keep their checkpoints under ``$GUIDED_LANDER_CHECKPOINTS`` (the sweep's ``--checkpoints``),
keyed by everything that defines the run and not by the clone's folder: a task whose worker died is
run again by Ray and its training resumes from the last checkpoint the first attempt left there,
on any machine that shares that folder (and the checkpoint key, ``pipeline.core.integrity``).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.core.errors import PipelineError
from pipeline.core.machine import machine_description
from pipeline.core.processes import die_with_parent

GIT_REMOTE = "origin"  # the clone's name for the git remote it was cloned from
LOG_TAIL = 25  # lines of a failed task's log in its error
REPORT_EVERY_S = 2.0  # seconds between a running task's progress reports
STAGE_LINE = re.compile(r"Running stage '([^']+)'")
# A tqdm bar, its rate the first thing after the times (a postfix may follow):
# "train_agent telugu:  45%|####5     | 90000/200000 [01:51<02:15, 812.31step/s]"
BAR = re.compile(
    r"(?P<label>[^:\r\n|]+?):\s+(?P<percent>\d+)%\|[^|]*\|[^\[]*\[[\d:]+<[\d:?]+,\s*(?P<rate>[\d.]+)(?P<unit>[^\s,\]]+)"
)


class TaskFailed(PipelineError):
    """An experiment's step ended with an error: the step, its exit status and the log's last lines."""


@dataclass(frozen=True)
class TaskSpec:
    """Everything a worker needs to run one experiment of the sweep (sent to it by Ray)."""

    name: str
    overrides: tuple[str, ...]
    targets: tuple[str, ...]
    commit: str
    git_url: str
    dvc_remote: str  # its name: the clone's .dvc/config (or this one's local entry) has it
    dvc_remote_url: str
    checkpoints: str
    workdir: str
    board: object = field(default=None, compare=False)  # the sweep's progress board (a Ray actor), if any


def experiment_ref_prefix(commit: str) -> str:
    """Where DVC keeps the experiments of the baseline ``commit``: ``refs/exps/ab/cdef.../<name>``."""
    return f"refs/exps/{commit[:2]}/{commit[2:]}/"


def pushed_experiments(git_url: str, commit: str) -> set[str]:
    """The names of the experiments of ``commit`` that the git remote holds (``git ls-remote``)."""
    prefix = experiment_ref_prefix(commit)
    done = subprocess.run(
        ["git", "ls-remote", git_url, f"{prefix}*"], capture_output=True, text=True, env=git_env(), check=False
    )
    if done.returncode != 0:
        raise PipelineError(f"cannot read the git remote {git_url}: {done.stderr.strip()}")
    return {line.split("\t", 1)[1].removeprefix(prefix) for line in done.stdout.splitlines() if "\t" in line}


def git_env() -> dict[str, str]:
    return {**os.environ, "GIT_TERMINAL_PROMPT": "0"}  # a remote that asks for a password fails instead of waiting


def dvc_command(*args: str) -> list[str]:
    """``dvc ARGS`` with this interpreter's DVC, whatever is on PATH."""
    return [sys.executable, "-m", "dvc", *args]


def _report(board, method: str, *args) -> None:
    """Tell the progress board, if there is one; a board that is gone (its node died) is not the task's fault."""
    if board is None:
        return
    with contextlib.suppress(Exception):  # progress is a courtesy: the experiment goes on without it
        getattr(board, method).remote(*args)


def _attempt(spec: TaskSpec, host: str) -> int:
    """This attempt's number, from the board (which counts the starts), or 1 without one."""
    if spec.board is None:
        return 1
    import ray

    try:
        return int(ray.get(spec.board.start.remote(spec.name, host, os.getpid()), timeout=60))
    except Exception:  # noqa: BLE001
        return 1


class ProgressReader:
    """Reads a command's output as it comes: each line to the log, the stage and bars to the board."""

    def __init__(self, spec: TaskSpec, log) -> None:
        self.spec, self.log = spec, log
        self.stage, self.bars, self.last, self.sent = "", {}, 0.0, ""

    def feed(self, chunk: bytes) -> None:
        self.log.write(chunk)
        self.log.flush()
        for piece in re.split(r"[\r\n]+", chunk.decode("utf-8", "replace")):
            stage = STAGE_LINE.search(piece)
            if stage:
                self.stage, self.bars = stage[1], {}
            for bar in BAR.finditer(piece):
                label = bar["label"].strip().removeprefix(self.stage.split("@")[0]).strip()  # the stage is said once
                unit = bar["unit"]  # "step/s", or "s/step" while a step takes more than a second
                rate = f"{bar['rate']} {unit}" if unit.startswith("s/") else f"{float(bar['rate']):,.0f} {unit}"
                self.bars[label] = f"{label} {bar['percent']}% {rate}".strip()
        self.flush()

    def flush(self, force: bool = False) -> None:
        detail = self.stage + (": " + ", ".join(self.bars.values()) if self.bars else "")
        now = time.monotonic()
        if detail != self.sent and (force or now - self.last >= REPORT_EVERY_S):
            _report(self.spec.board, "update", self.spec.name, "running", detail)
            self.sent, self.last = detail, now


def _run(command: list[str], cwd: Path, env: dict[str, str], reader: ProgressReader, step: str) -> None:
    """Run ``command``, its output read by ``reader``; it dies with this worker (a worker Ray loses
    must not leave a training behind that writes the checkpoints its retry resumes from)."""
    parent = os.getpid()
    reader.log.write(f"$ {' '.join(command)}\n".encode())
    process = subprocess.Popen(
        command,
        cwd=cwd,
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        preexec_fn=lambda: die_with_parent(parent),  # noqa: PLW1509 - the call is async-signal-safe (prctl)
    )
    assert process.stdout is not None
    while chunk := process.stdout.read1(65536):
        reader.feed(chunk)
    status = process.wait()
    reader.flush(force=True)
    if status != 0:
        reader.log.flush()
        tail = Path(reader.log.name).read_text(encoding="utf-8", errors="replace").splitlines()[-LOG_TAIL:]
        raise TaskFailed(f"{step} exited with status {status} on {socket.gethostname()}:\n" + "\n".join(tail))


def run_experiment(spec: TaskSpec) -> dict:
    """Run one experiment on this worker and push it; what happened, for the sweep's summary."""
    started, host = time.monotonic(), socket.gethostname()
    attempt = _attempt(spec, host)
    workdir = Path(spec.workdir).expanduser()
    workdir.mkdir(parents=True, exist_ok=True)
    clone, log_file = workdir / spec.name, workdir / f"{spec.name}.log"
    result = {"name": spec.name, "host": host, "machine": machine_description(), "attempt": attempt}
    with open(log_file, "ab") as log:
        log.write(f"=== attempt {attempt}: pid {os.getpid()} on {host} ({result['machine']})\n".encode())
        log.flush()
        if spec.name in pushed_experiments(spec.git_url, spec.commit):
            # An earlier attempt pushed it, and its worker died before telling the sweep.
            log.write(b"=== already pushed\n")
            return {**result, "state": "pushed", "wall_s": round(time.monotonic() - started, 1), "log": str(log_file)}
        from pipeline.stages.train_agent import CHECKPOINTS_VARIABLE  # here: the driver need not load torch

        reader = ProgressReader(spec, log)
        env = {
            **git_env(),
            # Stage commands call `python`: this worker's interpreter, whose environment has the project.
            "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
            "DVC_NO_ANALYTICS": "1",
            CHECKPOINTS_VARIABLE: spec.checkpoints,
        }
        shutil.rmtree(clone, ignore_errors=True)  # a dead attempt's clone on this machine
        _report(spec.board, "update", spec.name, "running", "cloning")
        _run(["git", "clone", "--quiet", "--no-checkout", spec.git_url, str(clone)], workdir, env, reader, "git clone")
        _run(["git", "checkout", "--quiet", "--detach", spec.commit], clone, env, reader, "git checkout")
        for key, value in (("user.name", "guided-lander sweep"), ("user.email", "sweep@guided-lander.invalid")):
            if subprocess.run(["git", "config", key], cwd=clone, capture_output=True, check=False).returncode:
                subprocess.run(["git", "config", key, value], cwd=clone, check=True)
        _run(
            dvc_command("remote", "add", "--local", "--force", spec.dvc_remote, spec.dvc_remote_url),
            clone,
            env,
            reader,
            "dvc remote add",
        )
        overrides = [word for override in spec.overrides for word in ("-S", override)]
        _run(dvc_command("exp", "run", "-n", spec.name, *overrides, *spec.targets), clone, env, reader, "dvc exp run")
        _report(spec.board, "update", spec.name, "running", "pushing")
        _run(
            dvc_command("exp", "push", "-r", spec.dvc_remote, GIT_REMOTE, spec.name), clone, env, reader, "dvc exp push"
        )
        log.write(b"=== pushed\n")
    shutil.rmtree(clone, ignore_errors=True)
    return {**result, "state": "pushed", "wall_s": round(time.monotonic() - started, 1), "log": str(log_file)}
