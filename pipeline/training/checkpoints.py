"""Checkpoints from which a killed training resumes exactly (:class:`Checkpoint`, :func:`resume`)."""

from __future__ import annotations

import copy
import functools
import json
import pickle
import random
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

import pipeline  # noqa: F401  (registers GuidedLunarLander-v0)
from pipeline.config.algorithms import algorithm
from pipeline.core.integrity import CheckpointKeyError, check_keyed_digests, keyed_digest
from pipeline.core.outputs import writing
from pipeline.training.agents import quiet
from pipeline.training.callbacks import next_multiple
from pipeline.training.warmup import PilotWarmup, piloted


def random_state(model: BaseAlgorithm) -> dict:
    """Every random generator a training draws from outside its envs: Python's, NumPy's global (the
    replay buffer's sampling), torch's (SB3's action sampling), the action space's (actions before
    learning starts), SBX's key for the updates, the action noise (DDPG's Ornstein-Uhlenbeck
    process) and the scripted pilot's noise in a :class:`PilotWarmup`. Loading a model reseeds the
    generators from the run's seed and each ``learn`` resets the noise, so a resumed run sets them
    back. (SBX's policy keeps its own keys, saved with it.)"""
    return {
        "python": random.getstate(),
        "numpy": np.random.get_state(),
        "torch": torch.get_rng_state(),
        "action_space": copy.deepcopy(model.action_space.np_random.bit_generator.state),
        "model_key": getattr(model, "key", None),
        "action_noise": copy.deepcopy(model.action_noise),
        "pilot": copy.deepcopy(pilot.rng.bit_generator.state) if (pilot := getattr(model, "pilot", None)) else None,
    }


def set_random_state(model: BaseAlgorithm, state: dict) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
    model.action_space.np_random.bit_generator.state = state["action_space"]
    if state["model_key"] is not None:
        model.key = state["model_key"]
    model.action_noise = state["action_noise"]
    if state.get("pilot") is not None:  # a checkpoint of a run with the pilot warm-up
        model.pilot.rng.bit_generator.state = state["pilot"]


def pending_diagnostics(model: BaseAlgorithm) -> dict:
    """What SB3's logger has recorded since its last dump (PPO's update, say, dumped with the next
    rollout): kept with a checkpoint, so that a resumed run's next dump has it too."""
    logger = model.logger
    return {
        "values": dict(logger.name_to_value),
        "counts": dict(logger.name_to_count),
        "excluded": dict(logger.name_to_excluded),
    }


def set_pending_diagnostics(model: BaseAlgorithm, pending: dict | None) -> None:
    if pending is None:  # a checkpoint made before they were kept
        return
    logger = model.logger
    logger.name_to_value.update(pending["values"])
    logger.name_to_count.update(pending["counts"])
    logger.name_to_excluded.update(pending["excluded"])


@dataclass
class Resumed:
    """A run taken up from a checkpoint: the model (its envs brought back to where they were), the
    random generators' state to set when training starts, and the evaluation curve so far."""

    model: BaseAlgorithm
    random_state: dict
    history: list[dict]
    step: int
    diagnostics: list[dict]
    """SB3's diagnostics rows so far (:class:`TrainingDiagnostics`)."""


class Checkpoint(BaseCallback):
    """Every ``every`` env steps, a checkpoint from which a killed run resumes exactly: it then ends
    with the same weights, curve and evaluation as a run never stopped.

    A checkpoint is a folder ``step-<n>`` holding the model, the replay buffer of off-policy
    algorithms, the random generators' state, each env's episode so far (:class:`EpisodeRecorder`),
    the evaluation ``history``, SB3's ``diagnostics`` rows (and what its logger holds between dumps)
    and a record of the run it belongs to. It is written under a temporary name and renamed when
    complete, so a kill leaves either the whole checkpoint or none;
    the last :attr:`KEEP` are kept, in case one is damaged later. A finished run removes them all
    (:meth:`clear`). Pass a resumed run's ``random_state`` to set the generators as training starts.
    """

    MODEL, BUFFER, STATE, RECORD = "checkpoint.zip", "replay_buffer.pkl", "state.pkl", "checkpoint.json"
    KEEP = 2

    def __init__(
        self,
        folder: Path,
        every: int,
        run: dict,
        history: list[dict] | None = None,
        random_state: dict | None = None,
        diagnostics: list[dict] | None = None,
    ) -> None:
        super().__init__()
        self.folder, self.every, self.run = Path(folder), every, run
        self.history = history if history is not None else []
        self.diagnostics = diagnostics if diagnostics is not None else []
        self._restore = random_state
        self._next = every
        self._torch_before_noise: torch.Tensor | None = None

    def _on_training_start(self) -> None:
        self._next = next_multiple(self.num_timesteps, self.every)
        if self._restore is not None:  # the last moment before the first step
            set_random_state(self.model, self._restore)
            self._restore = None
        if getattr(self.model, "use_sde", False):
            self._watch_exploration_noise()

    def _watch_exploration_noise(self) -> None:
        """With state-dependent exploration SB3 draws a rollout's noise weights from torch's
        generator just before ``on_rollout_start``; keep the generator as it was before that draw,
        so that a resumed run's first rollout draws the same weights."""
        noisy = self.model.actor if isinstance(self.model, OffPolicyAlgorithm) else self.model.policy
        draw = noisy.reset_noise

        @functools.wraps(draw)
        def reset_noise(*args, **kwargs):
            self._torch_before_noise = torch.get_rng_state()
            return draw(*args, **kwargs)

        noisy.reset_noise = reset_noise

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        # Between the previous rollout's update and the next env step: the model, its buffer and
        # the envs agree, and nothing of the step in progress is lost.
        if self.num_timesteps >= self._next:
            self._next = next_multiple(self.num_timesteps, self.every)
            self.save()

    def save(self) -> None:
        with writing(self.folder):  # a full checkpoint disk: one line naming it
            self._save()

    def _save(self) -> None:
        name = f"step-{self.num_timesteps:012d}"
        partial = self.folder / f".{name}.partial"
        shutil.rmtree(partial, ignore_errors=True)
        partial.mkdir(parents=True)
        self.model.save(partial / self.MODEL)
        if hasattr(self.model, "save_replay_buffer"):
            self.model.save_replay_buffer(partial / self.BUFFER)
        generators = random_state(self.model)
        if self._torch_before_noise is not None:
            generators["torch"] = self._torch_before_noise
        state = {
            "random": generators,
            "episodes": self.model.get_env().get_attr("recorded_episode"),
            "history": self.history,
            "diagnostics": self.diagnostics,
            "pending_diagnostics": pending_diagnostics(self.model),
        }
        with open(partial / self.STATE, "wb") as file:
            pickle.dump(state, file)
        record = {**self.run, "steps": int(self.num_timesteps), DIGESTS: folder_digests(partial)}
        (partial / self.RECORD).write_text(json.dumps(record, indent=2) + "\n")
        partial.rename(self.folder / name)
        for stale in [*checkpoint_folders(self.folder)[self.KEEP :], *self.folder.glob(".*.partial")]:
            shutil.rmtree(stale, ignore_errors=True)

    def clear(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)


DIGESTS = "digests"  # in a checkpoint's record: the keyed digest of each of its files (pipeline.core.integrity)


def folder_digests(folder: Path) -> dict[str, str]:
    """The keyed digest of every file in ``folder`` (relative path -> digest)."""
    folder = Path(folder)
    return {f.relative_to(folder).as_posix(): keyed_digest(f) for f in sorted(folder.rglob("*")) if f.is_file()}


def checkpoint_folders(folder: Path) -> list[Path]:
    """The complete checkpoints in ``folder``, newest first."""
    return sorted(Path(folder).glob("step-*"), reverse=True)


def resume(folder: Path, run: dict, name: str, backend: str, env, warmup: PilotWarmup | None = None) -> Resumed | None:
    """The newest checkpoint in ``folder`` of the same ``run`` (everything that defines it), its envs
    in ``env`` brought back to where they were; None if there is none. A checkpoint that fails to
    load is reported and set aside (renamed ``damaged-step-<n>``) and the one before it is tried."""
    for candidate in checkpoint_folders(folder):
        try:
            record = json.loads((candidate / Checkpoint.RECORD).read_text())
            if {k: record.get(k) for k in run} != run:
                continue  # another run's
            check_keyed_digests(candidate, record.get(DIGESTS), Checkpoint.RECORD)  # before anything is unpickled
            cls = piloted(algorithm(name, backend)) if warmup else algorithm(name, backend)
            model = quiet(cls.load(candidate / Checkpoint.MODEL, env=env, force_reset=False))
            if warmup:
                warmup.install(model)  # its generator's state comes with the run's random state
            if hasattr(model, "load_replay_buffer"):
                model.load_replay_buffer(candidate / Checkpoint.BUFFER)
            with open(candidate / Checkpoint.STATE, "rb") as file:
                state = pickle.load(file)
            for index, episode in enumerate(state["episodes"]):
                env.env_method("replay_episode", episode, indices=[index])
            set_pending_diagnostics(model, state.get("pending_diagnostics"))
        except CheckpointKeyError:
            raise  # the key's fault, not the checkpoint's: nothing is set aside
        except Exception as error:  # whatever is wrong with it, it must not block the stage
            damaged = candidate.with_name(f"damaged-{candidate.name}")
            shutil.rmtree(damaged, ignore_errors=True)
            candidate.rename(damaged)
            print(
                f"train_agent: checkpoint {candidate} is damaged ({type(error).__name__}: {error}); "
                f"set aside as {damaged.name}",
                file=sys.stderr,
            )
            continue
        diagnostics = state.get("diagnostics", [])  # checkpoints made before diagnostics were kept have none
        return Resumed(model, state["random"], state["history"], int(model.num_timesteps), diagnostics)
    return None
