"""A training-only reward variant: potential-based progress shaping (Ng, Harada and Russell, 1999).

The paper's reward (``pipeline.lander.reward``) pays -1 for each step without progress and +200 for a
landing that holds: a sparse signal for an agent that does not yet know where the target is. This
wrapper adds ``F(s, s') = gamma * phi(s') - phi(s)`` with ``phi(s) = -coef * (path length left to
fly from s)`` (:meth:`~pipeline.lander.reward.PathProgress.remaining_distance`), ``gamma`` the training
algorithm's discount and ``phi = 0`` at a terminal state. That is the form for which Ng, Harada and
Russell prove that the optimal policy of the shaped reward is the paper reward's: discounted as
the algorithm discounts, the terms of an episode sum to ``gamma**T * phi(s_T) - phi(s_0)``, which
is ``-phi(s_0)`` when the episode ends (landed or crashed) and depends on no action. A time-limit
truncation is not terminal: its state keeps its potential, as the algorithm bootstraps from it.

On a leg that changes row and column by one each (top left to middle center), the straight line
to the target's center crosses a third region, which the paper's reward charges -1 a step; the
only way that stays on the path is through the corner the two regions share. With ``corner`` (0 to
1) that share of the path left to fly to such a target is measured through the corner
(:meth:`~pipeline.lander.reward.PathProgress.remaining_distance`), so that the potential leads there.

A second, optional term aims the final approach: once the pad is the target, the potential also
falls by ``landing`` per world unit the lander is off the pad's center line, fading in over the
last half region height above the pad (``LANDING_BAND``). A landing holds only with both legs
between the flags (the body within about 1.2 units of the center), and the paper's reward says so
only at the end, with +200 or nothing; this term gives the approach a slope towards the middle. It
is zero higher up, so reaching a waypoint in the middle row does not change the potential.

A third, optional term is for the touchdown, the part of the flight that fails most (a lander that
reaches the pad and crashes, hovers or keeps hopping). Over the same band above the pad, once the
pad is the target, the potential is Gymnasium's ``LunarLander`` shaping for landing, per unit of
``touchdown`` (10 gives Gymnasium's own weights): ``-2 * speed`` (world units a second),
``-10 * |angle|`` (radians), ``+1`` for each leg on the pad, and ``+2 * held`` where ``held`` is the
share of the 25 steps a landing must hold (``pipeline.lander.reward.SETTLE_STEPS``) that it has held so far,
so that every step the lander stays down pays at once and a hop gives it all back.

All three are chosen in ``params.yaml`` (``training.shaping``, ``training.landing_shaping``,
``training.touchdown_shaping``; 0, 0 and 0 keep the paper's reward) and apply to training only:
evaluation, Monitor's episode rewards and every report use the paper's reward.

Not a shaping term, and so not policy-keeping: ``training.step_penalty`` scales the paper's own -1
for a step without progress or off the path (its ``progress`` term), so that training can weigh the
paper reward's time and path costs against the shaping's pay for distance flown; 1 keeps them.
``training.off_path_penalty`` charges only the steps off the path that much more: the paper's -1 for
them is what its reward loses on the legs that change row and column (the results page, *Where the
paper's reward goes*); 0 keeps it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym

from pipeline.config.params import SHAPING_FORMS, TrainingParams
from pipeline.grid.regions import LANDED_Y, PAD_X, REGION_H
from pipeline.lander.reward import PROGRESS_TERM, READINGS, SETTLE_STEPS

LANDING_BAND = REGION_H / 2  # height above the landed position over which the landing terms fade in
# Gymnasium's LunarLander shaping, per unit of `touchdown`, in world units: its potential falls by 100
# per unit of normalized speed (0.2 of a world unit a second sideways, 0.13 upright: 0.2 here for
# both) and per radian of tilt, and rises by 10 per leg down; 10 units of `touchdown` give its weights.
TOUCHDOWN_SPEED = 2.0  # per world unit a second
TOUCHDOWN_ANGLE = 10.0  # per radian
TOUCHDOWN_LEG = 1.0  # per leg on the pad
TOUCHDOWN_HOLD = 2.0  # once the landing has held for SETTLE_STEPS steps; in proportion before


@dataclass(frozen=True)
class Shaping:
    """The training reward's shaping: coefficients, the discount and the form (``params.yaml``,
    section ``training``; :class:`ProgressShaping` documents each)."""

    coef: float = 0.0
    """Per world unit of path left to fly."""
    landing: float = 0.0
    """Per world unit the final approach is off the pad's center line."""
    touchdown: float = 0.0
    """Units of Gymnasium's landing shaping (speed, angle, legs) and of the hold term near the pad."""
    gamma: float = 1.0
    """The discount of the algorithm that trains on the shaped reward."""
    form: str = "discounted"
    """Potential-based (``discounted``, the policy-preserving form) unless given; the pipeline's is
    ``training.shaping_form`` (:func:`from_params`), by default :data:`~pipeline.config.params.DEFAULT_SHAPING_FORM`."""
    step_penalty: float = 1.0
    """What a step the paper's reward pays -1 for (no progress, or off the path) costs in training."""
    off_path: float = 0.0
    """What a step in a region off the path costs in training on top of that."""
    corner: float = 0.0
    """Share of the way to a target diagonal to the last waypoint measured through their shared corner."""
    reading: str = "paper"
    """The reading of the paper's reward the env pays, that the shaping is added to
    (``pipeline.lander.reward.READINGS``)."""

    def __post_init__(self) -> None:
        for name in ("coef", "landing", "touchdown", "step_penalty", "off_path"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, not {getattr(self, name)}")
        if not 0 <= self.corner <= 1:
            raise ValueError(f"corner must be in [0, 1], not {self.corner}")
        if not 0 < self.gamma <= 1:
            raise ValueError(f"gamma must be in (0, 1], not {self.gamma}")
        if self.reading not in READINGS:
            raise ValueError(f"reading must be one of {', '.join(READINGS)}, not {self.reading!r}")
        if self.form not in SHAPING_FORMS:
            raise ValueError(f"form must be one of {', '.join(SHAPING_FORMS)}, not {self.form!r}")

    @classmethod
    def from_params(cls, training: TrainingParams, gamma: float) -> Shaping:
        """The shaping that params section ``training`` asks for, under the training algorithm's ``gamma``."""
        return cls(
            coef=training.shaping,
            landing=training.landing_shaping,
            touchdown=training.touchdown_shaping,
            gamma=gamma,
            form=training.shaping_form,
            step_penalty=training.step_penalty,
            off_path=training.off_path_penalty,
            corner=training.corner_shaping,
            reading=training.reward_reading,
        )

    @property
    def active(self) -> bool:
        """Whether any term is on (else the paper's reward is trained on as it is)."""
        return self.coef > 0 or self.landing > 0 or self.touchdown > 0 or self.step_penalty != 1.0 or self.off_path > 0


class ProgressShaping(gym.Wrapper):
    """Adds ``gamma * phi(s') - phi(s)`` to a ``GuidedLunarLander``'s reward, the potential ``phi``
    falling by ``coef`` per world unit of path left to fly and, near the pad once it is the target,
    by ``landing`` per world unit off the pad's center line and by ``touchdown`` units of the
    touchdown terms (module docstring); ``phi = 0`` once terminated.

    :param shaping: the coefficients, the algorithm's discount and the form: ``"discounted"`` (the
        above, which keeps the optimal policy) or ``"undiscounted"``: ``phi(s') - phi(s)`` with
        ``phi`` kept at a terminal state, the form of Gymnasium's LunarLander and of this project's
        runs before commit e3c6c57. It pays nothing back when an episode ends far from the pad, which
        makes a crash cost the path left to fly, and adds ``(1 - gamma) * phi(s')`` a step: it does
        not keep the optimal policy.

    The shaping term of each step is in ``info["shaping"]``.
    """

    def __init__(self, env: gym.Env, shaping: Shaping) -> None:
        super().__init__(env)
        self.shaping = shaping
        self.gamma = 1.0 if shaping.form == "undiscounted" else shaping.gamma
        self._potential = 0.0

    def potential(self) -> float:
        """The potential of the lander's current state (already scaled by the coefficients)."""
        shaping, lander = self.shaping, self.env.unwrapped
        x, y = lander.lander.position
        progress = lander.progress
        potential = -shaping.coef * progress.remaining_distance(x, y, shaping.corner)
        if (shaping.landing or shaping.touchdown) and progress.ready_to_land:
            nearness = min(1.0, max(0.0, 1.0 - (y - LANDED_Y) / LANDING_BAND))
            if nearness > 0:
                potential -= shaping.landing * abs(x - PAD_X) * nearness
                if shaping.touchdown:
                    potential += shaping.touchdown * nearness * self._touchdown(lander)
        return potential

    @staticmethod
    def _touchdown(lander) -> float:
        """The touchdown terms of the lander's state, per unit of ``touchdown``."""
        vx, vy = lander.lander.linearVelocity
        angle = abs(math.remainder(lander.lander.angle, math.tau))
        legs = sum(lander.reward_fn.previous.legs_on_pad)  # the step's state, as the reward saw it
        held = min(lander.reward_fn.landed_steps, SETTLE_STEPS) / SETTLE_STEPS
        slowness = -TOUCHDOWN_SPEED * math.hypot(vx, vy) - TOUCHDOWN_ANGLE * angle
        return slowness + TOUCHDOWN_LEG * legs + TOUCHDOWN_HOLD * held

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        self._potential = self.potential()
        return observation, info

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        potential = 0.0 if terminated and self.shaping.form == "discounted" else self.potential()
        shaping = self.gamma * potential - self._potential
        self._potential = potential
        info["shaping"] = shaping
        progress = info["reward_terms"][PROGRESS_TERM[self.env.unwrapped.reward_fn.reading]]  # the env's reading
        penalty = (self.shaping.step_penalty - 1.0) * progress
        # As the paper's reward judges the step, after it: a waypoint just reached is on the path.
        if self.shaping.off_path and not self.env.unwrapped.progress.on_path(info["region"]):
            penalty -= self.shaping.off_path
        return observation, reward + shaping + penalty, terminated, truncated, info
