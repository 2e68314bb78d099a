import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import pipeline  # noqa: F401  (registers GuidedLunarLander-v0)
from pipeline.grid.regions import WORLD_H, region_center
from pipeline.grid.routes import RouteGenerator
from pipeline.lander.env import GuidedLunarLander
from pipeline.lander.reward import reward_by_reading
from pipeline.language.lexicon import InstructionError
from pipeline.language.suites import training_paths

INFO_KEYS = {
    "path",
    "target",
    "target_language",
    "target_region",
    "region",
    "waypoints_reached",
    "path_length",
    "is_success",
    "reward_terms",
}


def rollout(env, seed, steps=60, instruction=None):
    options = {"instruction": instruction} if instruction else None
    obs, info = env.reset(seed=seed, options=options)
    trace = [obs]
    rewards = []
    for t in range(steps):
        action = np.array([np.sin(t / 7.0), np.cos(t / 5.0)], dtype=np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        trace.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(trace), rewards, info


def test_registered_with_the_landers_spaces_and_time_limit():
    env = gym.make("GuidedLunarLander-v0")
    plain = gym.make("LunarLanderContinuous-v3")
    assert env.observation_space == plain.observation_space
    assert env.action_space == plain.action_space
    assert env.spec.max_episode_steps == 1000


def test_gymnasium_check_env():
    gym_check_env(gym.make("GuidedLunarLander-v0", render_mode="rgb_array").unwrapped, skip_render_check=False)


def test_sb3_check_env():
    sb3_check_env(GuidedLunarLander(), warn=True)


def test_default_catalogue_is_the_training_paths_in_the_configured_languages():
    assert GuidedLunarLander().paths == training_paths(["en", "te", "ta", "ml"])
    assert GuidedLunarLander(languages=["te"]).paths == training_paths(["te"])
    assert len(GuidedLunarLander(languages=["te", "ml"]).paths) == 18


def test_paths_as_instructions_or_routes():
    env = GuidedLunarLander(
        paths=["top center, మధ్య కుడి, bottom center", ["top center", "top left", "middle left", "bottom center"]],
        languages=["ta"],
    )
    assert [p.languages for p in env.paths] == [("en", "te", "en"), ("ta",) * 4]


def test_reset_draws_paths_from_the_catalogue_and_is_seeded():
    env = gym.make("GuidedLunarLander-v0", languages=["te"])
    drawn = [env.reset(seed=s)[1]["path"] for s in range(40)]
    assert set(drawn) <= {p.instruction for p in training_paths(["te"])}
    assert len(set(drawn)) > 5
    assert drawn == [env.reset(seed=s)[1]["path"] for s in range(40)]


def test_same_seed_gives_the_same_episode():
    a, b = gym.make("GuidedLunarLander-v0"), gym.make("GuidedLunarLander-v0")
    trace_a, rewards_a, info_a = rollout(a, seed=7)
    trace_b, rewards_b, info_b = rollout(b, seed=7)
    np.testing.assert_array_equal(trace_a, trace_b)
    assert rewards_a == rewards_b and info_a == info_b
    trace_c, _, _ = rollout(a, seed=8)
    assert not np.array_equal(trace_a[:10], trace_c[:10])


def test_rendering_does_not_change_the_dynamics():
    trace_plain, rewards_plain, _ = rollout(gym.make("GuidedLunarLander-v0"), seed=3)
    env = gym.make("GuidedLunarLander-v0", render_mode="rgb_array")
    trace_rendered, rewards_rendered, _ = rollout(env, seed=3)
    np.testing.assert_array_equal(trace_plain, trace_rendered)
    assert rewards_plain == rewards_rendered


def test_reset_with_an_instruction_and_the_info_it_reports():
    env = gym.make("GuidedLunarLander-v0")
    _, info = env.reset(seed=0, options={"instruction": "top center, மேல் வலது, middle right, bottom center"})
    assert set(info) == INFO_KEYS
    assert info["path"] == "top center, மேல் வலது, middle right, bottom center"
    assert (info["target"], info["target_language"], info["target_region"]) == ("மேல் வலது", "ta", "top right")
    assert (info["region"], info["waypoints_reached"], info["path_length"]) == ("top center", 1, 4)
    assert info["is_success"] is False
    _, reward, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert set(info) == INFO_KEYS
    assert reward == reward_by_reading(info["reward_terms"])["paper"]  # the env's default reading


def test_a_bad_instruction_fails_before_any_physics():
    env = GuidedLunarLander()
    with pytest.raises(InstructionError, match="closest valid phrases"):
        env.reset(seed=0, options={"instruction": "top center, middle centr, bottom center"})
    assert env.lander is None  # the world was never built


def test_unknown_language_or_render_mode_is_rejected():
    with pytest.raises(InstructionError, match="valid languages"):
        GuidedLunarLander(languages=["fr"])
    with pytest.raises(ValueError, match="rgb_array"):
        GuidedLunarLander(render_mode="human")


def test_rising_far_above_the_screen_ends_the_episode():
    env = GuidedLunarLander()
    env.reset(seed=0)
    env.lander.position = (10.0, WORLD_H + 3.0)
    _, reward, terminated, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert terminated and info["reward_terms"]["crash"] == -100.0 and not info["is_success"]


@pytest.mark.parametrize("seed", range(3))
def test_free_fall_onto_the_pad_before_the_path_is_done_pays_minus_20_then_crashes(seed):
    env = gym.make("GuidedLunarLander-v0")
    env.reset(seed=seed, options={"instruction": "top center, top left, middle left, bottom center"})
    terms = []
    for _ in range(300):
        _, _, terminated, _, info = env.step(np.array([-1.0, 0.0], dtype=np.float32))
        terms.append(info["reward_terms"])
        if terminated:
            break
    assert terminated and terms[-1]["crash"] == -100.0 and not info["is_success"]
    assert [t["early_landing"] for t in terms].count(-20.0) == 1  # the legs touch first, paid once
    assert sum(t["legs"] for t in terms) == 0.0


def test_an_episode_can_start_part_way_along_its_path():
    env = gym.make("GuidedLunarLander-v0")
    path = "top center, top left, middle left, middle center, bottom center"
    _, info = env.reset(seed=0, options={"instruction": path, "start": 2})
    assert info["waypoints_reached"] == 3 and info["target_region"] == "middle center"
    assert info["region"] == "middle left"  # placed in the start waypoint's region
    x, y = env.unwrapped.lander.position
    assert (x, y) == pytest.approx(region_center("middle left"), abs=0.3)
    lander = env.unwrapped
    legs = [np.subtract(leg.position, lander.lander.position) for leg in lander.legs]
    for _ in range(10):  # legs stay on their joints: the lander falls as usual
        _, _, terminated, _, info = env.step(np.zeros(2, dtype=np.float32))
        assert not terminated
    for leg, before in zip(lander.legs, legs, strict=True):
        assert np.subtract(leg.position, lander.lander.position) == pytest.approx(before, abs=0.3)
    for bad in (0.5, True):
        with pytest.raises(TypeError, match="waypoint index"):
            env.reset(seed=0, options={"instruction": path, "start": bad})
    with pytest.raises(ValueError, match="not a waypoint before the last"):
        env.reset(seed=0, options={"instruction": path, "start": 4})


def test_part_way_starts_that_share_of_episodes_at_a_later_waypoint():
    always = gym.make("GuidedLunarLander-v0", languages=["te"], part_way=1.0)
    never = gym.make("GuidedLunarLander-v0", languages=["te"])
    starts = [always.reset(seed=s)[1]["waypoints_reached"] for s in range(40)]
    assert all(reached >= 2 for reached in starts) and len(set(starts)) > 1
    assert {never.reset(seed=s)[1]["waypoints_reached"] for s in range(40)} == {1}
    with pytest.raises(ValueError, match="part_way"):
        gym.make("GuidedLunarLander-v0", part_way=1.5)


def test_part_way_zero_leaves_the_episodes_as_they_were():
    plain = gym.make("GuidedLunarLander-v0", languages=["te"])
    zero = gym.make("GuidedLunarLander-v0", languages=["te"], part_way=0.0)
    for seed in range(5):
        first, info = plain.reset(seed=seed)
        second, other = zero.reset(seed=seed)
        np.testing.assert_array_equal(first, second)
        assert info["path"] == other["path"]


def test_a_generator_draws_a_new_route_and_languages_each_episode():
    generator = RouteGenerator(excluded=frozenset())
    env = gym.make("GuidedLunarLander-v0", generator=generator)
    infos = [env.reset(seed=s)[1] for s in range(20)]
    assert len({info["path"] for info in infos}) == 20
    languages = {w.language for s in range(20) for w in (env.reset(seed=s), env.unwrapped.path)[1].waypoints}
    assert languages == {"en", "te", "ta", "ml"}


@pytest.mark.parametrize("instruction", [5, b"top center, bottom center", 2.5])
def test_an_instruction_of_the_wrong_type_is_a_type_error_naming_it(instruction):
    env = gym.make("GuidedLunarLander-v0")
    with pytest.raises(TypeError, match=type(instruction).__name__):
        env.reset(seed=0, options={"instruction": instruction})


def test_an_episode_can_start_away_from_its_path():
    env = gym.make("GuidedLunarLander-v0")
    path = "top center, top left, middle left, middle center, bottom center"
    _, info = env.reset(seed=0, options={"instruction": path, "start": 0, "origin": "middle right"})
    assert info["waypoints_reached"] == 0 and info["target_region"] == "top center"
    assert info["region"] == "middle right"
    assert tuple(env.unwrapped.lander.position) == pytest.approx(region_center("middle right"), abs=0.3)
    _, info = env.reset(seed=0, options={"instruction": path, "start": 4, "origin": "top right"})
    assert info["waypoints_reached"] == 4 and info["target_region"] == "bottom center"  # only the landing left
    with pytest.raises(ValueError, match="region of waypoint 1"):
        env.reset(seed=0, options={"instruction": path, "start": 1, "origin": "top left"})
    with pytest.raises(ValueError, match="region to start away in: top left"):
        env.reset(seed=0, options={"instruction": path, "start": 1, "origin": "bottom left"})
    with pytest.raises(ValueError, match="needs options\\['start'\\]"):
        env.reset(seed=0, options={"instruction": path, "origin": "top left"})
    with pytest.raises(ValueError, match="not a waypoint of"):
        env.reset(seed=0, options={"instruction": path, "start": 5, "origin": "top left"})


def test_away_start_starts_that_share_of_episodes_off_the_path_with_every_kind_of_first_target():
    env = gym.make("GuidedLunarLander-v0", languages=["te"], away_start=1.0)
    firsts, origins = set(), set()
    for seed in range(60):
        _, info = env.reset(seed=seed)
        assert info["region"] != info["target_region"] and not info["region"].startswith("bottom")
        firsts.add(info["target_region"])
        origins.add(info["region"])
    assert "top center" in firsts and "bottom center" in firsts  # the start region and the pad are targets
    assert origins == {"top left", "top center", "top right", "middle left", "middle center", "middle right"}
    half = gym.make("GuidedLunarLander-v0", languages=["te"], away_start=0.5)
    away = sum(half.reset(seed=s)[1]["region"] != "top center" for s in range(200))
    assert 70 < away < 130
    zero = gym.make("GuidedLunarLander-v0", languages=["te"], away_start=0.0)
    plain = gym.make("GuidedLunarLander-v0", languages=["te"])
    for seed in range(5):  # a share of 0 leaves the random stream as it was
        np.testing.assert_array_equal(zero.reset(seed=seed)[0], plain.reset(seed=seed)[0])
    with pytest.raises(ValueError, match="away_start"):
        gym.make("GuidedLunarLander-v0", away_start=-0.1)
