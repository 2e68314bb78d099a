"""The envs an agent trains in: the guided Lunar Lander (:func:`~pipeline.lander.monitor.monitored_env`)
with the training reward's shaping, vectorized (in worker processes when asked), and the recorder that
lets a killed training resume exactly."""

from __future__ import annotations

import copy
from collections.abc import Sequence

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv

import pipeline  # noqa: F401  (registers GuidedLunarLander-v0)
from pipeline.core.machine import use_torch_threads
from pipeline.embedding.guidance import FrameObservation, Guidance, GuidanceVecEnv
from pipeline.grid.routes import RouteGenerator
from pipeline.lander.monitor import monitored_env
from pipeline.lander.shaping import Shaping
from pipeline.training.workers import WorkerVecEnv, shares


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
    step in that many processes (``pipeline.training.workers``), each embedding its share's frames."""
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
