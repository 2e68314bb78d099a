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


@pytest.fixture(scope="session")
def tiny_params_document(default_params_document) -> dict:
    return with_overrides(default_params_document, TINY_OVERRIDES)
