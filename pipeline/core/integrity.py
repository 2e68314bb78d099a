"""Checks that a file is the one that was written, before it is unpickled.

SB3's ``load`` and ``pickle.load`` run whatever a file holds, so an agent or checkpoint is read only
once its bytes are known to be the ones recorded for it:

* an agent's ``model.zip`` against the md5 its record (``agent.json``) or ``models/shipped/shipped.json``
  holds (:func:`check_md5`), as DVC records outputs;
* a checkpoint's files against keyed digests (HMAC-SHA256) written beside them (:func:`keyed_digest`):
  a checkpoint folder may be shared (``$GUIDED_LANDER_CHECKPOINTS``), and a plain digest there could be
  recomputed by anyone who can write the folder. The key is this user's, made on first use in
  ``$XDG_CONFIG_HOME/guided-lander/checkpoint.key`` (default ``~/.config``), readable by this user
  only; a checkpoint made under another key is not resumed. A key that cannot be read or made, is
  under 32 bytes or readable by others is refused (:func:`checkpoint_key`), never taken for damage.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
from pathlib import Path

from pipeline.core.errors import PipelineError

KEY_FILE = Path("guided-lander") / "checkpoint.key"
CHUNK = 1 << 20
KEY_BYTES = 32  # an HMAC-SHA256 key as long as its digest
KEY_ADVICE = "remove it to have a new one made (checkpoints made under it are then trained again)"


class IntegrityError(PipelineError):
    """A file is not the one recorded for it: damaged, replaced, or from elsewhere."""


def file_md5(file: Path) -> str:
    """The md5 of ``file``'s bytes, as DVC computes it."""
    digest = hashlib.md5()
    with open(file, "rb") as f:
        while chunk := f.read(CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def check_md5(file: Path, expected: str | None, made_by: str) -> None:
    """Raise :class:`IntegrityError`, naming ``file`` and the stage or command ``made_by`` that makes
    it, unless the file's md5 is ``expected`` (None: nothing was recorded to check it against)."""
    file = Path(file)
    if expected is None:
        raise IntegrityError(f"{file} has no md5 recorded to check it against before loading; {made_by} makes it anew")
    actual = file_md5(file)
    if actual != expected:
        raise IntegrityError(
            f"{file} is damaged or was replaced: md5 {actual}, recorded {expected}; {made_by} makes it anew"
        )


class CheckpointKeyError(PipelineError):
    """This user's checkpoint key cannot be read, made or trusted: nothing keyed can be checked, so
    nothing is set aside or deleted (a checkpoint is never called damaged for the key's fault)."""


def key_file() -> Path:
    """Where this user's checkpoint key is: ``$XDG_CONFIG_HOME/guided-lander/checkpoint.key``."""
    return Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config") / KEY_FILE


def _read_key(path: Path) -> bytes:
    try:
        mode = path.stat().st_mode
        text = path.read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError) as error:
        reason = error.strerror if isinstance(error, OSError) else "not text"
        raise CheckpointKeyError(f"the checkpoint key {path} cannot be read ({reason}): {KEY_ADVICE}") from None
    if mode & 0o077:
        raise CheckpointKeyError(
            f"the checkpoint key {path} may be read by others (mode {mode & 0o777:o}): anyone who reads it can "
            f"forge checkpoints; `chmod 600 {path}`"
        )
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise CheckpointKeyError(f"the checkpoint key {path} is not hexadecimal: {KEY_ADVICE}") from None
    if len(key) < KEY_BYTES:
        raise CheckpointKeyError(
            f"the checkpoint key {path} holds {len(key)} bytes, fewer than {KEY_BYTES}: {KEY_ADVICE}"
        )
    return key


def checkpoint_key() -> bytes:
    """This user's checkpoint key, made (32 random bytes, mode 0600) on first use. Raises
    :class:`CheckpointKeyError`, naming the file, if it cannot be read or made, is shorter than 32
    bytes, or is readable by others: a stage calls it before it looks at any checkpoint."""
    path = key_file()
    if path.exists() or path.is_symlink():
        return _read_key(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        partial = path.with_name(f".{path.name}.{os.getpid()}")
        fd = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as file:
            file.write(secrets.token_hex(KEY_BYTES) + "\n")
        try:
            os.link(partial, path)  # the first process to make the key wins; the others read it
        except FileExistsError:
            pass
        finally:
            partial.unlink()
    except OSError as error:
        raise CheckpointKeyError(
            f"the checkpoint key {path} cannot be made ({error.strerror}); set XDG_CONFIG_HOME to a folder "
            "this user can write"
        ) from None
    return _read_key(path)


def keyed_digest(file: Path) -> str:
    """HMAC-SHA256 of ``file``'s bytes under this user's key."""
    digest = hmac.new(checkpoint_key(), digestmod=hashlib.sha256)
    with open(file, "rb") as f:
        while chunk := f.read(CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


RECORD_MAC = "record_mac"  # in a record: the keyed digest of the rest of it


def _record_mac(record: dict) -> str:
    """The keyed digest of ``record`` without its own :data:`RECORD_MAC`."""
    rest = json.dumps({k: v for k, v in record.items() if k != RECORD_MAC}, sort_keys=True).encode()
    return hmac.new(checkpoint_key(), rest, hashlib.sha256).hexdigest()


def sealed(record: dict) -> dict:
    """``record`` with its own keyed digest added: a record no one without the key can alter."""
    return {**record, RECORD_MAC: _record_mac(record)}


def check_sealed(record: dict, file: Path) -> None:
    """Raise :class:`IntegrityError` unless ``record`` (read from ``file``) is one :func:`sealed` made."""
    if not hmac.compare_digest(_record_mac(record), str(record.get(RECORD_MAC, ""))):
        raise IntegrityError(f"{file} is not the record this user's key sealed (altered, or another user's)")


def check_keyed_digests(folder: Path, digests: dict[str, str], record: str | None = None) -> None:
    """Raise :class:`IntegrityError` unless every file named in ``digests`` (names relative to
    ``folder``, none outside it) has its recorded keyed digest; given the name of the ``record`` that
    lists them, also unless the folder holds no other file than those and the record."""
    if not digests:
        raise IntegrityError(f"{folder} records no digests of its files")
    if record is not None:
        files = {f.relative_to(folder).as_posix() for f in Path(folder).rglob("*") if f.is_file() or f.is_symlink()}
        if files - {record} != set(digests):
            raise IntegrityError(f"{folder} holds other files than its record lists")
    for name, expected in digests.items():
        file = Path(folder) / name
        if Path(name).is_absolute() or ".." in Path(name).parts:
            raise IntegrityError(f"{folder} names a file outside it: {name!r}")
        if not hmac.compare_digest(keyed_digest(file), str(expected)):
            raise IntegrityError(f"{file} does not match its recorded digest (damaged, replaced, or another user's)")
