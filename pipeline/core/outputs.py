"""Where each stage writes: one output folder per stage, named once here for all stages."""

import errno
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pipeline.core.errors import PipelineError

RAW = Path("data/raw")  # stage collect
FRAMES_INDEX = RAW / "frames.parquet"
FRAMES_DIR = "frames"  # PNG files, relative to RAW (the index stores relative paths)
PAIRS = Path("data/pairs")  # stage pairs
PAIRS_FILE = PAIRS / "pairs.parquet"
DATA_REPORT = Path("reports/data")  # stage data_report
ENCODERS = Path("models/encoders")  # stage train_encoders
ENCODERS_REPORT = Path("reports/encoders")  # its training curves (dvclive)
EMBEDDINGS_REPORT = Path("reports/embeddings")  # stage embedding_report
AGENTS = Path("models/agents")  # stage train_agent: one folder per curriculum
TRAINING_REPORT = Path("reports/training")  # its curves, one folder per curriculum
CHECKPOINTS = Path("models/checkpoints")  # resumable checkpoints (git-ignored, not a DVC output)
EVAL_REPORT = Path("reports/eval")  # stage evaluate: metrics and per-path tables, per curriculum
EVAL_EPISODES = Path("data/eval")  # stage evaluate: every episode flown, per curriculum
REPORT = Path("reports/README.md")  # stage report: the results page
FIGURES = Path("reports/figures")  # stage report: its pictures


def agent_dirs(curriculum: str) -> tuple[Path, Path, Path]:
    """(model folder, training report folder, checkpoint folder) of a curriculum."""
    return AGENTS / curriculum, TRAINING_REPORT / curriculum, CHECKPOINTS / curriculum


BUILDING, REPLACED = ".building", ".replaced"  # suffixes of the temporary siblings of an output


def building_path(final: Path) -> Path:
    """Where an output ``final`` is built before :func:`replacing` swaps it in."""
    final = Path(final)
    return final.with_name(f".{final.name}{BUILDING}")


# The errors of a write the machine refuses: a full disk or quota, a read-only file system, no permission.
WRITE_ERRORS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EPERM})


class WriteError(PipelineError):
    """A stage could not write where it writes; its message names the path."""


def write_error_message(error: OSError, where: Path | str | None = None) -> str:
    """One line for a refused write: the path the error names, else ``where``, and why."""
    path = error.filename or where or "its outputs"
    return f"cannot write {path}: {error.strerror or error}"


@contextmanager
def writing(where: Path) -> Iterator[None]:
    """Turn a write the machine refuses in the block (:data:`WRITE_ERRORS`) into one
    :class:`WriteError` naming the path, or ``where`` when the error names none (a full disk
    met by ``write()`` names no file)."""
    try:
        yield
    except shutil.Error as errors:  # copytree's: (source, destination, why) of each file it failed to copy
        _, destination, why = errors.args[0][0]
        raise WriteError(f"cannot write {destination}: {why}") from None
    except OSError as error:
        if error.errno not in WRITE_ERRORS:
            raise
        raise WriteError(write_error_message(error, where)) from None


@contextmanager
def replacing(*finals: Path) -> Iterator[tuple[Path, ...]]:
    """Build each of the outputs ``finals`` (folders, or files with a suffix) anew where the block
    writes them, the temporary siblings it is given (:func:`building_path`, new and empty), and
    swap them in only when the block ends without an error. A stage that fails or is stopped half
    way leaves its previous outputs as they were (a temporary sibling left by a kill is removed by
    the next run). Folders are created empty; files are not created. A write the machine refuses
    (a full disk, a read-only folder) is one :class:`WriteError` naming the path."""
    temporaries = tuple(building_path(final) for final in finals)
    where = ", ".join(map(str, temporaries))
    with writing(where):
        for final, temporary in zip(finals, temporaries, strict=True):
            _remove(temporary)
            if Path(final).suffix:  # a file
                temporary.parent.mkdir(parents=True, exist_ok=True)
            else:
                temporary.mkdir(parents=True)
    try:
        with writing(where):
            yield temporaries
    except BaseException:
        for temporary in temporaries:
            _remove(temporary)
        raise
    with writing(", ".join(map(str, finals))):
        swap_in(finals, temporaries)


def swap_in(finals, temporaries) -> None:
    """Replace each of ``finals`` by its built ``temporaries`` (renames, so each swap is whole)."""
    for final, temporary in zip(finals, temporaries, strict=True):
        final = Path(final)
        replaced = final.with_name(f".{final.name}{REPLACED}")
        _remove(replaced)
        if final.exists():
            final.rename(replaced)
        final.parent.mkdir(parents=True, exist_ok=True)
        Path(temporary).rename(final)
        _remove(replaced)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()
