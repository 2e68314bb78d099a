import copy
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]

# Small enough for seconds, large enough that every region and split gets frames.
TINY_OVERRIDES = {
    "collect": {"episodes": 26, "frames_per_region": 8},
    "pairs": {"per_language": 72},  # 8 frames per region and language: every frame is used
    "data_report": {"samples": 8},
    "encoders": {"epochs": 2},
}


def with_overrides(document: dict, overrides: dict) -> dict:
    merged = copy.deepcopy(document)
    for section, values in overrides.items():
        if isinstance(values, dict):
            merged[section] = {**merged.get(section, {}), **values}
        else:
            merged[section] = values
    return merged


@pytest.fixture(scope="session")
def default_params_document() -> dict:
    return yaml.safe_load((ROOT / "params.yaml").read_text(encoding="utf-8"))


def tiny_document(document: dict) -> dict:
    """The default params shrunk to seconds per stage (agents: a few hundred steps)."""
    tiny = with_overrides(document, TINY_OVERRIDES)
    tiny["training"] = {"eval_every": 100, "eval_episodes": 1, "checkpoint_every": 100}
    for algo in ("sac", "ppo", "ddpg"):
        section = copy.deepcopy(document[algo])
        section["steps"] = {name: 200 for name in document["curricula"]}
        section["net_arch"] = [32, 32]
        section["n_envs"] = min(section["n_envs"], 2)
        for key, value in {"learning_starts": 50, "buffer_size": 1000, "n_steps": 64, "batch_size": 32}.items():
            if key in section["hyperparameters"]:
                section["hyperparameters"][key] = value
        tiny[algo] = section
    return tiny


@pytest.fixture(scope="session")
def tiny_params_document(default_params_document) -> dict:
    return tiny_document(default_params_document)
