"""Valid routes over the 3x3 grid, and drawing new ones (the ``holdout`` evaluation suite).

A *route* is a sequence of region names; a path is a route written in words (``pipeline.language.lexicon``).
A route is valid here when it starts at top center (where the lander starts), ends at bottom
center (the pad), never names one region twice in a row, and steps only between neighbouring
regions (the 8 around a region, diagonals included). Every path of the paper keeps to
neighbours; a jump such as top left -> top right would have to cross top center, so no flight
could keep to it (see faithful success, ``pipeline.evaluation.evaluate``).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.grid.regions import BOTTOM_SIDES, GOAL_REGION, REGIONS, START_REGION, grid_position

Route = tuple[str, ...]

# The paper's paths have 3 to 7 waypoints. 8 is the longest this project draws and checks: the
# scripted pilot flies its 8-waypoint holdout routes within the 1,000-step limit (docs/design.md).
MIN_WAYPOINTS, MAX_WAYPOINTS = 3, 8


def neighbours(region: str) -> tuple[str, ...]:
    """The regions that share a side or a corner with ``region``."""
    row, column = grid_position(region)
    return tuple(
        other
        for other in REGIONS
        if other != region and max(abs(a - b) for a, b in zip(grid_position(other), (row, column), strict=True)) == 1
    )


def route_problem(route: Sequence[str]) -> str | None:
    """What makes ``route`` invalid (the rule it breaks, in words), or None for a valid route: the
    one rule for instructions, the env and the route generator (module docstring)."""
    if not MIN_WAYPOINTS <= len(route) <= MAX_WAYPOINTS:
        return (
            f"a path has {MIN_WAYPOINTS} to {MAX_WAYPOINTS} waypoints, the start and the landing included "
            f"(the longest that a flight of at most 1,000 steps is checked to fly), not {len(route)}"
        )
    if route[0] != START_REGION:
        return f"a path starts at {START_REGION!r}, where the lander starts, not {route[0]!r}"
    if route[-1] != GOAL_REGION:
        return f"a path ends at {GOAL_REGION!r}, the landing pad, not {route[-1]!r}"
    for position, (a, b) in enumerate(zip(route, route[1:], strict=False), start=2):
        if b not in neighbours(a):
            return (
                f"waypoint {position - 1} ({a!r}) to waypoint {position} ({b!r}): each waypoint must be a "
                f"neighbouring region of the one before (sharing a side or a corner), so that a flight can keep "
                f"to the path; from {a!r}: {', '.join(neighbours(a))}"
            )
    return None


def flies_upward(route: Sequence[str]) -> bool:
    """Some leg goes to a higher row (for example middle left -> top left)."""
    rows = [grid_position(r)[0] for r in route]
    return any(b < a for a, b in zip(rows, rows[1:], strict=False))


def revisits(route: Sequence[str]) -> bool:
    """Some region is named twice (not in a row: that is invalid)."""
    return len(set(route)) < len(route)


def is_demanding(route: Sequence[str]) -> bool:
    """Asks for what the paper's nine training routes never do: fly upward or come back."""
    return flies_upward(route) or revisits(route)


def random_route(
    rng: np.random.Generator,
    min_waypoints: int = MIN_WAYPOINTS,
    max_waypoints: int = MAX_WAYPOINTS,
    regions: Sequence[str] = REGIONS,
    bottom_sides_weight: float = 1.0,
) -> Route:
    """A valid route of ``min_waypoints`` to ``max_waypoints`` waypoints (the count drawn uniformly),
    through ``regions`` only: a random walk over neighbours that can still reach bottom center in
    the waypoints left. Bottom center is only ever the final waypoint (the pad is there). Each step
    picks among its options uniformly, bottom left and bottom right weighted ``bottom_sides_weight``
    against 1 for the others (1: uniform; the draws as before, number for number)."""
    if not MIN_WAYPOINTS <= min_waypoints <= max_waypoints <= MAX_WAYPOINTS:
        raise ValueError(f"waypoints must satisfy {MIN_WAYPOINTS} <= min <= max <= {MAX_WAYPOINTS}")
    allowed = set(regions) - {GOAL_REGION}
    length = int(rng.integers(min_waypoints, max_waypoints + 1))
    route = [START_REGION]
    for position in range(1, length - 1):
        left = length - 1 - position  # legs after this waypoint, the last one onto bottom center
        options = [r for r in neighbours(route[-1]) if r in allowed and _legs_to_goal(r) <= left]
        if not options:  # only with few regions allowed
            raise ValueError(f"no valid route of {length} waypoints through {', '.join(regions)}")
        if bottom_sides_weight == 1.0:
            route.append(options[int(rng.integers(len(options)))])
        else:
            weights = np.array([bottom_sides_weight if r in BOTTOM_SIDES else 1.0 for r in options])
            route.append(options[int(rng.choice(len(options), p=weights / weights.sum()))])
    route.append(GOAL_REGION)
    return tuple(route)


def _legs_to_goal(region: str) -> int:
    row, column = grid_position(region)
    goal_row, goal_column = grid_position(GOAL_REGION)
    return max(abs(row - goal_row), abs(column - goal_column))


def draw_routes(
    count: int, seed: int, excluded: Iterable[Sequence[str]] = (), regions: Sequence[str] = REGIONS
) -> list[Route]:
    """``count`` distinct valid routes through ``regions``, none in ``excluded``, at least half of
    them demanding (:func:`is_demanding`), drawn with their own ``seed``."""
    rng = np.random.default_rng(seed)
    excluded = {tuple(r) for r in excluded}
    chosen: list[Route] = []
    plain = 0  # routes that are not demanding: at most half
    for _ in range(1000 * count):
        if len(chosen) == count:
            return chosen
        try:
            route = random_route(rng, regions=regions)
        except ValueError:
            continue
        if route in excluded or route in chosen:
            continue
        if not is_demanding(route):
            if plain >= count // 2:
                continue
            plain += 1
        chosen.append(route)
    raise ValueError(f"could not draw {count} distinct new routes (there are not that many)")


@dataclass(frozen=True)
class RouteGenerator:
    """A fresh valid route for each training episode (the ``generated`` curriculum), through
    ``regions`` only and never one of ``excluded`` (the evaluation suites' routes)."""

    excluded: frozenset[Route]
    regions: tuple[str, ...] = REGIONS
    min_waypoints: int = MIN_WAYPOINTS
    max_waypoints: int = MAX_WAYPOINTS
    bottom_sides_weight: float = 1.0

    def draw(self, rng: np.random.Generator) -> Route:
        for _ in range(10_000):
            route = random_route(rng, self.min_waypoints, self.max_waypoints, self.regions, self.bottom_sides_weight)
            if route not in self.excluded:
                return route
        raise ValueError("every route the generator can draw is excluded")
