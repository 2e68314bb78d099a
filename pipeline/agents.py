"""Algorithm name + params -> Stable-Baselines3 model on guided observations, and its callbacks.

Each algorithm has two implementations, chosen by its params section's ``backend``: ``sb3``
(Stable-Baselines3, PyTorch) and ``sbx`` (SBX, the same algorithms in JAX by SB3's maintainers,
with SB3's API: callbacks, save/load and replay buffers work alike). On this project's small
networks SBX's SAC trains about 1.7 times as fast on a CPU core (``python -m pipeline bench agents``).
"""

from __future__ import annotations

import inspect
import json
import shutil
from collections.abc import Sequence
from pathlib import Path as FilePath

import gymnasium as gym
import numpy as np
from stable_baselines3 import DDPG, PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv

import pipeline  # noqa: F401  (registers GuidedLunarLander-v0)
from pipeline.episodes import run_episode
from pipeline.guidance import FrameObservation, Guidance, GuidanceVecEnv, GuidedObservation
from pipeline.machine import use_torch_threads
from pipeline.params import ALGOS, BACKENDS, PARAMS_FILE, AlgoParams, ParamsError
from pipeline.routes import RouteGenerator
from pipeline.shaping import ProgressShaping

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"sac": SAC, "ppo": PPO, "ddpg": DDPG}
assert tuple(ALGORITHMS) == ALGOS
# Set by this module, not by params: the rest of a class's keyword arguments may be given.
RESERVED_HYPERPARAMETERS = {"policy", "env", "seed", "policy_kwargs", "action_noise", "verbose", "_init_setup_model"}
EVAL_SEED_OFFSET = 10_000_000  # evaluation episodes use seeds from here: disjoint from training's


def algorithm(name: str, backend: str = "sb3") -> type[BaseAlgorithm]:
    """The class of algorithm ``name`` in ``backend`` (``sb3`` or ``sbx``)."""
    if name not in ALGORITHMS:
        raise ParamsError(f"{PARAMS_FILE}: 'algo' is {name!r}; valid algorithms: {', '.join(ALGORITHMS)}")
    if backend not in BACKENDS:
        raise ParamsError(f"{PARAMS_FILE}: '{name}.backend' is {backend!r}; valid backends: {', '.join(BACKENDS)}")
    if backend == "sbx":
        import sbx  # here: JAX starts only for the runs that use it, after use_torch_threads()

        return {"sac": sbx.SAC, "ppo": sbx.PPO, "ddpg": sbx.DDPG}[name]
    return ALGORITHMS[name]


def check_hyperparameters(name: str, settings: AlgoParams) -> None:
    """Every hyperparameter must be a keyword argument of the backend's class (and not one set here)."""
    cls = algorithm(name, settings.backend)
    allowed = set(inspect.signature(cls.__init__).parameters) - {"self", *RESERVED_HYPERPARAMETERS}
    unknown = sorted(set(settings.hyperparameters) - allowed)
    if unknown:
        raise ParamsError(
            f"{PARAMS_FILE}: '{name}.hyperparameters' has unknown {unknown}; allowed for {settings.backend} "
            f"{cls.__name__}: {', '.join(sorted(allowed))}"
        )


def discount(name: str, settings: AlgoParams) -> float:
    """The gamma algorithm ``name`` trains with: its hyperparameter, else the class's default."""
    default = inspect.signature(algorithm(name, settings.backend).__init__).parameters["gamma"].default
    return float(settings.hyperparameters.get("gamma", default))


def monitored_env(
    languages: Sequence[str],
    shaping: float = 0.0,
    landing_shaping: float = 0.0,
    gamma: float = 1.0,
    shaping_form: str = "discounted",
    generator: RouteGenerator | None = None,
    part_way: float = 0.0,
) -> gym.Env:
    """The rendering env on the training paths in ``languages`` (or on the ``generator``'s routes),
    with SB3's episode Monitor; ``part_way`` of its episodes start part way along their path.

    With ``shaping`` or ``landing_shaping`` > 0 the agent is trained on the shaped reward
    (``pipeline.shaping``, discounted by the training algorithm's ``gamma``); the Monitor, inside
    the shaping, still records the paper's reward.
    """
    env = gym.make(
        "GuidedLunarLander-v0",
        languages=list(languages),
        render_mode="rgb_array",
        generator=generator,
        part_way=part_way,
    )
    env = Monitor(env, info_keywords=("is_success",))
    if shaping > 0 or landing_shaping > 0:
        return ProgressShaping(env, shaping, landing_shaping, gamma, shaping_form)
    return env


def make_guided_env(languages: Sequence[str], guidance: Guidance) -> gym.Env:
    """One guided env (28-dim observations) on the training paths in ``languages``."""
    return GuidedObservation(monitored_env(languages), guidance)


def make_training_env(
    languages: Sequence[str],
    n_envs: int,
    guidance: Guidance,
    seed: int,
    shaping: float = 0.0,
    landing_shaping: float = 0.0,
    gamma: float = 1.0,
    shaping_form: str = "discounted",
    generator: RouteGenerator | None = None,
    part_way: float = 0.0,
) -> GuidanceVecEnv:
    """``n_envs`` envs in one process; their frames are embedded in one batch per step."""

    def make() -> gym.Env:
        env = monitored_env(languages, shaping, landing_shaping, gamma, shaping_form, generator, part_way)
        return FrameObservation(env, guidance.phrase_index)

    venv = DummyVecEnv([make] * n_envs)
    venv.seed(seed)
    return GuidanceVecEnv(venv, guidance)


def make_model(name: str, settings: AlgoParams, env, seed: int) -> BaseAlgorithm:
    """A new model of algorithm ``name`` in the settings' backend, with the params' settings."""
    check_hyperparameters(name, settings)
    extra = {}
    if settings.action_noise_sigma is not None:
        actions = env.action_space.shape[0]
        extra["action_noise"] = OrnsteinUhlenbeckActionNoise(
            mean=np.zeros(actions), sigma=settings.action_noise_sigma * np.ones(actions)
        )
    return algorithm(name, settings.backend)(
        "MlpPolicy",
        env,
        seed=seed,
        policy_kwargs={"net_arch": list(settings.net_arch)},
        verbose=0,
        **extra,
        **settings.hyperparameters,
    )


def next_multiple(steps: int, every: int) -> int:
    """The first multiple of ``every`` after ``steps``: when a periodic callback fires next."""
    return (steps // every + 1) * every


class GuidedEvalCallback(BaseCallback):
    """Every ``eval_every`` env steps: deterministic episodes on the curriculum's paths, logged.

    Logs, against env steps, the evaluation's mean reward (the paper's reward), success rate and
    mean episode length, and the training episodes' mean reward and length (SB3's Monitor), to a
    dvclive ``Live`` (DVC plots) and to ``self.history``.
    """

    def __init__(self, eval_env: gym.Env, eval_every: int, episodes: int, live=None) -> None:
        super().__init__()
        self.eval_env = eval_env
        self.eval_every = eval_every
        self.episodes = episodes
        self.live = live
        self.history: list[dict] = []
        self._next = eval_every
        self._last = 0  # the run's final step, known when training starts

    def _on_training_start(self) -> None:
        self._next = next_multiple(self.num_timesteps, self.eval_every)  # also when resuming
        self._last = self.locals["total_timesteps"]

    def _on_step(self) -> bool:
        # Not at the very last step: it comes before that step's update; evaluate the final model
        # after learn() instead (train_agent does).
        if self._next <= self.num_timesteps < self._last:
            self._next = next_multiple(self.num_timesteps, self.eval_every)
            self.evaluate()
        return True

    def evaluate(self) -> dict:
        paths = self.eval_env.unwrapped.paths
        results = [
            run_episode(
                self.eval_env,
                lambda obs: self.model.predict(obs, deterministic=True)[0],
                seed=EVAL_SEED_OFFSET + self.num_timesteps + k,
                instruction=paths[k % len(paths)],
            )
            for k in range(self.episodes)
        ]
        row = {
            "step": self.num_timesteps,
            "eval/mean_reward": float(np.mean([r.reward for r in results])),
            "eval/success_rate": float(np.mean([r.success for r in results])),
            "eval/completion": float(np.mean([r.completion for r in results])),
            "eval/mean_length": float(np.mean([r.steps for r in results])),
        }
        buffer = self.model.ep_info_buffer
        if buffer:
            row["train/mean_reward"] = float(np.mean([e["r"] for e in buffer]))
            row["train/mean_length"] = float(np.mean([e["l"] for e in buffer]))
        self.history.append(row)
        if self.live is not None:
            self.live.step = self.num_timesteps
            for key, value in row.items():
                if key != "step":
                    self.live.log_metric(key, value)
            self.live.next_step()
        return row


class Checkpoint(BaseCallback):
    """Saves the model (and the replay buffer of off-policy algorithms) every ``every`` env steps.

    One checkpoint is kept, overwritten each time, with a record of the run it belongs to, so that
    an interrupted stage resumes (:func:`resume`) and a finished one removes it (:meth:`clear`).
    """

    MODEL, BUFFER, RECORD = "checkpoint.zip", "replay_buffer.pkl", "checkpoint.json"

    def __init__(self, folder: FilePath, every: int, run: dict) -> None:
        super().__init__()
        self.folder, self.every, self.run = FilePath(folder), every, run
        self._next = every

    def _on_training_start(self) -> None:
        self._next = next_multiple(self.num_timesteps, self.every)

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        # At a rollout's end the replay buffer holds every transition so far (in _on_step it lacks
        # the current one), so a resumed run continues exactly.
        if self.num_timesteps >= self._next:
            self._next = next_multiple(self.num_timesteps, self.every)
            self.save()

    def save(self) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        self.model.save(self.folder / self.MODEL)
        if hasattr(self.model, "save_replay_buffer"):
            self.model.save_replay_buffer(self.folder / self.BUFFER)
        record = {**self.run, "steps": int(self.num_timesteps)}
        (self.folder / self.RECORD).write_text(json.dumps(record, indent=2) + "\n")

    def clear(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)


def resume(folder: FilePath, run: dict, name: str, backend: str, env) -> BaseAlgorithm | None:
    """The checkpointed model in ``folder`` if it belongs to the same ``run`` (algo, settings, encoders)."""
    folder = FilePath(folder)
    record_file = folder / Checkpoint.RECORD
    if not record_file.exists() or not (folder / Checkpoint.MODEL).exists():
        return None
    record = json.loads(record_file.read_text())
    if {k: record.get(k) for k in run} != run:
        return None
    model = algorithm(name, backend).load(folder / Checkpoint.MODEL, env=env)
    if hasattr(model, "load_replay_buffer") and (folder / Checkpoint.BUFFER).exists():
        model.load_replay_buffer(folder / Checkpoint.BUFFER)
    return model


MODEL_FILE = "model.zip"
RECORD_FILE = "agent.json"


class AgentNotFoundError(FileNotFoundError):
    """No trained agent where one was expected."""


def agent_record(folder: FilePath) -> dict:
    """The record (``agent.json``) of the trained agent in ``folder``; it fails, naming the stage
    that makes it, unless the folder holds both the record and the model."""
    folder = FilePath(folder)
    model_file, record_file = folder / MODEL_FILE, folder / RECORD_FILE
    if not model_file.exists() or not record_file.exists():
        raise AgentNotFoundError(
            f"no trained agent in {folder} (it needs {MODEL_FILE} and {RECORD_FILE}); it is made by the "
            f"'train_agent' stage: run `dvc repro train_agent@{folder.name}`"
        )
    return json.loads(record_file.read_text())


def load_agent(folder: FilePath, encoder_dir: FilePath) -> tuple[BaseAlgorithm, dict, Guidance]:
    """A trained agent (``train_agent``'s output folder): the model, its record, and the guidance
    built from the very encoders it was trained with (checked by checksum).

    It also puts torch on the stages' threads (``pipeline.machine``), as in training, so that a
    flight re-flown from its seed (``fly``, the report's GIFs) is the very one that was evaluated."""
    use_torch_threads()
    record = agent_record(folder)
    guidance = Guidance(encoder_dir, expected_checksum=record["encoder_checksum"])
    # Agents recorded before backends were a param are SB3's.
    backend = record.get("settings", {}).get("backend", "sb3")
    model = algorithm(record["algo"], backend).load(FilePath(folder) / MODEL_FILE, device="cpu")
    return model, record, guidance
