"""Each reward rule on constructed situations (no physics)."""

import math

import pytest

from pipeline.grid.regions import LANDED_Y, PAD_X, region_center
from pipeline.lander.reward import (
    AWAY_TOLERANCE,
    CRASH_PENALTY,
    EARLY_LANDING_PENALTY,
    LEG_ON_PAD_REWARD,
    SETTLE_STEPS,
    LanderState,
    PaperReward,
    PathProgress,
    on_leg,
)
from pipeline.language.lexicon import parse_instruction

PATH = parse_instruction("top center, top right, middle right, bottom center")
START = region_center("top center")
BOTH = (True, True)


def make_reward(start=START, path=PATH) -> PaperReward:
    reward = PaperReward()
    reward.reset(path, LanderState(x=start[0], y=start[1], angle=0.0))
    return reward


def at(x, y, **kw) -> LanderState:
    return LanderState(x=x, y=y, angle=kw.pop("angle", 0.0), **kw)


def test_moving_closer_to_the_target_costs_nothing():
    reward = make_reward()
    outcome = reward.step(at(START[0] + 0.1, START[1]))  # towards top right
    assert outcome.terms.progress == 0.0
    assert outcome.terms.total() == outcome.terms.total("strict") == 0.0


def test_moving_away_costs_one():
    reward = make_reward()
    assert reward.step(at(START[0] - 0.1, START[1])).terms.progress == -1.0


def test_standing_still_costs_nothing_in_the_paper_reading_and_one_in_the_strict():
    reward = make_reward()
    terms = reward.step(at(*START)).terms
    assert (terms.progress, terms.progress_strict) == (0.0, -1.0)
    assert (terms.total("paper"), terms.total("strict")) == (0.0, -1.0)


def test_the_paper_reading_tolerates_a_drift_below_the_tolerance_only():
    reward = make_reward()
    drift = reward.step(at(START[0] - 0.5 * AWAY_TOLERANCE, START[1])).terms
    assert (drift.progress, drift.progress_strict) == (0.0, -1.0)
    away = reward.step(at(START[0] - 0.5 * AWAY_TOLERANCE - 2 * AWAY_TOLERANCE, START[1])).terms
    assert away.progress == -1.0


def test_a_diagonal_legs_corner_region_is_on_the_path_in_the_paper_reading_only():
    path = parse_instruction("top center, middle right, bottom center")  # top center -> middle right: diagonal
    reward = make_reward(start=(13.0, 9.5), path=path)
    terms = reward.step(at(13.5, 9.3)).terms  # top right, a corner region of the leg, closer to middle right
    assert reward.progress.target.region == "middle right"
    assert (terms.progress, terms.progress_strict) == (0.0, -1.0)
    assert on_leg("top right", "top center", "middle right") and not on_leg("top left", "top center", "middle right")
    terms = reward.step(at(10.0, 9.0)).terms  # back into top center, the leg's start, but away from the target
    assert terms.progress == -1.0


def test_a_soft_landing_scores_200_in_the_paper_reading_less_the_settle_in_the_strict():
    reward = ready_to_land_reward()
    outcomes = touchdown(reward, SETTLE_STEPS)
    assert outcomes[-1].success
    assert sum(o.terms.total("paper") for o in outcomes) == 2 * LEG_ON_PAD_REWARD
    # the first step drops onto the pad (closer); every later one rests there
    assert sum(o.terms.total("strict") for o in outcomes) == 2 * LEG_ON_PAD_REWARD - (SETTLE_STEPS - 1)


def test_an_unknown_reading_names_the_readings():
    with pytest.raises(ValueError, match="paper, strict"):
        PaperReward("loose")


def test_deviating_into_an_off_path_region_costs_one_even_when_closer():
    # From top center the target is top right; middle center is off the path but can be closer.
    reward = make_reward(start=(12.5, 9.2))  # top center, near its lower right corner
    outcome = reward.step(at(13.2, 8.8))  # middle center, and closer to top right's center
    assert outcome.terms.progress == -1.0


def test_progress_is_at_most_minus_one_per_step():
    reward = make_reward(start=(12.5, 9.2))
    assert reward.step(at(12.0, 8.5)).terms.progress == -1.0  # away and off the path


@pytest.mark.parametrize(
    ("degrees", "penalty"), [(0, 0.0), (45, 0.0), (90, -1.0), (180, -3.0), (-90, -1.0), (360 + 90, -1.0)]
)
def test_tilt_penalty_grows_beyond_45_degrees(degrees, penalty):
    reward = make_reward()
    outcome = reward.step(at(START[0] + 0.1, START[1], angle=math.radians(degrees)))
    assert outcome.terms.tilt == pytest.approx(penalty)


def test_waypoint_progress_in_order():
    progress = PathProgress(PATH)
    assert (progress.reached, progress.target.region) == (1, "top right")
    assert not progress.update("middle right")  # not yet: top right first
    assert progress.update("top right")
    assert progress.target.region == "middle right"
    assert progress.update("middle right")
    assert progress.ready_to_land and not progress.complete
    assert progress.target_point() == (PAD_X, LANDED_Y)
    assert progress.update("bottom center")
    assert progress.complete and progress.completion == 1.0
    assert not progress.update("bottom center")
    assert progress.target.region == "bottom center"


def test_reward_reports_the_reached_waypoint():
    reward = make_reward(start=(13.0, 11.0))
    outcome = reward.step(at(13.5, 11.0))
    assert outcome.reached_waypoint
    assert reward.progress.target.region == "middle right"
    assert outcome.terms.progress == 0.0  # closer to top right, the target this step flew to


def ready_to_land_reward() -> PaperReward:
    """A reward whose path is done but for the landing, with the lander just above the pad."""
    reward = make_reward(path=parse_instruction("top center, middle center, bottom center"))
    reward.progress.update("middle center")
    reward.previous = at(PAD_X, LANDED_Y + 1.0)
    return reward


def touchdown(reward: PaperReward, steps: int) -> list:
    outcomes = []
    for _ in range(steps):
        outcomes.append(reward.step(at(PAD_X, LANDED_Y, legs_contact=BOTH, legs_on_pad=BOTH)))
    return outcomes


def test_first_leg_contact_on_the_pad_pays_nothing_until_the_landing_holds():
    reward = ready_to_land_reward()
    outcomes = touchdown(reward, SETTLE_STEPS)
    assert all(o.terms.legs == 0 for o in outcomes[:-1])
    assert not any(o.terminated for o in outcomes[:-1])
    assert outcomes[-1].terms.legs == 2 * LEG_ON_PAD_REWARD
    assert outcomes[-1].terminated and outcomes[-1].success


def test_one_leg_off_the_pad_never_settles():
    reward = ready_to_land_reward()
    for _ in range(3 * SETTLE_STEPS):
        outcome = reward.step(at(PAD_X, LANDED_Y, legs_contact=BOTH, legs_on_pad=(True, False)))
        assert not outcome.success and outcome.terms.legs == 0


def test_losing_contact_restarts_the_settle_count():
    reward = ready_to_land_reward()
    touchdown(reward, SETTLE_STEPS - 1)
    reward.step(at(PAD_X, LANDED_Y + 0.2))  # bounce
    outcomes = touchdown(reward, SETTLE_STEPS)
    assert [o.success for o in outcomes].index(True) == SETTLE_STEPS - 1


def test_crash_after_touchdown_scores_below_a_soft_landing():
    soft, crash = ready_to_land_reward(), ready_to_land_reward()
    soft_total = sum(o.terms.total() for o in touchdown(soft, SETTLE_STEPS))
    crash_total = sum(o.terms.total() for o in touchdown(crash, 5))
    last = crash.step(at(PAD_X, LANDED_Y - 0.3, legs_contact=BOTH, legs_on_pad=BOTH, crashed=True))
    crash_total += last.terms.total()
    assert last.terminated and not last.success
    assert last.terms.crash == CRASH_PENALTY and last.terms.legs == 0
    assert crash_total < soft_total
    assert crash_total < 0 < soft_total


def test_touching_ground_before_the_path_is_complete_costs_20_once():
    reward = make_reward()
    first = reward.step(at(START[0] + 0.1, START[1], legs_contact=(True, False)))
    again = reward.step(at(START[0] + 0.2, START[1], legs_contact=BOTH))
    assert first.terms.early_landing == EARLY_LANDING_PENALTY
    assert again.terms.early_landing == 0.0
    assert not first.terminated and not again.terminated


def test_touching_ground_when_ready_to_land_is_no_early_landing():
    reward = ready_to_land_reward()
    assert reward.step(at(PAD_X, LANDED_Y, legs_contact=BOTH, legs_on_pad=BOTH)).terms.early_landing == 0.0


@pytest.mark.parametrize("how", [{"crashed": True}, {"out_of_screen": True}])
def test_crash_and_leaving_the_screen_cost_100_and_end_the_episode(how):
    reward = make_reward()
    outcome = reward.step(at(START[0] + 0.1, START[1], **how))
    assert outcome.terms.crash == CRASH_PENALTY
    assert outcome.terminated and not outcome.success


def test_resting_off_the_pad_ends_without_success():
    reward = make_reward()
    outcome = reward.step(at(3.0, 5.0, legs_contact=BOTH, asleep=True))
    assert outcome.terminated and not outcome.success and outcome.terms.legs == 0


def test_a_start_away_from_the_path_makes_its_waypoint_the_first_target():
    # The lander starts in middle left; the path's first waypoint, top center, is the first target.
    progress = PathProgress(PATH, start=0, origin="middle left")
    assert (progress.reached, progress.target.region, progress.last_region) == (0, "top center", "middle left")
    assert not progress.ready_to_land
    assert progress.update("top center")
    assert (progress.target.region, progress.last_region) == ("top right", "top center")  # the path's own now
    later = PathProgress(PATH, start=3, origin="top left")  # straight to the pad from top left
    assert later.ready_to_land and later.target_point() == (PAD_X, LANDED_Y)
    with pytest.raises(ValueError, match="first target's region"):
        PathProgress(PATH, start=1, origin="top right")
    with pytest.raises(ValueError, match="not a waypoint of .* the first target"):
        PathProgress(PATH, start=4, origin="top left")


def test_flying_up_from_an_away_start_towards_top_center_costs_nothing():
    reward = PaperReward()
    start = region_center("middle left")
    reward.reset(PATH, LanderState(x=start[0], y=start[1], angle=0.0), start=0, origin="middle left")
    assert reward.step(at(start[0] + 0.1, start[1] + 0.1)).terms.progress == 0.0  # up, in its origin
    assert reward.step(at(start[0], start[1])).terms.progress == -1.0  # back down: away from top center
