import copy

import pytest
from conftest import ROOT, with_overrides

from pipeline.config.params import ParamsError, load_params, parse_params


def test_the_default_params_are_valid():
    params = load_params("params.yaml")
    assert params.pairs.per_language == 876
    assert params.pairs.languages == ("en", "te", "ta", "ml")


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"seed": -1}, r"'seed' must be an integer in \[0, 4294967295\]"),
        ({"seed": 2**40}, r"'seed' must be an integer in \[0, 4294967295\]"),
        ({"encoders": {"downsample": 1000}}, r"'encoders.downsample' must be an integer in \[1, 200\]"),
        ({"pairs": {"per_language": 875}}, "'pairs.per_language' must be even"),
        (
            {"sac": {"hyperparameters": {"learning_rate": -1}}},
            r"'sac.hyperparameters.learning_rate' must be a number in \(0, 1\], not -1",
        ),
        ({"ppo": {"hyperparameters": {"gamma": 1.5}}}, r"'ppo.hyperparameters.gamma' must be a number in \(0, 1\]"),
        (
            {"ddpg": {"hyperparameters": {"batch_size": "big"}}},
            "'ddpg.hyperparameters.batch_size' must be an integer in \\[1, 1000000\\], not 'big'",
        ),
        (
            {"ddpg": {"backend": "sb3", "hyperparameters": {"qf_learning_rate": 1e-3}}},
            r"'ddpg.hyperparameters' has unknown \['qf_learning_rate'\]; allowed for sb3 ddpg: batch_size",
        ),
        (
            {"sac": {"per_curriculum": {"tamil": {"batch_size": 128}}}},
            r"'sac.per_curriculum' must map curricula \(telugu, multi, generated\) to hyperparameters, not \['tamil'\]",
        ),
        (
            {"sac": {"per_curriculum": {"telugu": {"batch": 128}}}},
            r"'sac.per_curriculum.telugu' has unknown \['batch'\]; allowed for sbx sac: batch_size",
        ),
        (
            {"sac": {"per_curriculum": {"telugu": {"batch_size": 0}}}},
            r"'sac.per_curriculum.telugu.batch_size' must be an integer in \[1, 1000000\]",
        ),
        ({"sac": {"per_curriculum": [128]}}, r"'sac.per_curriculum' must map curricula .* not \[128\]"),
        (
            {"evaluate": {"holdout": {"paths": 0, "episodes": 1, "seed": 1}}},
            r"'evaluate.holdout.paths' must be an integer in \[1, 500\]",
        ),
        ({"evaluate": {"ablation_episodes": 1001}}, r"'evaluate.ablation_episodes' must be an integer in \[1, 1000\]"),
        ({"seed": "zero"}, "'seed' must be an integer"),
        ({"collect": {"episodes": 0}}, "'collect.episodes' must be an integer in \\[1, 1000000\\]"),
        ({"collect": {"noise": "high"}}, "'collect.noise' must be a number"),
        ({"collect": {"frame_evry": 5}}, r"unknown key\(s\) \['frame_evry'\] in 'collect'; allowed: episodes"),
        ({"collect": {"routes": ["top center, middle centre, bottom center"]}}, "closest valid phrases"),
        ({"collect": {"routes": ["middle center, bottom center"]}}, "must start at 'top center'"),
        ({"pairs": {"languages": ["te", "xx"]}}, "'pairs.languages' must list distinct languages of en, te, ta, ml, "),
        (
            {"evaluate": {"suites": {"multi": ["unseen_kannada"]}}},
            r"'evaluate.suites.multi' has 'unseen_kannada', written in \['kn'\], which 'pairs.languages' "
            r"\(en, te, ta, ml\) does not teach the encoders",
        ),
        ({"pairs": {"split": {"train": 0.8, "validation": 0.1}}}, "'pairs.split' must give a share for each of"),
        ({"pairs": {"split": {"train": 0.8, "validation": 0.3, "test": 0.1}}}, "sum to 1"),
        ({"data_report": "none"}, "section 'data_report' is missing or not a mapping"),
        ({"training": {"part_way": 1.5}}, r"'training.part_way' must be a number in \[0.0, 1.0\], not 1.5"),
        ({"encoders": {"margin": 2}}, r"'encoders.margin' must be a number in \[-1.0, 1.0\]"),
        (
            {"curricula": {"telugu": {"languages": ["te"], "away_start": 2}}},
            r"'curricula.telugu.away_start' must be a number in \[0.0, 1.0\], not 2",
        ),
        (
            {"curricula": {"telugu": {"languages": ["te"], "away": 0.5}}},
            r"unknown key\(s\) \['away'\] in 'curricula.telugu'; allowed: languages, generate, away_start",
        ),
        (
            {"curricula": {"telugu": {"languages": ["te"], "generate": {"min_waypoints": 6, "max_waypoints": 4}}}},
            "'curricula.telugu.generate.max_waypoints' must be at least min_waypoints",
        ),
        (
            {"curricula": {"telugu": {"languages": ["te"], "generate": {"min_waypoints": 2, "max_waypoints": 4}}}},
            r"'curricula.telugu.generate.min_waypoints' must be an integer in \[3, 8\]",
        ),
        (
            {
                "curricula": {
                    "telugu": {
                        "languages": ["te"],
                        "generate": {"min_waypoints": 3, "max_waypoints": 8, "bottom_sides_weight": 0},
                    }
                }
            },
            r"'curricula.telugu.generate.bottom_sides_weight' must be a number in \[0.1, 10.0\], not 0",
        ),
    ],
)
def test_invalid_params_name_the_key_and_the_allowed_values(default_params_document, overrides, message):
    with pytest.raises(ParamsError, match=message):
        parse_params(with_overrides(default_params_document, overrides))


def test_a_curriculum_trains_with_its_own_hyperparameters_over_the_shared_ones(default_params_document):
    sac = {**default_params_document["sac"], "per_curriculum": {"telugu": {"batch_size": 128, "gamma": 0.98}}}
    settings = parse_params(with_overrides(default_params_document, {"sac": sac})).algos["sac"]
    telugu, multi = settings.for_curriculum("telugu"), settings.for_curriculum("multi")
    assert telugu.hyperparameters == {**sac["hyperparameters"], "batch_size": 128, "gamma": 0.98}
    assert multi.hyperparameters == sac["hyperparameters"] and multi.steps == settings.steps
    assert telugu.per_curriculum == multi.per_curriculum == {}  # resolved: what a training records
    assert settings.hyperparameters == sac["hyperparameters"]  # the shared ones stay as they were
    # Left out, or named with nothing under it: every curriculum trains with the shared ones.
    for own in ({}, None):
        same = parse_params(with_overrides(default_params_document, {"sac": {**sac, "per_curriculum": own}}))
        assert same.algos["sac"].for_curriculum("telugu").hyperparameters == sac["hyperparameters"]


def test_missing_params_file(tmp_path):
    with pytest.raises(ParamsError, match="not found"):
        load_params(tmp_path / "params.yaml")


def test_while_recording_each_params_key_read_is_noted_once_with_its_stage(tmp_path, monkeypatch):
    import pipeline.config.params as params_module

    record = tmp_path / "read.tsv"
    monkeypatch.setenv(params_module.RECORD_VARIABLE, str(record))
    monkeypatch.setenv(params_module.STAGE_VARIABLE, "train_agent@telugu")
    monkeypatch.setattr(params_module, "_read_keys", None)
    params = params_module.load_params(ROOT / "params.yaml")
    assert params.collect.episodes and params.collect.episodes  # read twice, noted once
    assert "multi" in params.curricula and list(params.curricula)  # names only: not a read
    assert params.curricula["telugu"] == ("te",)
    assert params.algos[params.algo].steps and params.evaluate.holdout.seed is not None
    lines = record.read_text(encoding="utf-8").splitlines()
    assert lines == [
        f"train_agent@telugu\t{key}"
        for key in ("collect.episodes", "curricula.telugu", "algo", "sac.steps", "evaluate.holdout.seed")
    ]


def test_without_the_variable_nothing_is_recorded(monkeypatch):
    import pipeline.config.params as params_module

    monkeypatch.delenv(params_module.RECORD_VARIABLE, raising=False)
    monkeypatch.setattr(params_module, "_read_keys", None)
    assert params_module.load_params(ROOT / "params.yaml").collect.episodes > 0
    assert params_module._read_keys is None


def test_every_number_in_the_params_has_its_limits_declared_with_its_field():
    import dataclasses

    import pipeline.config.params as params_module

    sections = [c for c in vars(params_module).values() if isinstance(c, type) and c.__name__.endswith("Params")]
    numeric = [(c.__name__, f) for c in sections if dataclasses.is_dataclass(c) for f in dataclasses.fields(c)]
    numeric = [(name, f) for name, f in numeric if f.type in ("int", "float")]
    assert len(numeric) > 20
    undeclared = [f"{name}.{f.name}" for name, f in numeric if f.metadata.get("low") is None]
    # AlgoParams is read by its own reader (steps per curriculum, hyperparameters against the classes).
    assert [key for key in undeclared if not key.startswith("AlgoParams.")] == []


def test_ddpg_switches_backend_with_one_param_its_backends_own_hyperparameters_following(default_params_document):
    document = copy.deepcopy(default_params_document)
    assert parse_params(document).algos["ddpg"].hyperparameters["qf_learning_rate"] == 1e-3  # SBX's critic rate
    document["ddpg"]["backend"] = "sb3"
    sb3 = parse_params(document).algos["ddpg"]
    assert sb3.backend == "sb3" and "qf_learning_rate" not in sb3.hyperparameters
    document["ddpg"]["per_backend"] = {"jax": {}}
    with pytest.raises(ParamsError, match=r"'ddpg.per_backend' must map backends \(sb3, sbx\)"):
        parse_params(document)
    document["ddpg"]["per_backend"] = {"sb3": {"qf_learning_rate": 1e-3}}
    with pytest.raises(ParamsError, match=r"'ddpg.per_backend.sb3' has unknown \['qf_learning_rate'\]"):
        parse_params(document)
