import numpy as np
import pytest

from pipeline.grid.regions import REGIONS, grid_position
from pipeline.grid.routes import (
    RouteGenerator,
    draw_routes,
    flies_upward,
    is_demanding,
    neighbours,
    random_route,
    revisits,
    route_problem,
)


def test_neighbours_are_the_eight_around_a_region():
    assert set(neighbours("middle center")) == set(REGIONS) - {"middle center"}
    assert set(neighbours("top left")) == {"top center", "middle left", "middle center"}


def test_random_routes_are_valid_and_keep_to_the_given_regions():
    rng = np.random.default_rng(0)
    allowed = [r for r in REGIONS if r != "bottom left"]
    routes = [random_route(rng, regions=allowed) for _ in range(500)]
    assert all(route_problem(r) is None for r in routes)
    assert not any("bottom left" in r for r in routes)
    assert {len(r) for r in routes} == set(range(4, 9)) | {3}
    assert not any("bottom center" in r[:-1] for r in routes)  # the pad only at the end


def test_route_classes():
    assert route_problem(("top center", "middle left", "bottom center")) is None
    assert route_problem(("top center", "bottom center")) is not None  # too short
    assert (
        route_problem(("top center", "top left", "top right", "middle center", "bottom center")) is not None
    )  # a jump
    assert flies_upward(("top center", "middle left", "top left", "middle center", "bottom center"))
    assert revisits(("top center", "top right", "top center", "middle center", "bottom center"))
    assert not is_demanding(("top center", "top right", "middle right", "bottom center"))


def test_drawn_routes_are_distinct_new_and_half_demanding():
    excluded = [("top center", "middle center", "bottom center")]
    routes = draw_routes(40, seed=3, excluded=excluded)
    assert len(set(routes)) == 40 and excluded[0] not in routes
    assert sum(map(is_demanding, routes)) >= 20
    assert draw_routes(40, seed=3, excluded=excluded) == routes
    with pytest.raises(ValueError, match="could not draw"):
        draw_routes(10, seed=0, regions=["top center", "middle center", "bottom center"])


def test_the_generated_curriculum_never_draws_an_evaluation_route():
    from pipeline.config.params import GenerateParams, HoldoutParams
    from pipeline.evaluation.plan import curriculum_suites, evaluation_routes, route_generator
    from pipeline.language.suites import HOLDOUT, suite_names

    holdout = HoldoutParams(paths=50, episodes=4, seed=2024)
    excluded = evaluation_routes(holdout)
    suites = curriculum_suites(["en", "te", "ta", "ml"], suite_names(), holdout=holdout)
    flown = {entry.path.regions for entries in suites.values() for entry in entries}
    assert flown <= excluded and len(suites[HOLDOUT]) == 50
    generator = route_generator(GenerateParams(min_waypoints=3, max_waypoints=8), holdout)
    rng = np.random.default_rng(0)
    drawn = {generator.draw(rng) for _ in range(3000)}
    assert not drawn & excluded
    assert all(route_problem(route) is None and 3 <= len(route) <= 8 for route in drawn)
    assert {region for route in drawn for region in route} == set(REGIONS)  # bottom left and right too
    assert any(route[1:-1].count("top center") for route in drawn)  # top center is a target after the start


def test_a_generator_with_every_route_excluded_says_so():
    rng = np.random.default_rng(0)
    only = ("top center", "middle center", "bottom center")
    generator = RouteGenerator(excluded=frozenset({only}), regions=only, min_waypoints=3, max_waypoints=3)
    with pytest.raises(ValueError, match="every route the generator can draw is excluded"):
        generator.draw(rng)


def test_a_weight_on_the_bottom_sides_sends_more_routes_through_them():
    from pipeline.grid.regions import BOTTOM_SIDES

    def share_through_sides(weight: float) -> float:
        rng = np.random.default_rng(0)
        routes = [random_route(rng, bottom_sides_weight=weight) for _ in range(2000)]
        assert all(route_problem(route) is None for route in routes)
        return np.mean([any(region in BOTTOM_SIDES for region in route) for route in routes])

    uniform, weighted, shunned = share_through_sides(1.0), share_through_sides(3.0), share_through_sides(0.1)
    assert shunned < uniform - 0.2 and weighted > uniform + 0.15
    # weight 1 is the uniform walk, draw for draw: one integer a step
    rng, again = np.random.default_rng(5), np.random.default_rng(5)
    route = random_route(rng, bottom_sides_weight=1.0)
    length = int(again.integers(3, 9))
    walk = ["top center"]
    for position in range(1, length - 1):
        options = [
            r
            for r in neighbours(walk[-1])
            if r != "bottom center"
            and max(abs(a - b) for a, b in zip(grid_position(r), (2, 1), strict=True)) <= length - 1 - position
        ]
        walk.append(options[int(again.integers(len(options)))])
    assert route == (*walk, "bottom center")
