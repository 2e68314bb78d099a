"""The reference run's agents, shipped in git so that ``guided-lander fly`` works right after set-up.

As RL Zoo ships its trained agents: ``models/shipped/`` holds, for every curriculum of the committed
reference run, what flying needs and nothing more: ``<curriculum>/agent.json`` (the run's record,
byte for byte), ``<curriculum>/model.zip`` (the run's model saved for inference: for an SBX agent
the actor's parameters without the critics, their targets, the optimizer states and the module
copies SBX keeps beside the policy, about 0.6 MB instead of 9 MB; an SB3 agent as trained, without
its replay buffer, which ``train_agent`` never saves) and the encoders they were trained with
(``encoders/``, byte for byte), and ``shipped.json``, which makes a shipped agent provably the
committed run's:

- ``run``: the DVC hash ``dvc.lock`` records for ``models/agents/<curriculum>``, and ``run_files``,
  the md5 of each of that folder's files; the first is the second's DVC folder hash (a test
  recomputes it and compares it with ``dvc.lock``), and the record's md5 is the shipped record's.
- ``files``: the md5 of each shipped file.
- ``fingerprint``: the trained model's deterministic actions on fixed observations (normal draws,
  ``seed``); ``ship`` refuses to ship a reduced model that acts otherwise, and a test checks that
  the shipped one still does.

An agent of the user's own ``dvc repro`` (``models/agents/<curriculum>``) takes precedence when
present. ``python -m pipeline ship`` writes this folder from the current run (maintainers, after a
new reference run).
"""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm

from pipeline.core import outputs
from pipeline.core.integrity import file_md5
from pipeline.training.agents import MANIFEST, MODEL_FILE, RECORD_FILE, agent_record, load_agent

SHIPPED = Path("models/shipped")
ENCODERS = "encoders"
# What flying never reads: SBX's module copies beside the policy (``actor``, ``qf``: 4.5 MB, the
# flax definitions pickled by value) and the last rollout's episode statistics.
NOT_FOR_INFERENCE = [
    "actor",
    "qf",
    "ep_info_buffer",
    "ep_success_buffer",
    "_last_obs",
    "_last_original_obs",
    "_last_episode_starts",
]
FINGERPRINT_SEED = 0
FINGERPRINT_OBSERVATIONS = 16


def folder_md5s(folder: Path) -> dict[str, str]:
    """Relative path -> md5 of every file in ``folder``."""
    folder = Path(folder)
    return {f.relative_to(folder).as_posix(): file_md5(f) for f in sorted(folder.rglob("*")) if f.is_file()}


def dvc_tree_hash(md5s: dict[str, str]) -> str:
    """The hash DVC records for an output folder with these files (``dvc.lock``'s ``md5``): the md5
    of the sorted JSON list of its files' md5s and relative paths, with ``.dir`` appended (as
    dvc-data's ``Tree.digest``)."""
    entries = [{"md5": md5s[relpath], "relpath": relpath} for relpath in sorted(md5s)]
    return hashlib.md5(json.dumps(entries, sort_keys=True).encode("utf-8")).hexdigest() + ".dir"


def dvc_dir_hash(folder: Path) -> str:
    """The hash DVC records for the output folder ``folder``."""
    return dvc_tree_hash(folder_md5s(folder))


def fingerprint_observations(model: BaseAlgorithm) -> np.ndarray:
    """The fixed observations a shipped agent's actions are checked on."""
    shape = (FINGERPRINT_OBSERVATIONS, *model.observation_space.shape)
    return np.random.default_rng(FINGERPRINT_SEED).normal(size=shape).astype(np.float32)


def fingerprint_actions(model: BaseAlgorithm) -> np.ndarray:
    return model.predict(fingerprint_observations(model), deterministic=True)[0]


def save_for_inference(model: BaseAlgorithm, path: Path) -> None:
    """Save ``model`` with only what ``predict`` needs; ``model`` can fly but no longer learn."""
    policy = model.policy
    if hasattr(policy, "actor_state"):  # SBX: flax train states; only the actor's parameters act
        policy.actor_state = policy.actor_state.replace(opt_state=None)
        for critic in ("qf_state", "vf_state"):  # off-policy critics, PPO's value function
            if hasattr(policy, critic):
                setattr(policy, critic, None)
        if hasattr(model, "ent_coef_state"):
            model.ent_coef_state = model.ent_coef_state.replace(opt_state=None)
    model.save(path, exclude=NOT_FOR_INFERENCE)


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
    """Write ``models/shipped`` from the current run's agents of ``curricula`` and its encoders."""
    root = Path(root)
    for curriculum in curricula:  # every agent there before anything is written
        agent_record(root / outputs.AGENTS / curriculum)
    # Written beside the shipped folder and swapped in at the end: a failure leaves the old one whole.
    target = (root / SHIPPED).with_name(".shipped.partial")
    if target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True)
    shutil.copytree(root / outputs.ENCODERS, target / ENCODERS)
    manifest: dict = {"encoders": dvc_dir_hash(target / ENCODERS), "agents": {}}
    for curriculum in curricula:
        source, shipped = root / outputs.AGENTS / curriculum, target / curriculum
        model, _, _ = load_agent(source, root / outputs.ENCODERS)
        actions = fingerprint_actions(model)
        shipped.mkdir()
        shutil.copy2(source / RECORD_FILE, shipped / RECORD_FILE)
        save_for_inference(model, shipped / MODEL_FILE)
        reloaded, _, _ = load_agent(shipped, target / ENCODERS, model_md5=file_md5(shipped / MODEL_FILE))
        if not np.array_equal(fingerprint_actions(reloaded), actions):
            raise RuntimeError(
                f"the {curriculum} agent saved for inference acts unlike the trained one; nothing shipped"
            )
        run_files = folder_md5s(source)
        manifest["agents"][curriculum] = {
            "run": dvc_tree_hash(run_files),
            "run_files": run_files,
            "files": folder_md5s(shipped),
            "fingerprint": {
                "seed": FINGERPRINT_SEED,
                "observations": FINGERPRINT_OBSERVATIONS,
                "actions": actions.tolist(),
            },
        }
    (target / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
    if (root / SHIPPED).exists():
        shutil.rmtree(root / SHIPPED)
    target.rename(root / SHIPPED)
    return manifest
