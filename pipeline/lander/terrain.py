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


def room_table(env, seeds: Iterable[int]) -> str:
    """A Markdown table of the air each bottom region leaves over the maps of ``seeds``: the least
    free height (its minimum, 5th percentile and median over maps) and the share above the ground."""
    rooms = {region: [] for region in BOTTOM_REGIONS}
    maps = 0
    for seed in seeds:
        env.reset(seed=seed)
        maps += 1
        for region in BOTTOM_REGIONS:
            rooms[region].append(region_room(env.unwrapped, region))
    lines = [
        f"Over {maps} maps (env seeds). Free height: the region's top edge less the terrain under it, "
        "in world units (a landed lander's center is 0.6 above the ground).",
        "",
        "| region | least free height: min | 5th percentile | median | share above ground: min | median |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for region, values in rooms.items():
        least, share = np.asarray(values).T
        lines.append(
            f"| {region} | {least.min():.2f} | {np.percentile(least, 5):.2f} | {np.median(least):.2f} | "
            f"{share.min():.0%} | {np.median(share):.0%} |"
        )
    return "\n".join(lines)
