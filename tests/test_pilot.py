import gymnasium as gym
import pytest

import pipeline  # noqa: F401
from pipeline.episodes import run_episode
from pipeline.pilot import ScriptedPilot
from pipeline.suites import all_paths

ALL_PATHS = [path for paths in all_paths().values() for path in paths]


def test_the_pilot_flies_every_path_of_the_paper():
    """All 36 training paths and the 14 evaluation paths, one seed each (README: 20 seeds each)."""
    env = gym.make("GuidedLunarLander-v0")
    results = [
        run_episode(env, ScriptedPilot().policy(env), seed=100 + i, instruction=p) for i, p in enumerate(ALL_PATHS)
    ]
    assert len(results) == 50
    assert sum(r.success for r in results) >= 0.95 * len(results)
    for result in results:
        assert result.waypoints_reached == result.path_length or not result.success
        assert result.steps < 1000


@pytest.mark.parametrize("noise", [0.3])
def test_a_noisy_pilot_still_lands_mostly(noise):
    env = gym.make("GuidedLunarLander-v0")
    sample = ALL_PATHS[::5]
    results = [
        run_episode(env, ScriptedPilot(noise=noise, seed=i).policy(env), seed=200 + i, instruction=p)
        for i, p in enumerate(sample)
    ]
    assert sum(r.success for r in results) >= 0.9 * len(results)


def test_successful_episode_record():
    env = gym.make("GuidedLunarLander-v0")
    result = run_episode(env, ScriptedPilot().policy(env), seed=3, instruction=ALL_PATHS[0], record_trajectory=True)
    assert result.success and result.landed and not result.crashed
    assert result.completion == 1.0
    assert len(result.trajectory) == result.steps
    assert result.reward > 0  # +200 for the landing outweighs the steps without progress


def warm_up_landings(act, steps: int = 5000) -> tuple[int, int]:
    """(episodes, landings) in ``steps`` env steps on the Telugu training paths, seed 0."""
    env = gym.make("GuidedLunarLander-v0", languages=["te"])
    env.action_space.seed(0)
    env.reset(seed=0)
    episodes = landings = 0
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(act(env))
        if terminated or truncated:
            episodes, landings = episodes + 1, landings + info["is_success"]
            env.reset()
    return episodes, landings


def test_the_pilot_warm_up_lands_where_random_actions_never_do():
    """What ``training.pilot_steps`` gives an off-policy learner's first replay buffer
    (``docs/design.md``, *Pilot warm-up*): SB3's uniform random warm-up never lands."""
    episodes, landings = warm_up_landings(lambda env: env.action_space.sample())
    assert episodes > 20 and landings == 0
    pilot = ScriptedPilot(noise=0.3, seed=0)
    episodes, landings = warm_up_landings(lambda env: pilot.act(env.unwrapped))
    assert episodes >= 10 and landings == episodes


def test_the_pilot_flies_starts_away_from_the_path():
    """The warm-up's pilot must fly the away starts too (upward legs, top center as a target)."""
    env = gym.make("GuidedLunarLander-v0", languages=["te"], away_start=1.0)
    pilot = ScriptedPilot(noise=0.3, seed=0)
    successes = 0
    for seed in range(30):
        env.reset(seed=seed)
        terminated = truncated = False
        while not (terminated or truncated):
            _, _, terminated, truncated, info = env.step(pilot.act(env.unwrapped))
        successes += info["is_success"]
    assert successes >= 27
