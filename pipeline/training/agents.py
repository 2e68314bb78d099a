"""Agents: a new model of an algorithm on guided observations (:func:`make_model`), and a trained
one saved by ``train_agent`` read back, checked before it is unpickled (:func:`load_agent`).

The rest of a training lives beside it: the algorithm registry (``pipeline.config.algorithms``), the
pilot's warm-up (``pipeline.training.warmup``), the training envs (``pipeline.training.envs``), the
callbacks (``pipeline.training.callbacks``) and the checkpoints (``pipeline.training.checkpoints``).
"""

from __future__ import annotations

import inspect
import json
from pathlib import Path

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.noise import OrnsteinUhlenbeckActionNoise

import pipeline  # noqa: F401  (registers GuidedLunarLander-v0)
from pipeline.config.algorithms import algorithm
from pipeline.config.params import AlgoParams
from pipeline.core.errors import PipelineError
from pipeline.core.integrity import check_md5
from pipeline.core.machine import use_torch_threads
from pipeline.embedding.guidance import Guidance
from pipeline.training.warmup import PilotWarmup, piloted


def make_model(name: str, settings: AlgoParams, env, seed: int, warmup: PilotWarmup | None = None) -> BaseAlgorithm:
    """A new model of algorithm ``name`` in the settings' backend, with the params' settings (their
    hyperparameter names checked by ``pipeline.config.params`` against :data:`~pipeline.config.params.HYPERPARAMETERS`)
    and, given a ``warmup``, the scripted pilot flying its first steps."""
    extra = {}
    if settings.action_noise_sigma is not None:
        actions = env.action_space.shape[0]
        extra["action_noise"] = OrnsteinUhlenbeckActionNoise(
            mean=np.zeros(actions), sigma=settings.action_noise_sigma * np.ones(actions)
        )
    cls = algorithm(name, settings.backend)
    model = (piloted(cls) if warmup else cls)(
        "MlpPolicy",
        env,
        seed=seed,
        policy_kwargs={"net_arch": list(settings.net_arch)},
        verbose=0,
        **extra,
        **settings.hyperparameters,
    )
    return quiet(warmup.install(model) if warmup else model)


def quiet(model: BaseAlgorithm) -> BaseAlgorithm:
    """Give ``model`` a logger with no outputs: SB3's default one makes an empty ``SB3-<date>`` folder in
    the temp directory for every training, even with nothing to write."""
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


MODEL_FILE = "model.zip"
RECORD_FILE = "agent.json"
MANIFEST = "shipped.json"  # beside the shipped agents: each one's file md5s (pipeline.training.shipped)


class AgentNotFoundError(PipelineError, FileNotFoundError):
    """No trained agent where one was expected."""


MAKES_AGENTS = "the 'train_agent' stage (`dvc repro train_agent`)"


def agent_record(folder: Path) -> dict:
    """The record (``agent.json``) of the trained agent in ``folder``; it fails, naming the stage
    that makes it, unless the folder holds both the record and the model and the record is whole."""
    folder = Path(folder)
    model_file, record_file = folder / MODEL_FILE, folder / RECORD_FILE
    if not model_file.exists() or not record_file.exists():
        raise AgentNotFoundError(
            f"no trained agent in {folder} (it needs {MODEL_FILE} and {RECORD_FILE}); it is made by the 'train_agent' "
            f"stage: run `dvc repro train_agent` (or `python -m pipeline.stages.train_agent {folder.name}`)"
        )
    try:
        record = json.loads(record_file.read_text(encoding="utf-8"))
        if not isinstance(record, dict) or not {"algo", "encoder_checksum"} <= set(record):
            raise ValueError("not an agent record")
    except (OSError, ValueError) as error:
        raise PipelineError(f"{record_file} is damaged ({error}); {MAKES_AGENTS} makes it anew") from None
    return record


def shipped_model_md5(agent_dir: Path) -> str | None:
    """The md5 ``shipped.json`` records for the shipped agent in ``agent_dir``
    (``models/shipped/<curriculum>``), None if it lists none."""
    manifest = Path(agent_dir).parent / MANIFEST
    try:
        agents = json.loads(manifest.read_text())["agents"]
        return agents[Path(agent_dir).name]["files"]["model.zip"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def recorded_model_md5(folder: Path, record: dict) -> str | None:
    """The md5 recorded for the agent's ``model.zip`` in ``folder``: for a shipped agent the one in
    ``models/shipped/shipped.json`` (a shipped model is saved for inference, not the trained file),
    else its record's ``model_md5``."""
    return shipped_model_md5(folder) or record.get("model_md5")


def checked_agent_record(folder: Path, model_md5: str | None = None) -> dict:
    """:func:`agent_record`, once the model file is checked against ``model_md5`` (default:
    :func:`recorded_model_md5`): what a stage calls before any work, without loading the model."""
    folder = Path(folder)
    record = agent_record(folder)
    check_md5(folder / MODEL_FILE, model_md5 or recorded_model_md5(folder, record), MAKES_AGENTS)
    return record


def load_agent(folder: Path, encoder_dir: Path, model_md5: str | None = None) -> tuple[BaseAlgorithm, dict, Guidance]:
    """A trained agent (``train_agent``'s output folder): the model, its record, and the guidance
    built from the very encoders it was trained with (checked by checksum). The model file is
    checked against ``model_md5`` (default: :func:`recorded_model_md5`) before it is unpickled; a
    mismatch, like a damaged file, is a :class:`~pipeline.core.errors.PipelineError` naming the file.

    It also puts torch on the stages' threads (``pipeline.core.machine``), as in training, so that a
    flight re-flown from its seed (``fly``, the report's GIFs) is the very one that was evaluated."""
    use_torch_threads()
    folder = Path(folder)
    record = checked_agent_record(folder, model_md5)
    model_file = folder / MODEL_FILE
    guidance = Guidance(encoder_dir, expected_checksum=record["encoder_checksum"])
    # Agents recorded before backends were a param are SB3's.
    backend = record.get("settings", {}).get("backend", "sb3")
    try:
        model = algorithm(record["algo"], backend).load(model_file, device="cpu")
    except Exception as error:  # the md5 matched: a file saved by another version of the libraries
        raise PipelineError(f"cannot load {model_file} ({type(error).__name__}: {error}); {MAKES_AGENTS}") from None
    return model, record, guidance


def discount(name: str, settings: AlgoParams) -> float:
    """The gamma algorithm ``name`` trains with: its hyperparameter, else the class's default."""
    default = inspect.signature(algorithm(name, settings.backend).__init__).parameters["gamma"].default
    return float(settings.hyperparameters.get("gamma", default))
