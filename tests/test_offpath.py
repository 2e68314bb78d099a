"""Where flights leave their path (pipeline/evaluation/offpath.py) and the `off-path` command."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import ROOT

from pipeline.cli import main
from pipeline.evaluation.offpath import GRAZE, distance_to_region, off_path_steps, off_path_table
from pipeline.grid.regions import REGION_H, REGION_W, region_center
from pipeline.language.lexicon import default_lexicon

ROUTE = ["top center", "middle left", "bottom center"]


def straight(a: tuple[float, float], b: tuple[float, float], steps: int) -> list[tuple[float, float]]:
    """``steps`` positions from just after ``a`` to ``b``, evenly spaced."""
    return [tuple(p) for p in np.linspace(a, b, steps + 1)[1:]]


def test_distance_to_a_region_is_zero_inside_and_euclidean_outside():
    x, y = region_center("middle center")
    assert distance_to_region(x, y, "middle center") == 0
    assert distance_to_region(REGION_W - 0.5, y, "middle center") == pytest.approx(0.5)
    # below and left of middle center's lower left corner: the distance to the corner
    assert distance_to_region(REGION_W - 0.3, REGION_H - 0.4, "middle center") == pytest.approx(0.5)


def test_a_flight_through_a_third_region_is_charged_there_with_its_depth():
    path = default_lexicon().make_path(ROUTE, "en")
    start, left = region_center("top center"), region_center("middle left")
    # to middle left through its corner with top center (one step across it), then one unit deep
    # through middle center
    above, below = (REGION_W + 0.1, 2 * REGION_H + 0.1), (REGION_W - 0.1, 2 * REGION_H - 0.1)
    inside = (REGION_W + 1.0, 1.5 * REGION_H)
    trajectory = [start, *straight(start, above, 10), *straight(below, left, 10), *straight(left, inside, 10)]
    trajectory += straight(inside, (REGION_W + 1.0, 0.9 * REGION_H), 10)  # straight down into bottom center
    steps = off_path_steps(path, trajectory)
    assert steps, "the cut through middle center is off the path"
    assert {step.region for step in steps} == {"middle center"}
    assert {step.leg for step in steps} == {("middle left", "bottom center")}
    assert max(step.depth for step in steps) == pytest.approx(1.0, abs=0.11)


def test_a_flight_that_keeps_to_its_regions_has_no_step_off_the_path():
    path = default_lexicon().make_path(["top center", "middle center", "bottom center"], "te")
    points = [region_center(region) for region in path.regions]
    trajectory = [points[0], *straight(points[0], points[1], 20), *straight(points[1], points[2], 20)]
    assert off_path_steps(path, trajectory) == []
    assert "(none)" in off_path_table([(path, trajectory)])


def test_the_table_counts_steps_per_flight_of_the_paths_with_the_leg():
    lexicon = default_lexicon()
    cut = lexicon.make_path(ROUTE, "en")
    start, left, pad = region_center("top center"), region_center("middle left"), region_center("bottom center")
    near_border = (REGION_W + GRAZE / 2, 1.2 * REGION_H)  # in middle center, grazing middle left
    grazing = [start, *straight(start, left, 30), *straight(left, near_border, 30), *straight(near_border, pad, 5)]
    other = lexicon.make_path(["top center", "middle center", "bottom center"], "en")
    straight_down = [start, *straight(start, region_center("middle center"), 20), *straight((10, 7), pad, 20)]
    leg = ("middle left", "bottom center")
    off = [step for step in off_path_steps(cut, grazing) if step.leg == leg and step.region == "middle center"]
    table = off_path_table([(cut, grazing), (cut, grazing), (other, straight_down)])
    assert table.startswith("3 flights")
    row = next(line for line in table.splitlines() if line.startswith("| middle left to bottom center | middle center"))
    cells = [cell.strip() for cell in row.split("|")]
    assert off and float(cells[3]) == pytest.approx(len(off), abs=0.05)  # per flight of the two with the leg
    assert cells[6] == "100%"  # all of them grazing


def test_off_path_names_the_valid_suites_and_curricula(project_folder, capsys):
    assert main(["off-path", "--curriculum", "telugu", "--suite", "unseen_multi"]) == 2
    err = capsys.readouterr().err
    assert "unknown suite 'unseen_multi' for telugu; its suites: seen, unseen_telugu, holdout" in err
    assert main(["off-path", "--curriculum", "kannada"]) == 2
    assert "curricula (params.yaml): telugu, multi, generated" in capsys.readouterr().err


def test_off_path_without_an_agent_names_the_stage(project_folder, capsys):
    assert main(["off-path", "--curriculum", "multi"]) == 2
    assert "dvc repro train_agent" in capsys.readouterr().err


def test_off_path_flies_the_shipped_agent(project_folder, capsys):
    shutil.copytree(ROOT / "models/shipped", project_folder / "models/shipped")
    assert main(["off-path", "--curriculum", "telugu", "--episodes", "1"]) == 0
    out = capsys.readouterr().out
    assert "9 flights" in out and "| leg | region off the path |" in out
    assert "| paths | flights | strict reward | steps | off the path | settling on the pad |" in out


def test_corner_clearance_is_the_corners_height_above_the_terrain():
    import gymnasium as gym

    from pipeline.evaluation.offpath import BOTTOM_CORNERS, corner_clearance
    from pipeline.grid.regions import PAD_X
    from pipeline.lander.terrain import terrain_height

    env = gym.make("GuidedLunarLander-v0")
    clearance = corner_clearance(env, [3, 4])
    assert clearance.shape == (2, 2)
    env.reset(seed=4)
    lander = env.unwrapped
    # the pad is flat: its chunks at helipad_y, smoothed with LunarLander's weights of 0.33
    assert terrain_height(lander, PAD_X) == pytest.approx(0.99 * lander.helipad_y)
    assert clearance[1, 1] == pytest.approx(REGION_H - terrain_height(lander, BOTTOM_CORNERS[1]))
    assert not np.array_equal(clearance[0], clearance[1])  # the terrain is the seed's
    with pytest.raises(ValueError, match="outside the terrain"):
        terrain_height(lander, -1.0)
    env.close()


@pytest.fixture
def plain_env():
    import gymnasium as gym

    env = gym.make("GuidedLunarLander-v0")
    yield env
    env.close()


def test_the_reward_split_accounts_for_a_landing_and_its_settle(plain_env):
    from pipeline.evaluation.offpath import fly_reward_split
    from pipeline.lander.pilot import ScriptedPilot
    from pipeline.lander.reward import SETTLE_STEPS

    path = default_lexicon().make_path(ROUTE, "te")
    result, split = fly_reward_split(plain_env, ScriptedPilot().policy(plain_env), path, seed=3)
    assert result.success
    assert split.total == pytest.approx(result.reward_strict)
    assert split.legs == 200 and split.crash == 0
    # the landing holds SETTLE_STEPS steps on the pad; at rest, most of them are not closer to its center
    assert 0 < split.settling <= SETTLE_STEPS
    assert split.off_path == len(off_path_steps(path, result.trajectory))


def test_the_reward_split_of_a_crash_is_its_reward(plain_env):
    from pipeline.evaluation.offpath import fly_reward_split

    path = default_lexicon().make_path(ROUTE, "en")
    result, split = fly_reward_split(plain_env, lambda _: np.zeros(2, dtype=np.float32), path, seed=0)  # engines off
    assert not result.success and split.crash == -100
    assert split.total == pytest.approx(result.reward_strict)
    assert split.legs == 0 and split.settling == 0


def test_the_split_table_averages_the_successful_flights_of_each_kind_of_path():
    from pipeline.evaluation.offpath import RewardSplit, reward_split_table
    from pipeline.lander.episodes import EpisodeResult

    lexicon = default_lexicon()
    diagonal, straight_down = (
        lexicon.make_path(ROUTE, "en"),
        lexicon.make_path(["top center", "middle center", "bottom center"], "en"),
    )

    def flight(path, success, off_path, settling, steps=300):
        split = RewardSplit(off_path=off_path, settling=settling, legs=200.0 if success else 0.0)
        result = EpisodeResult(path.instruction, 0, 0.0, steps, success, 3, 3, success, False, split.total)
        return path, result, split

    flights = [
        flight(diagonal, True, 60, 20),
        flight(diagonal, True, 40, 10),
        flight(diagonal, False, 500, 0),
        flight(straight_down, True, 0, 16),
    ]
    table = reward_split_table(flights)
    assert "(1 failed flights left out)" in table
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]] for line in table.splitlines()[4:]}
    assert rows["a diagonal leg"][:5] == ["2", "135.0", "300", "50.0", "15.0"]
    assert rows["no diagonal leg"][:5] == ["1", "184.0", "300", "0.0", "16.0"]
    assert "no successful flight" in reward_split_table(flights[2:3])
