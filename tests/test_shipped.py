"""Shipping agents for inference: smaller files that act exactly as the trained models."""

import json
import shutil

import numpy as np
import pytest
from test_agents import quick

from pipeline.config.params import ALGOS, BACKENDS
from pipeline.core import outputs
from pipeline.core.integrity import file_md5
from pipeline.results.bench import in_backend
from pipeline.training.agents import MODEL_FILE, RECORD_FILE, load_agent, make_model
from pipeline.training.envs import make_training_env
from pipeline.training.shipped import (
    ENCODERS,
    MANIFEST,
    SHIPPED,
    dvc_dir_hash,
    fingerprint_actions,
    folder_md5s,
    save_for_inference,
    ship,
)


def tiny_agent(name, backend, params, guidance, folder):
    """An untrained agent saved as ``train_agent`` saves one, with the record ``load_agent`` reads."""
    settings = in_backend(quick(params.algos[name]), name, backend)
    model = make_model(name, settings, make_training_env(["te"], settings.n_envs, guidance, seed=0), seed=0)
    folder.mkdir(parents=True)
    model.save(folder / MODEL_FILE)
    record = {
        "algo": name,
        "settings": {"backend": backend},
        "encoder_checksum": guidance.checksum,
        "model_md5": file_md5(folder / MODEL_FILE),
    }
    (folder / RECORD_FILE).write_text(json.dumps(record))
    return model


@pytest.fixture(scope="module")
def params(default_params_document):
    from pipeline.config.params import parse_params

    return parse_params(default_params_document)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ALGOS)
def test_an_agent_saved_for_inference_acts_as_the_trained_one(name, backend, params, guidance, encoder_dir, tmp_path):
    trained = tiny_agent(name, backend, params, guidance, tmp_path / "trained")
    actions = fingerprint_actions(trained)
    shipped = tmp_path / "shipped"
    shipped.mkdir()
    shutil.copy(tmp_path / "trained" / RECORD_FILE, shipped / RECORD_FILE)
    save_for_inference(trained, shipped / MODEL_FILE)
    reloaded, _, _ = load_agent(shipped, encoder_dir, model_md5=file_md5(shipped / MODEL_FILE))
    np.testing.assert_array_equal(fingerprint_actions(reloaded), actions)
    full, reduced = (tmp_path / "trained" / MODEL_FILE).stat().st_size, (shipped / MODEL_FILE).stat().st_size
    if backend == "sbx":  # the critics and optimizer states stay behind
        assert reduced < full / 2
    else:
        assert reduced <= full * 1.01


@pytest.fixture
def run_folder(params, guidance, encoder_dir, tmp_path, monkeypatch):
    """A project folder with a (tiny) run's encoders and agents of two curricula."""
    shutil.copytree(encoder_dir, tmp_path / outputs.ENCODERS)
    for curriculum in ("telugu", "multi"):
        tiny_agent("sac", "sbx", params, guidance, tmp_path / outputs.AGENTS / curriculum)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_ship_records_the_run_it_came_from_and_the_shipped_files(run_folder):
    manifest = ship(["telugu", "multi"])
    assert json.loads((SHIPPED / MANIFEST).read_text()) == manifest
    assert manifest["encoders"] == dvc_dir_hash(outputs.ENCODERS) == dvc_dir_hash(SHIPPED / ENCODERS)
    for curriculum in ("telugu", "multi"):
        entry = manifest["agents"][curriculum]
        assert entry["run"] == dvc_dir_hash(outputs.AGENTS / curriculum)
        assert entry["run_files"] == folder_md5s(outputs.AGENTS / curriculum)
        assert entry["files"] == folder_md5s(SHIPPED / curriculum)
        model, _, _ = load_agent(SHIPPED / curriculum, SHIPPED / ENCODERS)
        np.testing.assert_array_equal(fingerprint_actions(model), entry["fingerprint"]["actions"])
    assert not list(run_folder.glob("models/.shipped*"))


def test_ship_without_a_trained_agent_names_the_stage_and_keeps_what_was_shipped(run_folder):
    ship(["telugu"])
    before = folder_md5s(SHIPPED)
    with pytest.raises(FileNotFoundError, match=r"dvc repro train_agent"):
        ship(["telugu", "generated"])
    assert folder_md5s(SHIPPED) == before
