"""A training-only reward variant: potential-based progress shaping (Ng, Harada and Russell, 1999).

The paper's reward (``pipeline.reward``) pays -1 for each step without progress and +200 for a
landing that holds: a sparse signal for an agent that does not yet know where the target is. This
wrapper adds ``coef * (phi(s') - phi(s))`` with ``phi(s) = -(path length left to fly from s)``
(:meth:`~pipeline.reward.PathProgress.remaining_distance`): every world unit flown along the path
is worth ``coef``, flying back costs as much, and the sum over an episode telescopes to ``coef``
times the distance covered, so no loop pays. As in Gymnasium's own LunarLander shaping the
difference is undiscounted and the potential is not reset at the episode's end.

It is chosen in ``params.yaml`` (``training.shaping``; 0 keeps the paper's reward) and applies to
training only: evaluation, Monitor's episode rewards and every report use the paper's reward.
"""

from __future__ import annotations

import gymnasium as gym


class ProgressShaping(gym.Wrapper):
    """Adds ``coef`` per world unit of progress along the path to a ``GuidedLunarLander``'s reward.

    The shaping term of each step is in ``info["shaping"]``.
    """

    def __init__(self, env: gym.Env, coef: float) -> None:
        super().__init__(env)
        if coef < 0:
            raise ValueError(f"coef must be >= 0, not {coef}")
        self.coef = coef
        self._potential = 0.0

    def _phi(self) -> float:
        lander = self.env.unwrapped
        x, y = lander.lander.position
        return -lander.progress.remaining_distance(x, y)

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        self._potential = self._phi()
        return observation, info

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        potential = self._phi()
        shaping = self.coef * (potential - self._potential)
        self._potential = potential
        info["shaping"] = shaping
        return observation, reward + shaping, terminated, truncated, info
