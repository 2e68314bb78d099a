"""The terrain of a reset ``GuidedLunarLander``: its height, and the air each bottom region leaves.

LunarLander draws its terrain afresh on every reset (11 points, smoothed, a flat pad in the middle);
``GuidedLunarLander`` scales the points off the pad down (``pipeline.lander.env.SIDE_TERRAIN_TOP``) so that
bottom left and bottom right can be entered and hovered in on every map. :func:`room_table` measures
that over many maps (``guided-lander terrain``; the numbers are in docs/design.md, *Terrain*).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from pipeline.grid.regions import REGIONS, region_bounds

BOTTOM_REGIONS = tuple(r for r in REGIONS if r.startswith("bottom"))
ROOM_SAMPLES = 200  # x positions per region at which the free height is read


def terrain_height(lander, x: float) -> float:
    """Height of the terrain under world ``x`` in a reset ``LunarLander`` (its ``sky_polys``, the
    polygons drawn above the ground, start at the ground line)."""
    for (x1, y1), (x2, y2), _, _ in lander.sky_polys:
        if x1 <= x <= x2:
            return y1 + (y2 - y1) * (x - x1) / (x2 - x1)
    raise ValueError(f"x = {x} is outside the terrain")


def highest_terrain(lander, x_from: float, x_to: float) -> float:
    """The highest terrain point between two x positions (inclusive of the chunks they lie in)."""
    lo, hi = sorted((max(0.0, x_from), min(float(lander.sky_polys[-1][1][0]), x_to)))
    heights = [y for p1, p2, *_ in lander.sky_polys if p2[0] >= lo and p1[0] <= hi for _, y in (p1, p2)]
    return max(heights) if heights else 0.0


def region_room(lander, region: str) -> tuple[float, float]:
    """``(least free height, share of the area above the ground)`` of ``region`` on the lander's
    current map: the free height is the region's top edge less the terrain under it (0 where the
    ground rises above the region)."""
    x_min, x_max, y_min, y_max = region_bounds(region)
    ground = np.array([terrain_height(lander, x) for x in np.linspace(x_min, x_max, ROOM_SAMPLES)])
    free = np.clip(y_max - np.maximum(ground, y_min), 0.0, None)
    return float(free.min()), float(free.mean() / (y_max - y_min))


def _rooms(env, seeds: Iterable[int]) -> dict[str, np.ndarray]:
    """Per bottom region, ``(least free height, share above ground)`` on each map of ``seeds``."""
    rooms = {region: [] for region in BOTTOM_REGIONS}
    for seed in seeds:
        env.reset(seed=seed)
        for region in BOTTOM_REGIONS:
            rooms[region].append(region_room(env.unwrapped, region))
    return {region: np.asarray(values).T for region, values in rooms.items()}


def room_table(env, seeds: Iterable[int], lunar_env=None) -> str:
    """A Markdown table of the air each bottom region leaves over the maps of ``seeds``: the least
    free height (its minimum, 5th percentile and median over maps, in world units) and the share of
    its area above the ground; with ``lunar_env`` (Gymnasium's own LunarLander), the same two medians
    on its terrain beside them, the maps of the same seeds."""
    seeds = list(seeds)
    rooms = _rooms(env, seeds)
    lunar = _rooms(lunar_env, seeds) if lunar_env is not None else None
    header = "| region | least free height: min | 5th percentile | median | share above ground: min | median |"
    rule = "|---|---:|---:|---:|---:|---:|"
    if lunar is not None:
        header += " LunarLander's terrain: least free height, median | share above ground, median |"
        rule += "---:|---:|"
    lines = [header, rule]
    for region, (least, share) in rooms.items():
        row = (
            f"| {region} | {least.min():.2f} | {np.percentile(least, 5):.2f} | {np.median(least):.2f} | "
            f"{share.min():.0%} | {np.median(share):.0%} |"
        )
        if lunar is not None:
            theirs, their_share = lunar[region]
            none_left = " (0 on over 5% of maps)" if np.percentile(theirs, 5) == 0 else ""
            row += f" {np.median(theirs):.2f}{none_left} | {np.median(their_share):.0%} |"
        lines.append(row)
    return "\n".join(lines)
