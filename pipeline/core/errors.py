"""The one base class of the mistakes a user can fix: bad params or arguments, a missing or damaged
input file, a set-up step not done. A stage or command ends on one with its message and exit
status 2, without a traceback (``pipeline.stages.run_stage``, ``pipeline.cli``); any other
exception is a bug and keeps its traceback."""

PARAMS_FILE = "params.yaml"


class PipelineError(Exception):
    """A mistake the message tells the user how to fix."""


class ParamsError(PipelineError, ValueError):
    """``params.yaml`` has a missing, unknown or invalid value; the message names the key."""
