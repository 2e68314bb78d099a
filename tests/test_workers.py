"""Training envs stepped in worker processes (``pipeline.training.workers``) against the same envs in one."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import with_overrides

from pipeline.config.params import ParamsError, parse_params
from pipeline.training.agents import make_model
from pipeline.training.envs import make_training_env
from pipeline.training.warmup import clone_pilot, pilot_cloning
from pipeline.training.workers import WorkerVecEnv, shares

LANGUAGES = ["en", "te", "ta", "ml"]


@pytest.fixture(scope="module")
def worker_env(guidance):
    venv = make_training_env(LANGUAGES, 5, guidance, seed=7, workers=2)
    yield venv
    venv.close()


def test_shares_cover_every_env_once_in_order():
    assert shares(16, 2) == [range(0, 8), range(8, 16)]
    for n_envs in range(1, 9):
        for workers in range(1, n_envs + 1):
            parts = shares(n_envs, workers)
            assert len(parts) == workers and all(len(part) >= 1 for part in parts)
            assert [i for part in parts for i in part] == list(range(n_envs))


def test_envs_in_worker_processes_step_as_in_one(guidance, worker_env):
    """Same seeds per env, so the same episodes: rewards, ends, paths and final observations; the
    observations agree to the CNN's rounding (a batch of another size may round its last bits)."""
    alone = make_training_env(LANGUAGES, 5, guidance, seed=7)
    assert isinstance(worker_env, WorkerVecEnv) and worker_env.sizes == [2, 3] and worker_env.num_envs == 5
    np.testing.assert_allclose(worker_env.reset(), alone.reset(), atol=1e-6)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(300):
        actions = rng.uniform(-1, 1, size=(5, 2)).astype(np.float32)
        observed, rewards, dones, infos = worker_env.step(actions)
        expected, expected_rewards, expected_dones, expected_infos = alone.step(actions)
        np.testing.assert_allclose(observed, expected, atol=1e-6)
        np.testing.assert_array_equal(rewards, expected_rewards)
        np.testing.assert_array_equal(dones, expected_dones)
        assert [info["path"] for info in infos] == [info["path"] for info in expected_infos]
        for info, expected_info in zip(infos, expected_infos, strict=True):
            assert ("terminal_observation" in info) == ("terminal_observation" in expected_info)
            if "terminal_observation" in info:
                final, expected_final = info["terminal_observation"], expected_info["terminal_observation"]
                assert final.shape == (28,)
                np.testing.assert_allclose(final, expected_final, atol=1e-6)
        ended += int(dones.sum())
    assert ended > 0  # the episodes' ends and resets were compared too
    for (action, scale), (expected_action, expected_scale) in zip(
        worker_env.pilot_steering(), alone.pilot_steering(), strict=True
    ):
        np.testing.assert_array_equal(action, expected_action)
        assert scale == expected_scale
    for episode, expected_episode in zip(
        worker_env.get_attr("recorded_episode", [1, 3]), alone.get_attr("recorded_episode", [1, 3]), strict=True
    ):
        assert episode["seed"] == expected_episode["seed"]
        np.testing.assert_array_equal(episode["actions"], expected_episode["actions"])


def test_attributes_and_methods_reach_the_envs_they_name(worker_env):
    worker_env.set_attr("marker", "set", indices=[1, 4])
    assert worker_env.get_attr("marker", [1, 4]) == ["set", "set"]
    assert worker_env.env_method("replay_episode", None, indices=[0, 2, 4]) == [None, None, None]
    assert worker_env.env_is_wrapped(WorkerVecEnv) == [False] * 5


def test_an_error_in_a_worker_reaches_the_learner_and_the_workers_go_on(worker_env):
    with pytest.raises(AttributeError, match="no_such_method"):
        worker_env.env_method("no_such_method", indices=[3])
    worker_env.set_attr("answer", 42, indices=[3])  # still answering
    assert worker_env.get_attr("answer", [3]) == [42]


def test_closing_ends_the_worker_processes(guidance):
    venv = make_training_env(["te"], 2, guidance, seed=0, workers=2)
    processes = list(venv.processes)
    assert all(process.is_alive() for process in processes)
    venv.close()
    assert not any(process.is_alive() for process in processes)
    venv.close()  # twice is harmless


def test_ppo_clones_the_pilot_and_learns_in_worker_processes(default_params_document, guidance):
    """PPO's warm-up reads the pilot's steering from the workers; its noise is drawn here."""
    params = parse_params(default_params_document)
    settings = params.algos["ppo"]
    quick = replace(settings, hyperparameters={**settings.hyperparameters, "n_steps": 32})
    env = make_training_env(["te"], 2, guidance, seed=0, workers=2)
    try:
        model = make_model("ppo", quick, env, seed=0)
        cloning = pilot_cloning("ppo", "sb3", 64, 0.3, 0)
        cloned = clone_pilot(model, cloning, 0.999)
        assert cloned["action_error_after"] < cloned["action_error_before"]
        model.learn(128)
        assert model.num_timesteps >= 128
    finally:
        env.close()


@pytest.mark.parametrize("workers", [0, 17, "two"])
def test_workers_outside_one_to_n_envs_are_refused_naming_the_key(default_params_document, workers):
    document = with_overrides(default_params_document, {"ppo": {**default_params_document["ppo"], "workers": workers}})
    with pytest.raises(ParamsError, match=r"'ppo\.workers' must be an integer in \[1, 16\]"):
        parse_params(document)
