"""The 3x3 grid of regions over Lunar Lander's screen (paper Figure 1).

Coordinates are Box2D world units, as in ``gymnasium.envs.box2d.lunar_lander``: x grows to the
right from 0 to :data:`WORLD_W`, y grows upwards from 0 to :data:`WORLD_H`. Rows split the height
in thirds (top, middle, bottom), columns the width (left, center, right). A point on a boundary
belongs to the region below / to the right of it; points outside the screen belong to the nearest
region (the environment ends the episode when the lander leaves the screen).
"""

from __future__ import annotations

from gymnasium.envs.box2d.lunar_lander import LEG_DOWN, SCALE, VIEWPORT_H, VIEWPORT_W

WORLD_W = VIEWPORT_W / SCALE  # 20.0
WORLD_H = VIEWPORT_H / SCALE  # 13.33
ROWS = ("top", "middle", "bottom")
COLUMNS = ("left", "center", "right")
REGIONS = tuple(f"{row} {column}" for row in ROWS for column in COLUMNS)
START_REGION = "top center"  # where LunarLander drops the lander
GOAL_REGION = "bottom center"  # where the landing pad is
BOTTOM_SIDES = ("bottom left", "bottom right")  # low, beside the pad: no path of the paper visits them
REGION_W = WORLD_W / len(COLUMNS)
REGION_H = WORLD_H / len(ROWS)

# The landing pad, fixed in LunarLander: centered, at a quarter of the screen height.
PAD_X = WORLD_W / 2
PAD_Y = WORLD_H / 4
# Height of the lander's body center when it rests on the pad (where LunarLander's y sensor is 0).
LANDED_Y = PAD_Y + LEG_DOWN / SCALE

_INDEX = {name: i for i, name in enumerate(REGIONS)}


def region_index(region: str) -> int:
    """Index of ``region`` in :data:`REGIONS` (row-major, top left first)."""
    try:
        return _INDEX[region]
    except KeyError:
        raise ValueError(f"unknown region {region!r}; valid regions: {', '.join(REGIONS)}") from None


def region_of(x: float, y: float) -> str:
    """The region that contains the world point ``(x, y)``."""
    # Written out rather than with min/max: this runs on every env step.
    column = 0 if x < REGION_W else (1 if x < 2 * REGION_W else 2)
    row = 0 if y > 2 * REGION_H else (1 if y > REGION_H else 2)
    return REGIONS[row * 3 + column]


def grid_position(region: str) -> tuple[int, int]:
    """(row, column) of ``region`` in the 3x3 grid, top left (0, 0)."""
    return divmod(region_index(region), len(COLUMNS))


def region_center(region: str) -> tuple[float, float]:
    """The world point at the center of ``region``."""
    row, column = grid_position(region)
    return ((column + 0.5) * REGION_W, WORLD_H - (row + 0.5) * REGION_H)


def region_bounds(region: str) -> tuple[float, float, float, float]:
    """``(x_min, x_max, y_min, y_max)`` of ``region`` in world units."""
    row, column = grid_position(region)
    y_max = WORLD_H - row * REGION_H
    return (column * REGION_W, (column + 1) * REGION_W, y_max - REGION_H, y_max)


def distance_to_border(x: float, y: float) -> float:
    """World distance from ``(x, y)`` to the nearest border between two regions."""
    return min(
        min(abs(x - k * REGION_W) for k in range(1, len(COLUMNS))),
        min(abs(y - k * REGION_H) for k in range(1, len(ROWS))),
    )
