"""Fly one episode of ``GuidedLunarLander`` with any policy and record how it went."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from pipeline.lander.reward import READINGS, reward_by_reading
from pipeline.language.lexicon import Instruction

Policy = Callable[[np.ndarray], np.ndarray]


@dataclass
class EpisodeResult:
    """The outcome of one episode. Its rewards are the env's unshaped reward under each reading
    (``pipeline.lander.reward.READINGS``), whichever the env returns."""

    path: str
    seed: int | None
    reward: float
    """The paper reading's reward."""
    steps: int
    success: bool
    waypoints_reached: int
    path_length: int
    landed: bool
    """Both legs touched the pad at some step (a landing, held or not)."""
    crashed: bool
    """The episode ended by a crash or by leaving the screen."""
    reward_strict: float = math.nan
    """The strict reading's reward (NaN where it was not recorded)."""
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
    run = EpisodeRun(env, seed, instruction, record_trajectory, on_step)
    while not run.done:
        run.step(policy(run.observation))
    return run.result()


class EpisodeRun:
    """One episode under way, stepped from outside: what lets a policy act for many at once
    (``pipeline.evaluation.evaluate.fly_suites``). Created, it resets ``env``; the arguments are
    :func:`run_episode`'s."""

    def __init__(
        self,
        env: gym.Env,
        seed: int | None = None,
        instruction: str | Instruction | None = None,
        record_trajectory: bool = False,
        on_step: Callable[[dict], None] | None = None,
    ) -> None:
        self.env, self.seed, self.record_trajectory, self.on_step = env, seed, record_trajectory, on_step
        options = {"instruction": instruction} if instruction is not None else None
        self.observation, self.info = env.reset(seed=seed, options=options)
        if on_step is not None:
            on_step(self.info)
        self.rewards = dict.fromkeys(READINGS, 0.0)
        self.steps, self.landed, self.done = 0, False, False
        self.trajectory: list[tuple[float, float]] = []

    def step(self, action: np.ndarray) -> None:
        """Take ``action``; ``done`` tells whether the episode ended."""
        if self.done:
            raise RuntimeError("the episode has ended")
        lander = self.env.unwrapped
        self.observation, _, terminated, truncated, self.info = self.env.step(action)
        for reading, value in reward_by_reading(self.info["reward_terms"]).items():
            self.rewards[reading] += value
        self.steps += 1
        self.landed = self.landed or all(lander.legs_on_pad())
        if self.record_trajectory:
            self.trajectory.append((float(lander.lander.position[0]), float(lander.lander.position[1])))
        if self.on_step is not None:
            self.on_step(self.info)
        self.done = bool(terminated or truncated)

    def result(self) -> EpisodeResult:
        """How the episode went (once ``done``)."""
        if not self.done:
            raise RuntimeError("the episode is still under way")
        info = self.info
        return EpisodeResult(
            path=info["path"],
            seed=self.seed,
            reward=self.rewards["paper"],
            reward_strict=self.rewards["strict"],
            steps=self.steps,
            success=bool(info["is_success"]),
            waypoints_reached=info["waypoints_reached"],
            path_length=info["path_length"],
            landed=self.landed,
            crashed=info["reward_terms"]["crash"] < 0,
            trajectory=self.trajectory,
        )


BatchPolicy = Callable[[Sequence[EpisodeRun]], np.ndarray]
"""Actions for many episodes under way at once: one row per run, in the order of the runs."""


def run_episodes(
    envs: Sequence[gym.Env],
    policy: BatchPolicy,
    starts: Sequence[dict[str, Any]],
    on_done: Callable[[], None] | None = None,
) -> list[EpisodeRun]:
    """Fly one episode per entry of ``starts`` (:class:`EpisodeRun`'s keyword arguments but the
    env), as many at once as there are ``envs``: ``policy`` acts for all of them in one call (one
    batch through the encoders and the agent's network). Which env flies which episode, and so the
    batches, follow from the order of ``starts`` alone. Returns the finished runs in that order;
    ``on_done()`` is called as each ends (a progress bar)."""
    if not envs:
        raise ValueError("run_episodes needs at least one env")
    finished: list[EpisodeRun | None] = [None] * len(starts)
    flying: dict[int, tuple[int, EpisodeRun]] = {}  # env index -> (index in starts, run)
    waiting = iter(enumerate(starts))
    while True:
        for slot in range(len(envs)):
            if slot in flying:
                continue
            job = next(waiting, None)
            if job is None:
                break
            index, start = job
            flying[slot] = (index, EpisodeRun(envs[slot], **start))
        if not flying:
            return finished
        slots = sorted(flying)
        actions = policy([flying[slot][1] for slot in slots])
        for slot, action in zip(slots, actions, strict=True):
            index, run = flying[slot]
            run.step(action)
            if run.done:
                finished[index] = run
                del flying[slot]
                if on_done is not None:
                    on_done()
