"""Processes that end with the process that started them.

A stage that starts processes (``train_agent``'s trainings, their env workers, ``evaluate``'s
flights) must not leave them running when it is stopped: a killed parent cannot clean up after
itself, so each child asks the kernel to kill it when its parent dies (Linux's
``PR_SET_PDEATHSIG``), and checks that the parent it was started by is still there, in case it died
before the request was made. On systems without it (macOS, Windows) the children end as before:
when their pipes to the parent close.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent_pid: int | None = None, signum: int = signal.SIGKILL) -> None:
    """Have this process sent ``signum`` (by default killed) as soon as its parent dies; exit now if
    the parent, pid ``parent_pid`` when given, is gone already. Call it first thing in a child process."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, signum, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if parent_pid is not None and os.getppid() != parent_pid:
        os._exit(1)  # the parent died before the request: nobody waits for this process


def stop_on_termination() -> None:
    """Turn SIGTERM (``kill``, ``dvc`` stopping a stage) and SIGINT (Ctrl-C) into ``SystemExit`` in
    this process (status 143 or 130): the ``with`` blocks and ``finally`` clauses then run, stopping
    the processes it started, where SIGTERM's default action would end it at once. SIGINT too:
    as Python's ``KeyboardInterrupt`` it was lost in the training stage's progress loop (measured:
    the stage trained on, a minute and more after Ctrl-C), as ``SystemExit`` it is not."""

    def terminate(signum, frame):
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, terminate)
    signal.signal(signal.SIGINT, terminate)
