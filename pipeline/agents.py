"""Algorithm name + params -> Stable-Baselines3 model on guided observations, and its callbacks.

Each algorithm has two implementations, chosen by its params section's ``backend``: ``sb3``
(Stable-Baselines3, PyTorch) and ``sbx`` (SBX, the same algorithms in JAX by SB3's maintainers,
with SB3's API: callbacks, save/load and replay buffers work alike). On this project's small
networks SBX's SAC trains about 1.7 times as fast on a CPU core (``python -m pipeline bench agents``).
"""

from __future__ import annotations

import copy
import functools
import inspect
import json
import pickle
import random
import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DDPG, PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv

import pipeline  # noqa: F401  (registers GuidedLunarLander-v0)
from pipeline.episodes import run_episodes
from pipeline.errors import PipelineError
from pipeline.evaluation import EPISODES_AT_ONCE, AgentPolicy
from pipeline.guidance import FrameObservation, Guidance, GuidanceVecEnv, GuidedObservation
from pipeline.integrity import IntegrityError, check_keyed_digests, check_md5, keyed_digest
from pipeline.machine import use_torch_threads
from pipeline.params import ALGOS, BACKENDS, PARAMS_FILE, AlgoParams, ParamsError
from pipeline.pilot import ScriptedPilot
from pipeline.routes import RouteGenerator
from pipeline.shaping import ProgressShaping, Shaping
from pipeline.workers import WorkerVecEnv, shares

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"sac": SAC, "ppo": PPO, "ddpg": DDPG}
assert tuple(ALGORITHMS) == ALGOS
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


@functools.cache
def piloted(cls: type[BaseAlgorithm]) -> type[BaseAlgorithm]:
    """Off-policy algorithm ``cls`` whose first ``pilot_steps`` env steps the scripted pilot flies in
    place of the uniform random actions SB3 takes before ``learning_starts``.

    Set ``model.pilot`` (a :class:`~pipeline.pilot.ScriptedPilot`) and ``model.pilot_steps`` on an
    instance. The pilot's transitions go to the replay buffer like any others, so the critic sees
    whole flights that reach every waypoint and land from the first update, where uniform random
    actions crash within a few seconds and never land. The env's reward is unchanged. Neither
    attribute is saved with the model: a saved agent loads as the algorithm's own class.
    """
    if not issubclass(cls, OffPolicyAlgorithm):
        raise TypeError(f"the pilot warm-up needs an off-policy algorithm, not {cls.__name__}")

    class Piloted(cls):
        pilot: ScriptedPilot | None = None
        pilot_steps: int = 0

        def _sample_action(self, learning_starts, action_noise=None, n_envs=1):
            if self.pilot is None or self.num_timesteps >= self.pilot_steps:
                return super()._sample_action(learning_starts, action_noise, n_envs)
            # The pilot reads each env's physics; after an episode's end the env has already been reset.
            action = np.array([self.pilot.finish(*steering) for steering in self.get_env().pilot_steering()])
            return action, self.policy.scale_action(action)

        def _excluded_save_params(self) -> list[str]:
            return [*super()._excluded_save_params(), "pilot", "pilot_steps"]

    Piloted.__name__ = Piloted.__qualname__ = f"Piloted{cls.__name__}"
    return Piloted


@dataclass(frozen=True)
class PilotWarmup:
    """The scripted pilot flies a training's first ``steps`` env steps (:func:`piloted`), with
    ``noise`` on its throttles drawn from a generator seeded with ``seed``."""

    steps: int
    noise: float
    seed: int

    def install(self, model: BaseAlgorithm) -> BaseAlgorithm:
        """Give ``model``, an instance of a :func:`piloted` class, this warm-up's pilot."""
        model.pilot = ScriptedPilot(noise=self.noise, seed=self.seed)
        model.pilot_steps = self.steps
        return model


def pilot_warmup(name: str, backend: str, steps: int, noise: float, seed: int) -> PilotWarmup | None:
    """The warm-up of ``steps`` pilot-flown steps for algorithm ``name``; None when there are none or
    the algorithm is on-policy (PPO learns from its own rollouts only, :func:`piloted` needs a buffer;
    see :func:`pilot_cloning` for its warm-up)."""
    if not steps or not issubclass(algorithm(name, backend), OffPolicyAlgorithm):
        return None
    return PilotWarmup(steps, noise, seed)


CLONING_EPOCHS = 50  # passes over the pilot's flights (20,000 steps: about 4,000 updates)
CLONING_BATCH = 256
# The cloned policy's exploration std (with `use_sde`, PPO's default, the std of the noise weights).
# With Gaussian action noise at the pilot's 0.3 or at 0.1, PPO's noisy policy landed its training
# episodes while its mean action, which evaluation flies, came to hover (docs/design.md).
CLONED_STD = 0.1


@dataclass(frozen=True)
class PilotCloning:
    """PPO's warm-up (:func:`clone_pilot`): the pilot flies ``steps`` env steps with ``noise`` on its
    throttles (generator seeded with ``seed``); the policy is fitted to them for ``epochs`` passes
    and then explores with standard deviation ``std``."""

    steps: int
    noise: float
    seed: int
    epochs: int = CLONING_EPOCHS
    std: float = CLONED_STD


def pilot_cloning(name: str, backend: str, steps: int, noise: float, seed: int) -> PilotCloning | None:
    """The on-policy warm-up (:func:`clone_pilot`) of ``steps`` pilot-flown env steps for algorithm
    ``name``; None when there are none or the algorithm is off-policy (:func:`pilot_warmup`)."""
    if not steps or issubclass(algorithm(name, backend), OffPolicyAlgorithm):
        return None
    if backend != "sb3":
        raise ParamsError(
            f"{PARAMS_FILE}: 'training.pilot_steps' is {steps}, but cloning the pilot into {name} needs "
            f"'{name}.backend' sb3, not {backend!r}; set training.pilot_steps=0 or {name}.backend=sb3"
        )
    return PilotCloning(steps, noise, seed)


def clone_pilot(model: BaseAlgorithm, cloning: PilotCloning, gamma: float) -> dict[str, float]:
    """Behaviour cloning of the scripted pilot into an on-policy model, before it learns.

    The pilot flies ``cloning.steps`` env steps in the model's envs with ``cloning.noise`` on its
    throttles, so that the flights also visit states a little off its course; each observation is
    labelled with the pilot's noise-free action there. The policy's mean action is fitted to the
    labels (mean squared error) for ``cloning.epochs`` passes, its standard deviation is set to
    ``cloning.std``, and the value function is fitted to the flights' discounted training returns
    (the episodes that ended). Without it PPO starts from random actions, which crash within
    seconds and never land, and settles on crashing early: one -100 is cheaper than a long episode
    of -1 steps at gamma 0.999. These steps are not counted in the training's steps.

    :return: the mean absolute action error of the policy's mean before and after cloning, and the
        pilot's share of landed episodes in the data.
    """
    env = model.get_env()
    flying, labelling = ScriptedPilot(noise=cloning.noise, seed=cloning.seed), ScriptedPilot()
    observations, labels, rewards, dones, landed = [], [], [], [], []
    observation = env.reset()
    for _ in range(-(-cloning.steps // env.num_envs)):
        steering = env.pilot_steering()
        observations.append(observation)
        labels.append([labelling.finish(*s) for s in steering])
        observation, reward, done, infos = env.step(np.array([flying.finish(*s) for s in steering]))
        rewards.append(reward)
        dones.append(done)
        landed += [info.get("is_success", False) for info, ended in zip(infos, done, strict=True) if ended]
    observations, labels = np.concatenate(observations), np.concatenate(labels).astype(np.float32)
    returns, complete = discounted_returns(np.array(rewards), np.array(dones), gamma)

    policy = model.policy
    policy.set_training_mode(True)
    obs_tensor = torch.as_tensor(observations, dtype=torch.float32)
    label_tensor = torch.as_tensor(labels)
    return_tensor = torch.as_tensor(returns.reshape(-1), dtype=torch.float32)
    complete_tensor = torch.as_tensor(complete.reshape(-1))

    def action_error() -> float:
        with torch.no_grad():
            return float((policy.get_distribution(obs_tensor).distribution.mean - label_tensor).abs().mean())

    before = action_error()
    rng = np.random.default_rng(cloning.seed)
    for _ in range(cloning.epochs):
        for batch in np.array_split(rng.permutation(len(observations)), max(1, len(observations) // CLONING_BATCH)):
            distribution = policy.get_distribution(obs_tensor[batch])
            loss = torch.nn.functional.mse_loss(distribution.distribution.mean, label_tensor[batch])
            values = policy.predict_values(obs_tensor[batch]).flatten()
            kept = complete_tensor[batch]
            if kept.any():
                loss = loss + torch.nn.functional.mse_loss(values[kept], return_tensor[batch][kept])
            policy.optimizer.zero_grad()
            loss.backward()
            policy.optimizer.step()
    with torch.no_grad():
        policy.log_std.fill_(float(np.log(cloning.std)))
    policy.set_training_mode(False)
    return {
        "action_error_before": before,
        "action_error_after": action_error(),
        "pilot_landed": float(np.mean(landed or [0.0])),
    }


def discounted_returns(rewards: np.ndarray, dones: np.ndarray, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """Per step and env (arrays ``(steps, envs)``), the discounted return to the end of its episode,
    and whether that episode ended within the data (the returns of the last, cut-off ones are partial)."""
    returns = np.zeros_like(rewards, dtype=np.float64)
    complete = np.zeros(rewards.shape, dtype=bool)
    following = np.zeros(rewards.shape[1])
    ended = np.zeros(rewards.shape[1], dtype=bool)
    for t in range(len(rewards) - 1, -1, -1):
        following = np.where(dones[t], 0.0, following)
        ended = ended | dones[t]
        following = rewards[t] + gamma * following
        returns[t], complete[t] = following, ended
    return returns, complete


def discount(name: str, settings: AlgoParams) -> float:
    """The gamma algorithm ``name`` trains with: its hyperparameter, else the class's default."""
    default = inspect.signature(algorithm(name, settings.backend).__init__).parameters["gamma"].default
    return float(settings.hyperparameters.get("gamma", default))


def monitored_env(
    languages: Sequence[str],
    shaping: Shaping | None = None,
    generator: RouteGenerator | None = None,
    part_way: float = 0.0,
    away_start: float = 0.0,
) -> gym.Env:
    """The rendering env on the training paths in ``languages`` (or on the ``generator``'s routes),
    with SB3's episode Monitor; ``part_way`` of its episodes start part way along their path,
    ``away_start`` of them away from it (``pipeline.env``).

    With an active ``shaping`` the agent is trained on the shaped reward (``pipeline.shaping``,
    discounted by the training algorithm's ``gamma``); the Monitor, inside the shaping, still
    records the paper's reward.
    """
    env = gym.make(
        "GuidedLunarLander-v0",
        languages=list(languages),
        render_mode="rgb_array",
        generator=generator,
        part_way=part_way,
        away_start=away_start,
    )
    env = Monitor(env, info_keywords=("is_success",))
    if shaping is not None and shaping.active:
        return ProgressShaping(env, shaping)
    return env


def make_guided_env(languages: Sequence[str], guidance: Guidance) -> gym.Env:
    """One guided env (28-dim observations) on the training paths in ``languages``."""
    return GuidedObservation(monitored_env(languages), guidance)


class EpisodeRecorder(gym.Wrapper):
    """Records how the current episode began (the reset's seed and options, or, unseeded, the env's
    random generator state) and every action since, so that a fresh env is brought to the very same
    state by :meth:`replay_episode`: the physics is deterministic. It is what lets a training that was
    killed resume exactly (:class:`Checkpoint`)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.recorded_episode: dict | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        generator = None if seed is not None else copy.deepcopy(self.unwrapped.np_random.bit_generator.state)
        self.recorded_episode = {"seed": seed, "options": options, "generator": generator, "actions": []}
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        self.recorded_episode["actions"].append(np.array(action, copy=True))
        return self.env.step(action)

    def replay_episode(self, episode: dict | None) -> None:
        """Reset as ``episode`` began and take its actions (a recorded episode, or None: no episode yet)."""
        if episode is None:
            return
        if episode["generator"] is not None:
            self.unwrapped.np_random.bit_generator.state = episode["generator"]
        self.reset(seed=episode["seed"], options=episode["options"])
        for action in episode["actions"]:
            _, _, terminated, truncated, _ = self.step(action)
            if terminated or truncated:
                raise RuntimeError("a replayed episode ended early: the env is not deterministic")


def make_training_env(
    languages: Sequence[str],
    n_envs: int,
    guidance: Guidance,
    seed: int,
    shaping: Shaping | None = None,
    generator: RouteGenerator | None = None,
    part_way: float = 0.0,
    away_start: float = 0.0,
    workers: int = 1,
) -> GuidanceVecEnv | WorkerVecEnv:
    """``n_envs`` envs; their frames are embedded in one batch per step. With ``workers`` > 1 they
    step in that many processes (``pipeline.workers``), each embedding its share's frames."""
    if workers > 1:
        encoder_dir = guidance.encoder_dir

        def maker(first: int, count: int):
            def make_share() -> GuidanceVecEnv:
                use_torch_threads()  # a worker is a fresh interpreter
                return make_training_env(
                    languages, count, Guidance(encoder_dir), seed + first, shaping, generator, part_way, away_start
                )

            return make_share

        # Each share is seeded as in one process (env i: seed + i) by its own make_training_env.
        return WorkerVecEnv([maker(share.start, len(share)) for share in shares(n_envs, workers)])

    def make() -> gym.Env:
        env = monitored_env(languages, shaping, generator, part_way, away_start)
        return EpisodeRecorder(FrameObservation(env, guidance))

    venv = DummyVecEnv([make] * n_envs)
    venv.seed(seed)
    return GuidanceVecEnv(venv, guidance)


def make_model(name: str, settings: AlgoParams, env, seed: int, warmup: PilotWarmup | None = None) -> BaseAlgorithm:
    """A new model of algorithm ``name`` in the settings' backend, with the params' settings (their
    hyperparameter names checked by ``pipeline.params`` against :data:`~pipeline.params.HYPERPARAMETERS`)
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


def next_multiple(steps: int, every: int) -> int:
    """The first multiple of ``every`` after ``steps``: when a periodic callback fires next."""
    return (steps // every + 1) * every


class GuidedEvalCallback(BaseCallback):
    """Every ``eval_every`` env steps: deterministic episodes on the curriculum's paths, logged.

    Logs, against env steps, the evaluation's mean reward (the paper's reward), success rate and
    mean episode length, and the training episodes' mean reward and length (SB3's Monitor), to a
    dvclive ``Live`` (DVC plots) and to ``self.history``.
    """

    def __init__(self, languages: Sequence[str], guidance: Guidance, eval_every: int, episodes: int, live=None) -> None:
        super().__init__()
        # As the evaluate stage flies: up to EPISODES_AT_ONCE episodes side by side, one batch
        # through the encoders and the policy (the curve only: training never reads it).
        self.envs = [monitored_env(languages) for _ in range(min(episodes, EPISODES_AT_ONCE))]
        self.guidance = guidance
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
        paths = self.envs[0].unwrapped.paths
        starts = [
            {"seed": EVAL_SEED_OFFSET + self.num_timesteps + k, "instruction": paths[k % len(paths)]}
            for k in range(self.episodes)
        ]
        results = [run.result() for run in run_episodes(self.envs, AgentPolicy(self.model, self.guidance), starts)]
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
        self._record(row)
        return row

    def restore(self, history: list[dict]) -> None:
        """Take up the curve of a resumed run: its rows, logged again, before the new ones."""
        for row in history:
            self._record(row)

    def _record(self, row: dict) -> None:
        self.history.append(row)
        log_row(self.live, row)


def log_row(live, row: dict) -> None:
    """Log ``row`` (``step`` and metrics) to a dvclive ``Live`` at its step; nothing if ``live`` is None."""
    if live is None:
        return
    live.step = row["step"]
    for key, value in row.items():
        if key != "step":
            live.log_metric(key, value)
    live.next_step()


class TrainingDiagnostics(KVWriter):
    """SB3's own training diagnostics, each time its logger dumps them (every 4 episodes for the
    off-policy algorithms, every rollout for PPO): the losses, the entropy coefficient, the learning
    rate, updates, episodes and fps, as rows to a dvclive ``Live`` and to :attr:`rows`, which a
    :class:`Checkpoint` keeps, so that a resumed run's diagnostics go on from where they were.

    Attach it with :meth:`attach`; the model's logger then writes to it as to SB3's own outputs.
    """

    def __init__(self, live=None, rows: list[dict] | None = None) -> None:
        self.live = live
        self.rows: list[dict] = []
        for row in rows or []:
            self._record(row)

    def attach(self, model: BaseAlgorithm) -> None:
        model.logger.output_formats.append(self)

    def write(self, key_values: dict, key_excluded: dict, step: int = 0) -> None:
        numbers = {
            key: float(value)
            for key, value in sorted(key_values.items())
            if isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)
        }
        self._record({"step": int(step), **numbers})

    def _record(self, row: dict) -> None:
        self.rows.append(row)
        log_row(self.live, row)

    def close(self) -> None:
        pass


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


DIGESTS = "digests"  # in a checkpoint's record: the keyed digest of each of its files (pipeline.integrity)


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
            check_keyed_digests(candidate, record.get(DIGESTS))  # before anything in it is unpickled
            if set(record[DIGESTS]) != {f.name for f in candidate.iterdir() if f.name != Checkpoint.RECORD}:
                raise IntegrityError(f"{candidate} holds other files than it records")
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


MODEL_FILE = "model.zip"
RECORD_FILE = "agent.json"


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


def recorded_model_md5(folder: Path, record: dict) -> str | None:
    """The md5 recorded for the agent's ``model.zip`` in ``folder``: for a shipped agent the one in
    ``models/shipped/shipped.json`` (a shipped model is saved for inference, not the trained file),
    else its record's ``model_md5``."""
    from pipeline.shipped import shipped_model_md5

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
    mismatch, like a damaged file, is a :class:`~pipeline.errors.PipelineError` naming the file.

    It also puts torch on the stages' threads (``pipeline.machine``), as in training, so that a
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
