"""A training-only reward variant: potential-based progress shaping (Ng, Harada and Russell, 1999).

The paper's reward (``pipeline.reward``) pays -1 for each step without progress and +200 for a
landing that holds: a sparse signal for an agent that does not yet know where the target is. This
wrapper adds ``F(s, s') = gamma * phi(s') - phi(s)`` with ``phi(s) = -coef * (path length left to
fly from s)`` (:meth:`~pipeline.reward.PathProgress.remaining_distance`), ``gamma`` the training
algorithm's discount and ``phi = 0`` at a terminal state. That is the form for which Ng, Harada and
Russell prove that the optimal policy of the shaped reward is the paper reward's: discounted as
the algorithm discounts, the terms of an episode sum to ``gamma**T * phi(s_T) - phi(s_0)``, which
is ``-phi(s_0)`` when the episode ends (landed or crashed) and depends on no action. A time-limit
truncation is not terminal: its state keeps its potential, as the algorithm bootstraps from it.

A second, optional term aims the final approach: once the pad is the target, the potential also
falls by ``landing`` per world unit the lander is off the pad's center line, fading in over the
last half region height above the pad (``LANDING_BAND``). A landing holds only with both legs
between the flags (the body within about 1.2 units of the center), and the paper's reward says so
only at the end, with +200 or nothing; this term gives the approach a slope towards the middle. It
is zero higher up, so reaching a waypoint in the middle row does not change the potential.

Both are chosen in ``params.yaml`` (``training.shaping``, ``training.landing_shaping``; 0 and 0
keep the paper's reward) and apply to training only: evaluation, Monitor's episode rewards and
every report use the paper's reward.
"""

from __future__ import annotations

import gymnasium as gym

from pipeline.params import SHAPING_FORMS
from pipeline.regions import LANDED_Y, PAD_X, REGION_H

LANDING_BAND = REGION_H / 2  # height above the landed position over which the landing term fades in


class ProgressShaping(gym.Wrapper):
    """Adds ``gamma * phi(s') - phi(s)`` to a ``GuidedLunarLander``'s reward, the potential ``phi``
    falling by ``coef`` per world unit of path left to fly and, with ``landing`` > 0, by ``landing``
    per world unit the final approach is off the pad's center line; ``phi = 0`` once terminated.

    :param gamma: the discount of the algorithm that trains on the shaped reward.
    :param form: ``"discounted"`` (the above, which keeps the optimal policy) or
        ``"undiscounted"``: ``phi(s') - phi(s)`` with ``phi`` kept at a terminal state, the form of
        Gymnasium's LunarLander and of this project's runs before commit e3c6c57. It pays nothing
        back when an episode ends far from the pad, which makes a crash cost the path left to fly,
        and adds ``(1 - gamma) * phi(s')`` a step: it does not keep the optimal policy.

    The shaping term of each step is in ``info["shaping"]``.
    """

    def __init__(
        self, env: gym.Env, coef: float, landing: float = 0.0, gamma: float = 1.0, form: str = "discounted"
    ) -> None:
        super().__init__(env)
        for name, value in (("coef", coef), ("landing", landing)):
            if value < 0:
                raise ValueError(f"{name} must be >= 0, not {value}")
        if not 0 < gamma <= 1:
            raise ValueError(f"gamma must be in (0, 1], not {gamma}")
        if form not in SHAPING_FORMS:
            raise ValueError(f"form must be one of {', '.join(SHAPING_FORMS)}, not {form!r}")
        if form == "undiscounted":
            gamma = 1.0
        self.form = form
        self.coef = coef
        self.landing = landing
        self.gamma = gamma
        self._potential = 0.0

    def potential(self) -> float:
        """The potential of the lander's current state (already scaled by the coefficients)."""
        lander = self.env.unwrapped
        x, y = lander.lander.position
        progress = lander.progress
        potential = -self.coef * progress.remaining_distance(x, y)
        if self.landing and progress.ready_to_land:
            nearness = min(1.0, max(0.0, 1.0 - (y - LANDED_Y) / LANDING_BAND))
            potential -= self.landing * abs(x - PAD_X) * nearness
        return potential

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        self._potential = self.potential()
        return observation, info

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        potential = 0.0 if terminated and self.form == "discounted" else self.potential()
        shaping = self.gamma * potential - self._potential
        self._potential = potential
        info["shaping"] = shaping
        return observation, reward + shaping, terminated, truncated, info
