import math

import gymnasium as gym
import pytest
from stable_baselines3.common.monitor import Monitor

import pipeline  # noqa: F401
from pipeline.evaluation.evaluate import PathKeeping
from pipeline.grid.regions import LANDED_Y, PAD_X, REGION_H, REGION_W, region_center
from pipeline.lander.monitor import monitored_env
from pipeline.lander.pilot import ScriptedPilot
from pipeline.lander.reward import PathProgress, reward_by_reading
from pipeline.lander.shaping import LANDING_BAND, ProgressShaping, Shaping
from pipeline.language.lexicon import default_lexicon
from pipeline.training.envs import make_training_env

LEXICON = default_lexicon()
PATH = LEXICON.parse("top center, top right, middle right, bottom center")


def shaped(env, **shaping):
    return ProgressShaping(env, Shaping(**shaping))


def test_remaining_distance_is_the_path_left_to_fly():
    progress = PathProgress(PATH)
    tr, mr = region_center("top right"), region_center("middle right")
    x, y = region_center("top center")
    expected = math.dist((x, y), tr) + math.dist(tr, mr) + math.dist(mr, (PAD_X, LANDED_Y))
    assert progress.remaining_distance(x, y) == pytest.approx(expected)


def test_reaching_a_waypoint_never_makes_the_path_left_longer():
    progress = PathProgress(PATH)
    for x, y, region in [(15.0, 11.0, "top right"), (15.0, 6.0, "middle right"), (10.0, 2.0, "bottom center")]:
        before = progress.remaining_distance(x, y)
        assert progress.update(region)
        assert progress.remaining_distance(x, y) <= before + 1e-9


def test_on_a_diagonal_leg_the_path_left_may_go_through_the_shared_corner():
    progress = PathProgress(PATH)
    x, y = 12.0, 11.5  # top center, the target top right: a leg along the row
    assert progress.shared_corner() is None
    assert progress.remaining_distance(x, y, through_corner=1.0) == progress.remaining_distance(x, y)
    progress.update("top right")
    progress.update("middle right")  # the target now bottom center (the pad): row and column change
    corner = (2 * REGION_W, REGION_H)
    assert progress.shared_corner() == pytest.approx(corner)
    x, y = 16.0, 6.0
    straight = math.dist((x, y), (PAD_X, LANDED_Y))
    through = math.dist((x, y), corner) + math.dist(corner, (PAD_X, LANDED_Y))
    assert progress.remaining_distance(x, y) == pytest.approx(straight)
    assert progress.remaining_distance(x, y, through_corner=1.0) == pytest.approx(through)
    quarter = straight + 0.25 * (through - straight)
    assert progress.remaining_distance(x, y, through_corner=0.25) == pytest.approx(quarter)


def test_through_the_corners_reaching_a_waypoint_never_makes_the_path_left_longer():
    progress = PathProgress(LEXICON.parse("top center, middle left, bottom center"))  # two diagonal legs
    for x, y, region in [(6.0, 8.0, "middle left"), (7.0, 4.0, "bottom center")]:
        assert progress.shared_corner() is not None
        before = progress.remaining_distance(x, y, through_corner=1.0)
        assert progress.update(region)
        assert progress.remaining_distance(x, y, through_corner=1.0) <= before + 1e-9


def test_corner_shaping_sums_to_minus_phi_s0_and_changes_the_diagonal_legs_terms():
    gamma, flights = 0.99, {}
    for corner in (0.0, 1.0):
        env = shaped(gym.make("GuidedLunarLander-v0"), coef=10.0, gamma=gamma, corner=corner)
        env.reset(seed=0, options={"instruction": PATH})
        x0, y0 = env.unwrapped.lander.position
        phi_start = -10.0 * PathProgress(PATH).remaining_distance(x0, y0, corner)
        assert env.potential() == pytest.approx(phi_start)
        _, shaping, _, info = fly_pilot(env)
        assert info["is_success"]
        assert discounted(shaping, gamma) == pytest.approx(-phi_start, rel=1e-9)
        flights[corner] = shaping
    # The pilot flies the same flight; the terms differ only on the diagonal leg (middle right -> pad).
    assert len(flights[0.0]) == len(flights[1.0]) and flights[0.0] != pytest.approx(flights[1.0])
    for corner in (-0.1, 1.5):
        with pytest.raises(ValueError, match="corner"):
            Shaping(corner=corner)


def fly_pilot(env, seed=0):
    pilot = ScriptedPilot()
    env.reset(seed=seed, options={"instruction": PATH})
    rewards, shaping, paper = [], [], []
    while True:
        _, reward, terminated, truncated, info = env.step(pilot.act(env.unwrapped))
        rewards.append(reward)
        shaping.append(info["shaping"])
        paper.append(reward_by_reading(info["reward_terms"])["paper"])
        if terminated or truncated:
            return rewards, shaping, paper, info


def discounted(terms, gamma):
    return sum(gamma**t * term for t, term in enumerate(terms))


@pytest.mark.parametrize("gamma", [1.0, 0.99, 0.999])
def test_shaping_sums_to_minus_phi_s0_discounted_as_the_algorithm_discounts(gamma):
    env = shaped(gym.make("GuidedLunarLander-v0"), coef=10.0, gamma=gamma)
    env.reset(seed=0, options={"instruction": PATH})
    x0, y0 = env.unwrapped.lander.position
    phi_start = -10.0 * PathProgress(PATH).remaining_distance(x0, y0)
    assert env.potential() == pytest.approx(phi_start)
    rewards, shaping, paper, info = fly_pilot(env)
    assert info["is_success"]  # terminated: phi = 0 there
    assert rewards == pytest.approx([p + s for p, s in zip(paper, shaping, strict=True)])
    assert discounted(shaping, gamma) == pytest.approx(-phi_start, rel=1e-9)


def test_a_crash_earns_the_same_discounted_shaping_as_the_flown_path():
    # Potential-based: no action changes the episode's discounted shaping, diving included.
    gamma = 0.99
    env = shaped(gym.make("GuidedLunarLander-v0"), coef=10.0, gamma=gamma)
    env.reset(seed=0, options={"instruction": PATH})
    phi_start = env.potential()
    shaping = []
    while True:
        _, _, terminated, truncated, info = env.step([-1.0, 0.0])  # engines off: falls and crashes
        shaping.append(info["shaping"])
        if terminated or truncated:
            break
    assert terminated and not info["is_success"]
    assert shaping[-1] > 0  # the crash step: phi(s) rises to 0
    assert discounted(shaping, gamma) == pytest.approx(-phi_start, rel=1e-9)


def test_a_truncated_episode_keeps_its_last_potential():
    gamma = 0.99
    env = shaped(gym.make("GuidedLunarLander-v0", max_episode_steps=60), coef=10.0, gamma=gamma)
    env.reset(seed=0, options={"instruction": PATH})
    phi_start = env.potential()
    rewards, shaping, paper, info = fly_pilot(env)
    assert len(shaping) == 60 and env.potential() != 0.0  # cut by the time limit, not terminal
    assert discounted(shaping, gamma) == pytest.approx(gamma**60 * env.potential() - phi_start, rel=1e-9)


def test_gamma_must_be_a_discount():
    for gamma in (0.0, 1.5):
        with pytest.raises(ValueError, match="gamma"):
            shaped(gym.make("GuidedLunarLander-v0"), coef=10.0, gamma=gamma)


def test_flying_away_from_the_target_costs():
    env = shaped(gym.make("GuidedLunarLander-v0"), coef=10.0)
    env.reset(seed=0, options={"instruction": "top center, top left, middle left, bottom center"})
    shaping = []
    for _ in range(40):  # right booster only: drift right, away from top left
        _, _, terminated, _, info = env.step([-1.0, 1.0])
        shaping.append(info["shaping"])
        if terminated:
            break
    assert sum(shaping) < 0


def test_the_monitor_records_the_papers_reward_under_shaping(guidance):
    env = monitored_env(["en"], Shaping(coef=10.0))
    assert isinstance(env, ProgressShaping) and isinstance(env.env, Monitor)
    rewards, shaping, paper, info = fly_pilot(env)
    assert info["episode"]["r"] == pytest.approx(sum(paper), abs=1e-4)
    assert sum(rewards) != pytest.approx(sum(paper))
    venv = make_training_env(["en"], 1, guidance, seed=0, shaping=Shaping())
    assert not isinstance(venv.venv.envs[0].env, ProgressShaping)  # 0: the paper's reward


def test_negative_coefficients_are_refused():
    with pytest.raises(ValueError, match="coef"):
        shaped(gym.make("GuidedLunarLander-v0"), coef=-1.0)


def test_landing_term_slopes_the_final_approach_towards_the_pads_center():
    env = shaped(gym.make("GuidedLunarLander-v0"), coef=0.0, landing=20.0)
    env.reset(seed=0, options={"instruction": PATH})
    lander = env.unwrapped

    def potential_at(x, y):
        lander.lander.position = (x, y)
        return env.potential()

    assert potential_at(PAD_X + 2.0, LANDED_Y) == 0.0  # the pad is not the target yet
    for region in ("top right", "middle right"):
        assert lander.progress.update(region)
    assert lander.progress.ready_to_land
    assert potential_at(PAD_X, LANDED_Y) == 0.0
    assert potential_at(PAD_X + 2.0, LANDED_Y) == pytest.approx(-40.0)
    assert potential_at(PAD_X - 2.0, LANDED_Y) == pytest.approx(-40.0)
    assert potential_at(PAD_X + 2.0, LANDED_Y + LANDING_BAND / 2) == pytest.approx(-20.0)
    assert potential_at(PAD_X + 2.0, LANDED_Y + LANDING_BAND) == 0.0  # zero higher up: no jump mid-path


def test_landing_term_telescopes_over_an_episode():
    env = shaped(gym.make("GuidedLunarLander-v0"), coef=10.0, landing=20.0)
    env.reset(seed=0, options={"instruction": PATH})
    first = env.potential()
    rewards, shaping, paper, info = fly_pilot(env)
    assert info["is_success"]
    assert sum(shaping) == pytest.approx(-first, rel=1e-6)  # gamma 1, phi = 0 at the end


def test_shaping_coefficients_must_not_be_negative():
    with pytest.raises(ValueError, match="landing must be >= 0"):
        shaped(gym.make("GuidedLunarLander-v0"), coef=10.0, landing=-1.0)


def test_the_undiscounted_form_keeps_the_potential_at_the_end_and_telescopes():
    # The earlier form, kept for comparison: phi(s') - phi(s), no payback when an episode ends.
    env = shaped(gym.make("GuidedLunarLander-v0"), coef=10.0, gamma=0.99, form="undiscounted")
    env.reset(seed=0, options={"instruction": PATH})
    first = env.potential()
    shaping = []
    while True:
        _, _, terminated, truncated, info = env.step([-1.0, 0.0])  # falls and crashes
        shaping.append(info["shaping"])
        if terminated or truncated:
            break
    assert terminated and sum(shaping) == pytest.approx(env.potential() - first, rel=1e-9)
    assert shaping[-1] < 5  # no payback of the path left to fly
    with pytest.raises(ValueError, match="form must be one of discounted, undiscounted"):
        shaped(gym.make("GuidedLunarLander-v0"), coef=10.0, form="proper")


def test_an_unknown_shaping_form_names_the_valid_ones(default_params_document):
    from pipeline.config.params import ParamsError, parse_params

    document = {**default_params_document, "training": {**default_params_document["training"], "shaping_form": "x"}}
    with pytest.raises(ParamsError, match="'training.shaping_form' is 'x'; valid: discounted, undiscounted"):
        parse_params(document)


def land_on_pad(env):
    """Fly the scripted pilot along PATH until both legs are on the pad."""
    pilot, lander = ScriptedPilot(), env.unwrapped
    for _ in range(1000):
        _, _, terminated, _, _ = env.step(pilot.act(lander))
        assert not terminated
        if sum(lander.legs_on_pad()) == 2:
            return
    raise AssertionError("the pilot did not come down on the pad")


def test_touchdown_term_pays_for_slowing_down_and_for_each_step_the_landing_holds():
    env = shaped(gym.make("GuidedLunarLander-v0"), touchdown=10.0, form="undiscounted")
    env.reset(seed=0, options={"instruction": PATH})
    lander = env.unwrapped
    assert env.potential() == 0.0  # high up, and the pad not yet the target
    land_on_pad(env)
    held, potentials = [], []
    for _ in range(40):
        _, _, terminated, _, info = env.step([-1.0, 0.0])  # engines off: it stays down
        held.append(lander.reward_fn.landed_steps)
        potentials.append(env.potential())
        if terminated:
            break
    assert info["is_success"] and held[-1] == 25  # the landing held: the episode ends
    # Each step down raises the potential (the hold term); at rest it is the legs' and the hold's.
    assert all(b > a for a, b in zip(potentials[-10:], potentials[-9:], strict=False))
    # (the lander may still slide on the pad: its speed costs as below)
    speed = math.hypot(*lander.lander.linearVelocity)
    assert potentials[-1] == pytest.approx(10.0 * (2 * 1.0 + 2.0 - 2.0 * speed), abs=0.5)
    # The same state moving at 3 units a second, or tilted, is worth less: slowing down pays.
    lander.lander.linearVelocity = (0.0, 0.0)
    still = env.potential()
    lander.lander.linearVelocity = (0.0, -3.0)
    assert env.potential() == pytest.approx(still - 10.0 * 2.0 * 3.0, abs=0.1)
    lander.lander.linearVelocity = (0.0, 0.0)
    lander.lander.angle = 0.3
    assert env.potential() < still - 10.0 * 10.0 * 0.29


def test_a_hop_gives_back_what_the_landing_had_held():
    env = shaped(gym.make("GuidedLunarLander-v0"), touchdown=10.0, form="undiscounted")
    env.reset(seed=0, options={"instruction": PATH})
    land_on_pad(env)
    for _ in range(15):
        env.step([-1.0, 0.0])
    held = env.potential()
    shaping = []
    for _ in range(10):  # full throttle: it lifts off and the hold starts again
        _, _, terminated, _, info = env.step([1.0, 0.0])
        shaping.append(info["shaping"])
    assert env.unwrapped.reward_fn.landed_steps == 0 and not terminated
    assert sum(shaping) < -10.0 * 2.0 * 0.5  # at least the 15 steps held (of 25) are given back
    assert env.potential() < held


def test_touchdown_term_telescopes_over_an_episode():
    env = shaped(gym.make("GuidedLunarLander-v0"), coef=10.0, landing=20.0, touchdown=10.0, gamma=0.99)
    env.reset(seed=0, options={"instruction": PATH})
    first = env.potential()
    rewards, shaping, paper, info = fly_pilot(env)
    assert info["is_success"]
    assert discounted(shaping, 0.99) == pytest.approx(-first, rel=1e-9)  # discounted form: phi = 0 at the end


def test_touchdown_coefficient_must_not_be_negative():
    with pytest.raises(ValueError, match="touchdown must be >= 0"):
        Shaping(touchdown=-1.0)


@pytest.mark.parametrize("step_penalty", [0.0, 3.0])
def test_step_penalty_scales_only_the_papers_steps_without_progress(step_penalty):
    """Training only: each step the paper pays -1 for (no progress, off the path) pays -step_penalty;
    the rest of the reward, the shaping term and the Monitor's paper reward are untouched."""
    flights = {}
    for penalty in (1.0, step_penalty):
        env = monitored_env(["en"], Shaping(coef=10.0, gamma=0.99, step_penalty=penalty))
        pilot, steps = ScriptedPilot(), []
        env.reset(seed=0, options={"instruction": PATH})
        while True:
            _, reward, terminated, truncated, info = env.step(pilot.act(env.unwrapped))
            steps.append((reward, info["shaping"], info["reward_terms"]))
            if terminated or truncated:
                break
        paid = sum(reward_by_reading(t)["paper"] for _, _, t in steps)  # the env pays the paper reading
        assert info["episode"]["r"] == pytest.approx(paid, abs=1e-4)
        flights[penalty] = steps
    plain, scaled = flights[1.0], flights[step_penalty]
    assert [t for _, _, t in plain] == [t for _, _, t in scaled]  # the same flight: the pilot reads the env
    assert sum(t["progress"] < 0 for _, _, t in plain) > 10  # the pilot's flight has steps without progress
    for (reward, shaping, terms), (scaled_reward, _, _) in zip(plain, scaled, strict=True):
        assert reward == pytest.approx(reward_by_reading(terms)["paper"] + shaping, abs=1e-9)
        assert scaled_reward == pytest.approx(reward + (step_penalty - 1.0) * terms["progress"], abs=1e-9)
    assert Shaping(step_penalty=2.0).active and not Shaping().active
    with pytest.raises(ValueError, match="step_penalty"):
        Shaping(step_penalty=-1.0)


def test_off_path_penalty_charges_only_the_steps_off_the_path():
    """Training only: each step in a region neither the last reached waypoint's nor the target's (as
    the evaluation counts them) costs off_path_penalty more; every other step's reward is untouched."""
    flights = {}
    for off_path in (0.0, 2.0):
        env = monitored_env(["en"], Shaping(coef=10.0, gamma=0.99, off_path=off_path))
        pilot, steps = ScriptedPilot(), []
        env.reset(seed=0, options={"instruction": PATH})
        while True:
            _, reward, terminated, truncated, info = env.step(pilot.act(env.unwrapped))
            steps.append((reward, info))
            if terminated or truncated:
                break
        flights[off_path] = steps
    keeping = PathKeeping(PATH.regions)
    keeping({})  # the call after reset
    for (reward, info), (charged, _) in zip(flights[0.0], flights[2.0], strict=True):
        before = keeping.off_path_steps
        keeping(info)
        assert charged == pytest.approx(reward - 2.0 * (keeping.off_path_steps - before), abs=1e-9)
    assert keeping.off_path_steps > 5  # the pilot cuts the diagonal leg (middle right -> bottom center) wide
    assert Shaping(off_path=1.0).active
    with pytest.raises(ValueError, match="off_path"):
        Shaping(off_path=-1.0)
