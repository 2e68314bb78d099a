"""The reference run's agents, shipped in git so that ``guided-lander fly`` works right after set-up.

As RL Zoo ships its trained agents: ``models/shipped/`` holds, for every curriculum of the committed
reference run, the very files ``train_agent`` wrote (``<curriculum>/model.zip``, the final policy
without its replay buffer, and ``<curriculum>/agent.json``) and the encoders they were trained with
(``encoders/``), a few MB in all, and ``shipped.json``: the DVC hash of each folder, which equals
the one ``dvc.lock`` records for ``models/agents/<curriculum>`` and ``models/encoders`` (a test
checks it), so that a shipped agent is provably the committed run's.

An agent of the user's own ``dvc repro`` (``models/agents/<curriculum>``) takes precedence when
present. ``python -m pipeline ship`` copies the current run's agents here (maintainers, after a
new reference run).
"""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

from pipeline.stages import outputs

SHIPPED = Path("models/shipped")
MANIFEST = "shipped.json"
ENCODERS = "encoders"


def file_md5(file: Path) -> str:
    return hashlib.md5(file.read_bytes()).hexdigest()


def dvc_dir_hash(folder: Path) -> str:
    """The hash DVC records for an output folder (``dvc.lock``'s ``md5``): the md5 of the sorted
    JSON list of its files' md5s and relative paths, with ``.dir`` appended (as dvc-data's
    ``Tree.digest``)."""
    folder = Path(folder)
    entries = sorted(
        ({"md5": file_md5(f), "relpath": f.relative_to(folder).as_posix()} for f in folder.rglob("*") if f.is_file()),
        key=lambda entry: entry["relpath"],
    )
    return hashlib.md5(json.dumps(entries, sort_keys=True).encode("utf-8")).hexdigest() + ".dir"


@dataclass(frozen=True)
class AgentSource:
    """Where an agent and its encoders are read from, and which kind they are."""

    agent_dir: Path
    encoder_dir: Path
    shipped: bool

    def describe(self) -> str:
        if self.shipped:
            return f"the shipped reference agent ({self.agent_dir})"
        return f"your own run's agent ({self.agent_dir})"


def agent_source(curriculum: str, root: Path = Path(".")) -> AgentSource | None:
    """The user's trained agent of ``curriculum`` if there is one, else the shipped one, else None."""
    root = Path(root)
    own = root / outputs.AGENTS / curriculum
    if (own / "model.zip").is_file():
        return AgentSource(own, root / outputs.ENCODERS, shipped=False)
    shipped = root / SHIPPED / curriculum
    if (shipped / "model.zip").is_file():
        return AgentSource(shipped, root / SHIPPED / ENCODERS, shipped=True)
    return None


def shipped_curricula(root: Path = Path(".")) -> list[str]:
    """The curricula the shipped manifest lists (none when nothing is shipped)."""
    manifest = Path(root) / SHIPPED / MANIFEST
    if not manifest.is_file():
        return []
    return sorted(json.loads(manifest.read_text())["agents"])


def ship(curricula: list[str], root: Path = Path(".")) -> dict:
    """Copy the current run's agents of ``curricula`` and its encoders to ``models/shipped``."""
    root = Path(root)
    target = root / SHIPPED
    if target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True)
    shutil.copytree(root / outputs.ENCODERS, target / ENCODERS)
    manifest = {"encoders": dvc_dir_hash(target / ENCODERS), "agents": {}}
    for curriculum in curricula:
        source = root / outputs.AGENTS / curriculum
        if not (source / "model.zip").is_file():
            raise FileNotFoundError(f"no trained agent in {source}: run `dvc repro train_agent@{curriculum}` first")
        shutil.copytree(source, target / curriculum)
        manifest["agents"][curriculum] = dvc_dir_hash(target / curriculum)
    (target / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest
