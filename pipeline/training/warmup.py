"""The scripted pilot's warm-up of a training: flying an off-policy algorithm's first steps into its
replay buffer (:func:`piloted`), or cloned into an on-policy policy before it learns (:func:`clone_pilot`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

import pipeline  # noqa: F401  (registers GuidedLunarLander-v0)
from pipeline.config.algorithms import registered
from pipeline.core.errors import PARAMS_FILE, ParamsError
from pipeline.lander.pilot import ScriptedPilot


@functools.cache
def piloted(cls: type[BaseAlgorithm]) -> type[BaseAlgorithm]:
    """Off-policy algorithm ``cls`` whose first ``pilot_steps`` env steps the scripted pilot flies in
    place of the uniform random actions SB3 takes before ``learning_starts``.

    Set ``model.pilot`` (a :class:`~pipeline.lander.pilot.ScriptedPilot`) and ``model.pilot_steps`` on an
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
    if not steps or not registered(name, backend).off_policy:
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
    if not steps or registered(name, backend).off_policy:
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
