"""The lander as training and evaluation fly it: the rendering env on a curriculum's paths, with SB3's
episode Monitor and, for training, the reward shaping inside it."""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
from stable_baselines3.common.monitor import Monitor

import pipeline  # noqa: F401  (registers GuidedLunarLander-v0)
from pipeline.grid.routes import RouteGenerator
from pipeline.lander.env import LOWERED
from pipeline.lander.shaping import ProgressShaping, Shaping


def monitored_env(
    languages: Sequence[str],
    shaping: Shaping | None = None,
    generator: RouteGenerator | None = None,
    part_way: float = 0.0,
    away_start: float = 0.0,
    terrain: str = LOWERED,
) -> gym.Env:
    """The rendering env on the training paths in ``languages`` (or on the ``generator``'s routes),
    with SB3's episode Monitor; ``part_way`` of its episodes start part way along their path,
    ``away_start`` of them away from it (``pipeline.lander.env``).

    The env pays the reading of the paper's reward that ``shaping`` names (none given: the paper
    reading). With an active ``shaping`` the agent is trained on the shaped reward (``pipeline.lander.shaping``,
    discounted by the training algorithm's ``gamma``); the Monitor, inside the shaping, records the
    unshaped reward.
    """
    env = gym.make(
        "GuidedLunarLander-v0",
        languages=list(languages),
        render_mode="rgb_array",
        generator=generator,
        part_way=part_way,
        away_start=away_start,
        reward_reading=shaping.reading if shaping is not None else "paper",
        terrain=terrain,
    )
    env = Monitor(env, info_keywords=("is_success",))
    if shaping is not None and shaping.active:
        return ProgressShaping(env, shaping)
    return env
