import pytest

from pipeline.grid.regions import (
    REGION_H,
    REGION_W,
    REGIONS,
    WORLD_H,
    WORLD_W,
    distance_to_border,
    region_bounds,
    region_center,
    region_of,
)


def test_nine_regions_row_major():
    assert REGIONS[:3] == ("top left", "top center", "top right")
    assert REGIONS[-1] == "bottom right"


@pytest.mark.parametrize("region", REGIONS)
def test_region_center_lies_in_its_region(region):
    assert region_of(*region_center(region)) == region
    x_min, x_max, y_min, y_max = region_bounds(region)
    assert x_max - x_min == pytest.approx(REGION_W) and y_max - y_min == pytest.approx(REGION_H)


def test_boundaries_belong_below_and_to_the_right():
    assert region_of(REGION_W, WORLD_H - 0.1) == "top center"
    assert region_of(0.1, 2 * REGION_H) == "middle left"
    assert region_of(0.1, REGION_H) == "bottom left"


def test_points_off_screen_belong_to_the_nearest_region():
    assert region_of(-1.0, WORLD_H + 1.0) == "top left"
    assert region_of(WORLD_W + 1.0, -1.0) == "bottom right"


def test_start_and_pad():
    assert region_of(WORLD_W / 2, WORLD_H) == "top center"  # where LunarLander drops the lander
    assert region_of(WORLD_W / 2, WORLD_H / 4 + 0.6) == "bottom center"  # resting on the pad


def test_distance_to_border():
    assert distance_to_border(REGION_W + 0.2, WORLD_H - 1.0) == pytest.approx(0.2)
    assert distance_to_border(WORLD_W / 2, REGION_H - 0.05) == pytest.approx(0.05)
    center_x, center_y = region_center("middle center")
    assert distance_to_border(center_x, center_y) == pytest.approx(REGION_H / 2)
