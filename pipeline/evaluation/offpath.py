"""Where a flight leaves its path: the steps the strict reading of the paper's reward charges for a
region off the path, by leg and region, and how deep into that region they go.

The strict reading (``pipeline.lander.reward.READINGS``) pays -1 for every step in a region that is
neither the last reached waypoint's nor the target's (``pipeline.lander.reward.PathProgress.on_path``).
Counted per episode, those steps say how much of that reward a flight loses (the results page,
*Where the strict reading's reward goes*); this module says where: on which leg, in which region,
and whether the flight grazed the region (a corner cut a few tenths of a unit wide) or crossed deep
into it. ``guided-lander off-path`` prints
the table for a trained agent, and a second one, :func:`reward_split_table`: where the rest of the
reward goes (:class:`RewardSplit`), the landing's settle among it.

A leg from middle left or right to bottom center keeps to its path only through the corner the two
regions share, at the bottom row's top edge, and the terrain there is generated anew each episode:
:func:`corner_clearance` says how far above it that corner is.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields

import numpy as np

from pipeline.evaluation.evaluate import diagonal_legs
from pipeline.grid.regions import REGION_H, REGION_W, region_bounds, region_of
from pipeline.lander.episodes import EpisodeResult, Policy, run_episode
from pipeline.lander.reward import LEG_ON_PAD_REWARD, PathProgress
from pipeline.lander.terrain import terrain_height
from pipeline.language.lexicon import Instruction

GRAZE = 0.3  # world units (4.5 px): a step this close to the path's regions only grazes the region off it
BOTTOM_CORNERS = (REGION_W, 2 * REGION_W)  # x of the corners into bottom center from middle left and right


@dataclass(frozen=True)
class OffPathStep:
    """One step the strict reading charges for being off the path."""

    leg: tuple[str, str]
    """(last reached waypoint's region, target's region) during the step."""
    region: str
    """The region the lander was in, off the path."""
    depth: float
    """World distance from the lander to the nearest of the leg's two regions."""


def distance_to_region(x: float, y: float, region: str) -> float:
    """World distance from ``(x, y)`` to the rectangle of ``region`` (0 inside it)."""
    x_min, x_max, y_min, y_max = region_bounds(region)
    return math.hypot(max(x_min - x, 0.0, x - x_max), max(y_min - y, 0.0, y - y_max))


def off_path_steps(path: Instruction, trajectory: Sequence[tuple[float, float]]) -> list[OffPathStep]:
    """The steps of a flight on ``path`` off its path, from the lander's positions (one after each
    step, as ``run_episode`` records them), judged as the strict reading judges them: after the
    step's region has counted as a waypoint reached."""
    progress = PathProgress(path)
    steps = []
    for x, y in trajectory:
        region = region_of(x, y)
        leg = (progress.last_region, progress.target.region)
        progress.update(region)
        if not progress.on_path(region):
            depth = min(distance_to_region(x, y, leg[0]), distance_to_region(x, y, leg[1]))
            steps.append(OffPathStep(leg, region, depth))
    return steps


def off_path_table(flights: Iterable[tuple[Instruction, Sequence[tuple[float, float]]]]) -> str:
    """A Markdown table of where the ``(path, trajectory)`` flights left their path: per leg and
    region off it, the steps per flight of a path with that leg, and their depth (median, 90th
    percentile, share within :data:`GRAZE`), the costliest first."""
    depths: dict[tuple[tuple[str, str], str], list[float]] = defaultdict(list)
    flights_with_leg: dict[tuple[str, str], int] = defaultdict(int)
    total = 0
    for path, trajectory in flights:
        total += 1
        for leg in set(zip(path.regions, path.regions[1:], strict=False)):
            flights_with_leg[leg] += 1
        for step in off_path_steps(path, trajectory):
            depths[(step.leg, step.region)].append(step.depth)
    lines = [
        f"{total} flights; steps off the path by leg and region (steps per flight: over the flights of the "
        "paths with that leg)",
        "",
        "| leg | region off the path | steps per flight | depth, median | depth, 90th percentile | within 0.3 units |",
        "|---|---|---:|---:|---:|---:|",
    ]
    per_flight = {key: len(values) / max(flights_with_leg[key[0]], 1) for key, values in depths.items()}
    rows = sorted(depths.items(), key=lambda item: -per_flight[item[0]])
    for (leg, region), values in rows:
        values = np.asarray(values)
        lines.append(
            f"| {leg[0]} to {leg[1]} | {region} | {per_flight[leg, region]:.1f} | {np.median(values):.2f} | "
            f"{np.percentile(values, 90):.2f} | {np.mean(values < GRAZE):.0%} |"
        )
    if not rows:
        lines.append("| (none) | | 0 | | | |")
    return "\n".join(lines)


def corner_clearance(env, seeds: Iterable[int]) -> np.ndarray:
    """Per env seed, the height of the bottom row's corners into bottom center (:data:`BOTTOM_CORNERS`,
    at the row's top edge) above the terrain under them: shape ``(seeds, 2)``, left then right.
    ``env`` is any env whose unwrapped env is a ``LunarLander``; the terrain depends on the seed alone."""
    clearance = []
    for seed in seeds:
        env.reset(seed=seed)
        lander = env.unwrapped
        clearance.append([REGION_H - terrain_height(lander, x) for x in BOTTOM_CORNERS])
    return np.asarray(clearance)


@dataclass
class RewardSplit:
    """Where one flight's strict-reading reward goes: the steps it paid -1 for, by cause (each step
    counted once, in this order), the tilt's cost, and the one-off terms. ``total`` is the flight's
    ``reward_strict``."""

    off_path: int = 0
    """In a region off the path (:func:`off_path_steps`' steps)."""
    settling: int = 0
    """On the path, both legs on the pad: the landing holding until it counts
    (``pipeline.lander.reward.SETTLE_STEPS``), a lander at rest not closer to the pad's center."""
    touching_down: int = 0
    """On the path, a leg on the ground, not both on the pad."""
    no_progress: int = 0
    """On the path, in the air, not closer to the target (hovering, turning, slowing down)."""
    tilt: float = 0.0
    """The tilt's cost beyond 45 degrees, summed (positive)."""
    legs: float = 0.0
    early_landing: float = 0.0
    crash: float = 0.0

    @property
    def total(self) -> float:
        steps = self.off_path + self.settling + self.touching_down + self.no_progress
        return self.legs + self.early_landing + self.crash - steps - self.tilt

    def charge(self, terms: dict[str, float], region: str, reward_fn) -> None:
        """Add one step's reward ``terms`` (``info["reward_terms"]``), the lander's ``region`` after
        it, and the env's ``reward_fn`` (a ``PaperReward`` that has taken the step)."""
        if terms["progress_strict"] < 0:
            if not reward_fn.progress.on_path(region):
                self.off_path += 1
            elif reward_fn.landed_steps > 0:
                self.settling += 1
            elif any(reward_fn.previous.legs_contact):
                self.touching_down += 1
            else:
                self.no_progress += 1
        self.tilt -= terms["tilt"]
        self.legs += terms["legs"]
        self.early_landing += terms["early_landing"]
        self.crash += terms["crash"]


def fly_reward_split(
    env, policy: Policy, path: Instruction, seed: int | None = None
) -> tuple[EpisodeResult, RewardSplit]:
    """Fly ``policy`` on ``path`` in ``env`` (a guided env, wrapped or not) from ``seed``, with its
    trajectory recorded: the result and the reward's :class:`RewardSplit`."""
    split = RewardSplit()
    reward_fn = env.unwrapped.reward_fn

    def on_step(info: dict) -> None:
        if info["reward_terms"]:  # the reset's info has none
            split.charge(info["reward_terms"], info["region"], reward_fn)

    result = run_episode(env, policy, seed=seed, instruction=path, record_trajectory=True, on_step=on_step)
    return result, split


SPLIT_COLUMNS = ("off_path", "settling", "touching_down", "no_progress", "tilt")


def reward_split_table(flights: Iterable[tuple[Instruction, EpisodeResult, RewardSplit]]) -> str:
    """A Markdown table of where the successful ``(path, result, split)`` flights' strict-reading reward
    went, per flight, for the paths without a diagonal leg and those with one
    (``pipeline.evaluation.evaluate.diagonal_legs``): what a landing pays (the legs), less each cost."""
    groups: dict[bool, list[tuple[EpisodeResult, RewardSplit]]] = {False: [], True: []}
    failed = 0
    for path, result, split in flights:
        if result.success:
            groups[diagonal_legs(path.regions) > 0].append((result, split))
        else:
            failed += 1
    lines = [
        f"Where the strict reading of the paper's reward goes, per successful flight ({failed} failed flights "
        "left out): a landing "
        f"that holds pays {2 * LEG_ON_PAD_REWARD:.0f}; each step without progress costs 1, counted once, "
        "off the path first, then while both legs rest on the pad (the landing holding), then touching down, "
        "then in the air.",
        "",
        "| paths | flights | strict reward | steps | off the path | settling on the pad | touching down "
        "| no progress in the air | tilt | early touchdown |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for diagonal, name in ((False, "no diagonal leg"), (True, "a diagonal leg")):
        group = groups[diagonal]
        if not group:
            continue
        mean = {f.name: np.mean([getattr(split, f.name) for _, split in group]) for f in fields(RewardSplit)}
        reward = np.mean([result.reward_strict for result, _ in group])
        steps = np.mean([result.steps for result, _ in group])
        costs = " | ".join(f"{mean[column]:.1f}" for column in SPLIT_COLUMNS)
        lines.append(
            f"| {name} | {len(group)} | {reward:.1f} | {steps:.0f} | {costs} | {abs(mean['early_landing']):.1f} |"
        )
    if not any(groups.values()):
        lines.append("| (no successful flight) | 0 | | | | | | | | |")
    return "\n".join(lines)
