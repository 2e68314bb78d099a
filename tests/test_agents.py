import inspect
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from conftest import policy_parameters
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

import pipeline  # noqa: F401
from pipeline.config.algorithms import algorithm
from pipeline.config.params import ALGOS, BACKENDS, HYPERPARAMETERS, RESERVED_HYPERPARAMETERS, ParamsError, parse_params
from pipeline.embedding.guidance import EncoderMismatchError, Guidance, GuidedObservation, make_guided_env
from pipeline.lander.pilot import ScriptedPilot
from pipeline.lander.shaping import Shaping
from pipeline.language.lexicon import default_lexicon
from pipeline.results.bench import in_backend
from pipeline.training.agents import discount, make_model
from pipeline.training.callbacks import GuidedEvalCallback, TrainingDiagnostics
from pipeline.training.checkpoints import Checkpoint, checkpoint_folders, resume
from pipeline.training.envs import make_training_env
from pipeline.training.warmup import CLONED_STD, PilotWarmup, clone_pilot, discounted_returns, pilot_cloning, piloted

LEXICON = default_lexicon()


@pytest.fixture(scope="module")
def params(default_params_document):
    return parse_params(default_params_document)


def quick(settings, **hyperparameters):
    """Settings for a few hundred steps: learning starts at once, small buffers and rollouts."""
    changed = dict(settings.hyperparameters)
    for key, value in {"learning_starts": 50, "buffer_size": 2000, "n_steps": 64, "batch_size": 32}.items():
        if key in changed:
            changed[key] = value
    changed.update(hyperparameters)
    return replace(settings, hyperparameters=changed, n_envs=min(settings.n_envs, 2), net_arch=(32, 32))


def test_observation_layout_sensors_then_image_then_text(guidance):
    env = GuidedObservation(gym.make("GuidedLunarLander-v0", render_mode="rgb_array"), guidance)
    assert env.observation_space.shape == (28,)
    obs, info = env.reset(seed=1, options={"instruction": "top center, మధ్య కుడి, bottom center"})
    frame = env.unwrapped.render()
    assert obs.dtype == np.float32
    np.testing.assert_allclose(obs[8:18], guidance.model.embed_frames(frame[None])[0], atol=1e-6)
    np.testing.assert_allclose(obs[18:], guidance.model.embed_texts(["మధ్య కుడి"])[0], atol=1e-6)
    step_obs, *_ = env.step(np.zeros(2, dtype=np.float32))
    assert step_obs.shape == (28,)


def test_sensors_are_the_landers_own(guidance):
    plain = gym.make("GuidedLunarLander-v0", render_mode="rgb_array")
    guided = GuidedObservation(gym.make("GuidedLunarLander-v0", render_mode="rgb_array"), guidance)
    raw, _ = plain.reset(seed=4)
    obs, _ = guided.reset(seed=4)
    np.testing.assert_array_equal(obs[:8], raw)


def test_text_embeddings_are_computed_once_per_phrase(guidance):
    env = GuidedObservation(gym.make("GuidedLunarLander-v0", render_mode="rgb_array"), guidance)
    env.reset(seed=0, options={"instruction": "top center, மேல் வலது, നടുക്ക് വലത്, bottom center"})
    for _ in range(20):
        env.step(np.zeros(2, dtype=np.float32))
    assert guidance.cache_misses == 0  # every lexicon phrase was embedded at start-up
    first = guidance.text_embedding("a phrase not in the lexicon")
    second = guidance.text_embedding("a phrase not in the lexicon")
    assert guidance.cache_misses == 1
    np.testing.assert_array_equal(first, second)


def test_batched_image_embeddings_equal_one_by_one(guidance):
    venv = make_training_env(["en", "te", "ta", "ml"], 3, guidance, seed=5)
    obs = venv.reset()
    frames = np.stack([env.unwrapped.render() for env in venv.venv.envs])
    one_by_one = np.concatenate([guidance.model.embed_frames(f[None]) for f in frames])
    assert obs.shape == (3, 28)
    np.testing.assert_allclose(obs[:, 8:18], one_by_one, atol=1e-5)
    texts = [guidance.text_embedding(env.unwrapped.progress.target.text) for env in venv.venv.envs]
    np.testing.assert_allclose(obs[:, 18:], np.stack(texts), atol=1e-6)


def test_the_wrappers_need_rgb_array_rendering(guidance):
    with pytest.raises(ValueError, match="rgb_array"):
        GuidedObservation(gym.make("GuidedLunarLander-v0"), guidance)


def test_encoders_that_do_not_match_fail_clearly(encoder_dir):
    with pytest.raises(EncoderMismatchError, match="10-dim encoders, but 12 dims were expected"):
        Guidance(encoder_dir, expected_embedding_dim=12)
    with pytest.raises(EncoderMismatchError, match="other encoders"):
        Guidance(encoder_dir, expected_checksum="0" * 64)


def test_settings_moved_to_the_other_backend_leave_out_only_its_unknown_hyperparameters(params):
    ddpg = params.algos["ddpg"]
    sbx = replace(ddpg, backend="sbx", hyperparameters={**ddpg.hyperparameters, "qf_learning_rate": 1e-3})
    sb3 = in_backend(sbx, "ddpg", "sb3")
    assert sb3.backend == "sb3" and sb3.hyperparameters == {
        key: value for key, value in sbx.hyperparameters.items() if key != "qf_learning_rate"
    }
    assert in_backend(sbx, "ddpg", "sbx") == sbx
    assert replace(in_backend(sb3, "ddpg", "sbx"), backend="sb3") == sb3  # nothing is added back


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ALGOS)
def test_each_algorithm_trains_saves_reloads_and_acts(name, backend, params, guidance, tmp_path):
    settings = in_backend(quick(params.algos[name]), name, backend)
    env = make_training_env(["te"], settings.n_envs, guidance, seed=0)
    model = make_model(name, settings, env, seed=0)
    evaluation = GuidedEvalCallback(["te"], guidance, eval_every=128, episodes=1)
    model.learn(256, callback=evaluation)
    assert model.num_timesteps >= 256
    assert evaluation.history and 0.0 <= evaluation.history[-1]["eval/success_rate"] <= 1.0
    model.save(tmp_path / "model.zip")
    assert type(model) is algorithm(name, backend)
    assert type(model).__module__.split(".")[0] == {"sb3": "stable_baselines3", "sbx": "sbx"}[backend]
    loaded = algorithm(name, backend).load(tmp_path / "model.zip")
    obs = make_guided_env(["te"], guidance).reset(seed=0)[0]
    action, _ = loaded.predict(obs, deterministic=True)
    assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)
    np.testing.assert_allclose(action, model.predict(obs, deterministic=True)[0], atol=1e-6)


def test_ddpg_uses_ornstein_uhlenbeck_noise(params, guidance):
    model = make_model("ddpg", quick(params.algos["ddpg"]), make_training_env(["te"], 1, guidance, 0), seed=0)
    assert type(model.action_noise).__name__ == "OrnsteinUhlenbeckActionNoise"


class StopAt(BaseCallback):
    """Stops training at ``steps`` env steps, as a kill would, but in-process."""

    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps = steps

    def _on_step(self) -> bool:
        return self.num_timesteps < self.steps


def train_with_checkpoints(name, settings, guidance, folder, total, stop_at=None, run=None, warmup=None):
    """Train from scratch (or from ``folder``'s checkpoint) to ``total`` steps; (model, curve, SB3's
    diagnostics without the wall-clock ones)."""
    run = run or {"algo": name, "settings": {"backend": settings.backend}, "encoder_checksum": guidance.checksum}
    env = make_training_env(["te"], settings.n_envs, guidance, seed=0)
    resumed = resume(folder, run, name, settings.backend, env, warmup)
    model = resumed.model if resumed else make_model(name, settings, env, seed=0, warmup=warmup)
    evaluation = GuidedEvalCallback(["te"], guidance, eval_every=64, episodes=1)
    diagnostics = TrainingDiagnostics(rows=resumed.diagnostics if resumed else None)
    diagnostics.attach(model)
    if resumed:
        evaluation.restore(resumed.history)
    checkpoint = Checkpoint(
        folder, 100, run, evaluation.history, resumed.random_state if resumed else None, diagnostics.rows
    )
    callbacks = [evaluation, checkpoint] + ([StopAt(stop_at)] if stop_at else [])
    # log_interval 1: SB3 dumps its diagnostics after every episode, so that a few hundred steps have some.
    model.learn(
        total - model.num_timesteps, callback=CallbackList(callbacks), reset_num_timesteps=False, log_interval=1
    )
    steady = [{k: v for k, v in row.items() if not k.startswith("time/")} for row in diagnostics.rows]
    return model, evaluation.history, steady


@pytest.mark.parametrize(
    ("name", "backend", "changed"),
    [
        ("sac", "sbx", {}),
        ("sac", "sb3", {}),
        ("sac", "sb3", {"use_sde": True}),  # its noise weights are drawn before a checkpoint is written
        ("ppo", "sb3", {"n_steps": 32}),  # with use_sde, PPO's default
        ("ddpg", "sbx", {}),
    ],
    ids=["sac-sbx", "sac-sb3", "sac-sb3-sde", "ppo-sb3-sde", "ddpg-sbx"],
)
def test_a_resumed_run_ends_exactly_as_an_uninterrupted_one(name, backend, changed, params, guidance, tmp_path):
    settings = in_backend(quick(params.algos[name], **changed), name, backend)
    total = 320
    whole, whole_curve, whole_diagnostics = train_with_checkpoints(name, settings, guidance, tmp_path / "whole", total)
    _, cut_curve, _ = train_with_checkpoints(name, settings, guidance, tmp_path / "cut", total, stop_at=230)
    assert cut_curve[-1]["step"] < total
    folders = checkpoint_folders(tmp_path / "cut")
    assert folders and len(folders) <= Checkpoint.KEEP
    resumed, resumed_curve, resumed_diagnostics = train_with_checkpoints(
        name, settings, guidance, tmp_path / "cut", total
    )
    assert resumed.num_timesteps == whole.num_timesteps
    assert resumed_curve == whole_curve  # the curve survives the resume, each point as it was
    # SB3's diagnostics too (losses, learning rate, episodes), the wall-clock ones aside.
    assert whole_diagnostics and resumed_diagnostics == whole_diagnostics
    assert any(key.startswith("train/") for row in whole_diagnostics for key in row)
    for mine, theirs in zip(policy_parameters(resumed), policy_parameters(whole), strict=True):
        np.testing.assert_array_equal(mine, theirs)


def test_a_resumed_run_with_the_pilot_warm_up_ends_exactly_as_an_uninterrupted_one(params, guidance, tmp_path):
    settings = quick(params.algos["sac"])
    warmup = PilotWarmup(steps=260, noise=0.3, seed=0)  # the cut (checkpoint at 200) falls inside it
    whole, whole_curve, _ = train_with_checkpoints("sac", settings, guidance, tmp_path / "whole", 320, warmup=warmup)
    train_with_checkpoints("sac", settings, guidance, tmp_path / "cut", 320, stop_at=230, warmup=warmup)
    resumed, resumed_curve, _ = train_with_checkpoints("sac", settings, guidance, tmp_path / "cut", 320, warmup=warmup)
    assert resumed_curve == whole_curve
    np.testing.assert_array_equal(resumed.replay_buffer.actions, whole.replay_buffer.actions)
    for mine, theirs in zip(policy_parameters(resumed), policy_parameters(whole), strict=True):
        np.testing.assert_array_equal(mine, theirs)


@pytest.mark.parametrize("name", ["sac", "ddpg"])
def test_the_pilot_flies_the_warm_up_and_its_landings_reach_the_buffer_not_the_agent(name, params, guidance, tmp_path):
    settings = quick(params.algos[name], learning_starts=100)
    steps = 900  # a noiseless pilot lands a training path in 200-450 steps
    env = make_training_env(["te"], settings.n_envs, guidance, seed=0)
    model = make_model(name, settings, env, seed=0, warmup=PilotWarmup(steps=steps, noise=0.0, seed=0))
    model.learn(steps + 100)
    outcomes = [episode["is_success"] for episode in model.ep_info_buffer]
    assert any(outcomes), "no landing among the pilot's flights"
    # Each stored action is the noiseless pilot's for the state it was taken in: replaying one
    # env's first actions on a fresh env of the same seed, the pilot asks for the same ones.
    lander = make_training_env(["te"], 1, guidance, seed=0)
    lander.reset()
    pilot = ScriptedPilot()
    stored = model.replay_buffer.actions[: steps // settings.n_envs, 0]
    for action in stored[:150]:
        wanted = pilot.act(lander.get_attr("unwrapped")[0])
        np.testing.assert_allclose(action, wanted, atol=1e-6)  # the buffer's copy is rescaled to [-1, 1]
        lander.step(wanted[None])
    model.save(tmp_path / "model.zip")
    loaded = algorithm(name, settings.backend).load(tmp_path / "model.zip")
    assert not hasattr(loaded, "pilot") or loaded.pilot is None


def test_the_pilot_warm_up_is_for_off_policy_algorithms_only():
    with pytest.raises(TypeError, match="off-policy"):
        piloted(algorithm("ppo"))


def test_ppo_clones_the_pilot_before_it_learns_and_acts_closer_to_it(params, guidance):
    settings = quick(params.algos["ppo"])
    env = make_training_env(["te"], settings.n_envs, guidance, seed=0)
    model = make_model("ppo", settings, env, seed=0)
    cloning = pilot_cloning("ppo", "sb3", steps=600, noise=0.2, seed=0)
    result = clone_pilot(model, cloning, gamma=0.999)
    assert result["action_error_after"] < 0.85 * result["action_error_before"]  # 600 steps, untrained encoders
    np.testing.assert_allclose(model.policy.log_std.detach().numpy(), np.log(CLONED_STD), rtol=1e-6)
    model.learn(64 * settings.n_envs)  # PPO goes on from the cloned policy
    assert model.num_timesteps == 64 * settings.n_envs  # the pilot's steps are not the training's


def test_pilot_cloning_is_for_on_policy_algorithms_and_sb3_only():
    assert pilot_cloning("sac", "sbx", steps=100, noise=0.3, seed=0) is None
    assert pilot_cloning("ppo", "sb3", steps=0, noise=0.3, seed=0) is None
    with pytest.raises(ParamsError, match="ppo.backend=sb3"):
        pilot_cloning("ppo", "sbx", steps=100, noise=0.3, seed=0)


def test_discounted_returns_restart_at_each_episode_end_and_flag_cut_off_episodes():
    rewards = np.array([[1.0, 1.0], [2.0, 1.0], [3.0, 1.0]])
    dones = np.array([[False, False], [True, False], [False, False]])
    returns, complete = discounted_returns(rewards, dones, gamma=0.5)
    np.testing.assert_allclose(returns[:, 0], [1 + 0.5 * 2, 2, 3])
    np.testing.assert_allclose(returns[:, 1], [1 + 0.5 + 0.25, 1 + 0.5, 1])
    assert complete.tolist() == [[True, False], [True, False], [False, False]]


def test_a_damaged_checkpoint_is_set_aside_and_an_older_one_used(params, guidance, tmp_path, capsys):
    settings = quick(params.algos["sac"])
    train_with_checkpoints("sac", settings, guidance, tmp_path, 320, stop_at=310)
    newest, older = checkpoint_folders(tmp_path)
    (newest / Checkpoint.MODEL).write_bytes((newest / Checkpoint.MODEL).read_bytes()[:100])  # truncated
    (tmp_path / ".step-000000000400.partial").mkdir()  # a checkpoint killed while being written
    run = {"algo": "sac", "settings": {"backend": settings.backend}, "encoder_checksum": guidance.checksum}
    resumed = resume(tmp_path, run, "sac", settings.backend, make_training_env(["te"], settings.n_envs, guidance, 0))
    assert resumed is not None and f"step-{resumed.step:012d}" == older.name
    assert "is damaged" in capsys.readouterr().err
    assert checkpoint_folders(tmp_path) == [older] and (tmp_path / f"damaged-{newest.name}").is_dir()
    assert resume(tmp_path, {**run, "algo": "ddpg"}, "sac", settings.backend, None) is None  # another run's
    Checkpoint(tmp_path, 100, run).clear()
    assert resume(tmp_path, run, "sac", settings.backend, None) is None


def test_unknown_algo_lists_the_valid_ones(default_params_document):
    with pytest.raises(ParamsError, match="valid algorithms: sac, ppo, ddpg"):
        parse_params({**default_params_document, "algo": "a2c"})
    with pytest.raises(ParamsError, match="valid algorithms: sac, ppo, ddpg"):
        algorithm("td3")


def test_unknown_backend_lists_the_valid_ones(default_params_document):
    document = {**default_params_document, "sac": {**default_params_document["sac"], "backend": "jax"}}
    with pytest.raises(ParamsError, match="'sac.backend' is 'jax'; valid backends: sb3, sbx"):
        parse_params(document)


def test_the_training_env_shapes_with_the_algorithms_gamma(params, guidance):
    for name in ALGOS:
        settings = params.algos[name]
        gamma = discount(name, settings)
        assert gamma == settings.hyperparameters.get("gamma", 0.99)
        venv = make_training_env(["te"], 1, guidance, 0, Shaping(coef=10.0, gamma=gamma))
        assert venv.venv.envs[0].get_wrapper_attr("gamma") == gamma


def test_unknown_hyperparameter_is_refused_with_the_params_naming_the_allowed_ones(default_params_document):
    document = {
        **default_params_document,
        "sac": {**default_params_document["sac"], "hyperparameters": {"learning_rat": 1}},
    }
    with pytest.raises(
        ParamsError, match=r"'sac.hyperparameters' has unknown \['learning_rat'\]; allowed for sbx sac: .*learning_rate"
    ):
        parse_params(document)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ALGOS)
def test_the_allowed_hyperparameters_are_the_classes_keyword_arguments(name, backend):
    signature = inspect.signature(algorithm(name, backend).__init__).parameters
    assert HYPERPARAMETERS[name, backend] == set(signature) - {"self", *RESERVED_HYPERPARAMETERS}


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_same_seed_trains_the_same_agent(backend, params, guidance):
    settings = in_backend(quick(params.algos["sac"]), "sac", backend)
    obs = make_guided_env(["te"], guidance).reset(seed=3)[0]
    actions = []
    for _ in range(2):
        model = make_model("sac", settings, make_training_env(["te"], 1, guidance, seed=0), seed=0)
        model.learn(200)
        actions.append(model.predict(obs, deterministic=True)[0])
    np.testing.assert_array_equal(actions[0], actions[1])


def test_checkpoints_go_outside_the_workspace_when_asked_one_folder_per_run(monkeypatch, tmp_path):
    from pipeline.stages.train_agent import CHECKPOINTS_VARIABLE, checkpoint_folder

    default = tmp_path / "models/checkpoints/telugu"
    monkeypatch.delenv(CHECKPOINTS_VARIABLE, raising=False)
    assert checkpoint_folder(default, "telugu", {"seed": 0}) == default
    monkeypatch.setenv(CHECKPOINTS_VARIABLE, str(tmp_path / "shared"))
    seed0, seed1 = (checkpoint_folder(default, "telugu", {"seed": seed}) for seed in (0, 1))
    assert seed0.parent == seed1.parent == tmp_path / "shared" and seed0 != seed1
    assert seed0.name.startswith("telugu-") and seed0 == checkpoint_folder(default, "telugu", {"seed": 0})


@pytest.mark.parametrize("name", ["sac", "ppo"])
def test_training_leaves_no_sb3_folder_in_the_temp_directory(name, params, guidance, tmp_path, monkeypatch):
    import tempfile

    temp = tmp_path / "temp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))  # SB3's default logger would write SB3-<date> here
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    settings = quick(params.algos[name], **({"n_steps": 32} if name == "ppo" else {}))
    model = make_model(name, settings, make_training_env(["te"], settings.n_envs, guidance, 0), seed=0)
    model.learn(64)
    # torch itself makes its compiler's cache folder (torchinductor_<user>) when an optimizer is built.
    assert [path.name for path in temp.iterdir() if path.name.startswith("SB3-")] == []


def test_a_new_algorithm_is_a_registry_entry_and_a_params_section(default_params_document, guidance, monkeypatch):
    from stable_baselines3 import TD3

    from pipeline.config import algorithms
    from pipeline.training.agents import make_model
    from pipeline.training.envs import make_training_env
    from pipeline.training.warmup import pilot_warmup

    td3 = algorithms.Algorithm(
        "td3",
        {"sb3": "stable_baselines3:TD3", "sbx": "sbx:TD3"},
        {name: algorithms._OFF_POLICY | {"policy_delay", "target_policy_noise"} for name in algorithms.BACKENDS},
        off_policy=True,
    )
    monkeypatch.setitem(algorithms.ALGORITHMS, "td3", td3)
    document = {**default_params_document, "algo": "td3"}
    document["td3"] = {**default_params_document["ddpg"], "backend": "sb3", "per_backend": {}}
    document["td3"]["hyperparameters"] = {**document["td3"]["hyperparameters"], "policy_delay": 2}
    with pytest.raises(ParamsError, match="'td3.hyperparameters' has unknown"):
        parse_params({**document, "td3": {**document["td3"], "hyperparameters": {"qf_learning_rate": 1e-3}}})
    settings = quick(parse_params(document).algos["td3"])
    warmup = pilot_warmup("td3", "sb3", 50, 0.3, seed=0)  # off-policy: the pilot flies into its buffer
    model = make_model("td3", settings, make_training_env(["te"], settings.n_envs, guidance, seed=0), 0, warmup)
    model.learn(120)
    assert isinstance(model, TD3) and model.policy_delay == 2 and model.num_timesteps >= 120
