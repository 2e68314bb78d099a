"""One module per DVC stage. Each reads ``params.yaml``, owns one output folder and writes it whole."""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable

from pipeline.config.params import STAGE_VARIABLE
from pipeline.core.errors import PipelineError
from pipeline.core.outputs import WRITE_ERRORS, write_error_message
from pipeline.core.processes import die_with_parent, stop_on_termination

DVC_STAGE_VARIABLE = "DVC_STAGE"  # set by dvc for each stage command it runs
STOPPED = (130, 143)  # the exit statuses of a stage stopped by SIGINT or SIGTERM


def run_stage(main: Callable[[], None]) -> None:
    """Run a stage's ``main``. A user's or set-up mistake (:class:`~pipeline.core.errors.PipelineError`,
    or an input file not found, or a write the machine refuses) ends it with one line,
    ``<stage>: error: <message>``, and exit status 2: the message says what to fix, a traceback
    would only bury it. Started by dvc, it stops when dvc does."""
    spec = main.__globals__.get("__spec__")  # run with -m, the module is __main__, its spec the stage's
    stage = (spec.name if spec is not None else main.__module__).rsplit(".", 1)[-1]
    # Its DVC name (``evaluate@telugu``), for the record of the params it reads (pipeline.config.params);
    # an environment variable, so that the processes it starts inherit it.
    os.environ[STAGE_VARIABLE] = "@".join([stage, *sys.argv[1:2]])
    stop_on_termination()  # SIGTERM unwinds like Ctrl-C: the processes it started are stopped
    if DVC_STAGE_VARIABLE in os.environ:
        # Started by dvc: stopped with it (SIGTERM, so that it unwinds as above). A stage left running
        # after dvc is killed would swap in outputs that no dvc.lock records.
        die_with_parent(os.getppid(), signal.SIGTERM)
    try:
        main()
    except (PipelineError, FileNotFoundError) as error:
        print(f"{stage}: error: {error}", file=sys.stderr)
        raise SystemExit(2) from None
    except OSError as error:
        if error.errno not in WRITE_ERRORS:
            raise  # a bug's, with its traceback
        # A full disk or a read-only folder met outside an output being written (pipeline.core.outputs).
        print(f"{stage}: error: {write_error_message(error)}", file=sys.stderr)
        raise SystemExit(2) from None
    except KeyboardInterrupt:
        print(f"{stage}: stopped; its previous outputs are as they were", file=sys.stderr)
        raise SystemExit(130) from None
    except SystemExit as stop:
        if stop.code in STOPPED:  # SIGINT or SIGTERM (pipeline.core.processes.stop_on_termination)
            print(f"{stage}: stopped; its previous outputs are as they were", file=sys.stderr)
        raise
