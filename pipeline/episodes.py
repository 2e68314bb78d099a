"""Fly one episode of ``GuidedLunarLander`` with any policy and record how it went."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from pipeline.lexicon import Instruction

Policy = Callable[[np.ndarray], np.ndarray]


@dataclass
class EpisodeResult:
    """The outcome of one episode (all rewards are the env's, i.e. the paper's reward)."""

    path: str
    seed: int | None
    reward: float
    steps: int
    success: bool
    waypoints_reached: int
    path_length: int
    landed: bool
    """Both legs touched the pad at some step (a landing, held or not)."""
    crashed: bool
    """The episode ended by a crash or by leaving the screen."""
    trajectory: list[tuple[float, float]] = field(default_factory=list)

    @property
    def completion(self) -> float:
        return self.waypoints_reached / self.path_length


def run_episode(
    env: gym.Env,
    policy: Policy,
    seed: int | None = None,
    instruction: str | Instruction | None = None,
    record_trajectory: bool = False,
    on_step: Callable[[dict], None] | None = None,
) -> EpisodeResult:
    """Reset ``env`` (with ``instruction`` if given) and step ``policy`` until the episode ends.

    ``on_step(info)`` is called after the reset and after every step (for frames, live output).
    """
    options = {"instruction": instruction} if instruction is not None else None
    observation, info = env.reset(seed=seed, options=options)
    if on_step is not None:
        on_step(info)
    lander = env.unwrapped
    total, steps, landed = 0.0, 0, False
    trajectory = []
    while True:
        observation, reward, terminated, truncated, info = env.step(policy(observation))
        total += float(reward)
        steps += 1
        landed = landed or all(lander.legs_on_pad())
        if record_trajectory:
            trajectory.append((float(lander.lander.position[0]), float(lander.lander.position[1])))
        if on_step is not None:
            on_step(info)
        if terminated or truncated:
            break
    return EpisodeResult(
        path=info["path"],
        seed=seed,
        reward=total,
        steps=steps,
        success=bool(info["is_success"]),
        waypoints_reached=info["waypoints_reached"],
        path_length=info["path_length"],
        landed=landed,
        crashed=info["reward_terms"]["crash"] < 0,
        trajectory=trajectory,
    )
