"""Where a flight leaves its path: the steps the paper's reward charges for a region off the path,
by leg and region, and how deep into that region they go.

The paper's reward pays -1 for every step in a region that is neither the last reached waypoint's
nor the target's (``pipeline.reward.PathProgress.on_path``). Counted per episode, those steps say
how much of the reward a flight loses (the results page, *Where the paper's reward goes*); this
module says where: on which leg, in which region, and whether the flight grazed the region (a
corner cut a few tenths of a unit wide) or crossed deep into it. ``guided-lander off-path`` prints
the table for a trained agent.

A leg from middle left or right to bottom center keeps to its path only through the corner the two
regions share, at the bottom row's top edge, and the terrain there is generated anew each episode:
:func:`corner_clearance` says how far above it that corner is.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.lexicon import Instruction
from pipeline.regions import REGION_H, REGION_W, region_bounds, region_of
from pipeline.reward import PathProgress

GRAZE = 0.3  # world units (4.5 px): a step this close to the path's regions only grazes the region off it
BOTTOM_CORNERS = (REGION_W, 2 * REGION_W)  # x of the corners into bottom center from middle left and right


@dataclass(frozen=True)
class OffPathStep:
    """One step the paper's reward charges for being off the path."""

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
    """The steps of a flight on ``path`` off its path, from the lander's positions (``trajectory[0]``
    the reset's, then one a step, as ``run_episode`` records them), judged as the paper's reward
    judges them: after the step's region has counted as a waypoint reached."""
    progress = PathProgress(path)
    steps = []
    for x, y in trajectory[1:]:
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


def terrain_height(lander, x: float) -> float:
    """Height of the terrain under world ``x`` in a reset ``LunarLander`` (its ``sky_polys``, the
    polygons drawn above the ground, start at the ground line)."""
    for (x1, y1), (x2, y2), _, _ in lander.sky_polys:
        if x1 <= x <= x2:
            return y1 + (y2 - y1) * (x - x1) / (x2 - x1)
    raise ValueError(f"x = {x} is outside the terrain")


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
