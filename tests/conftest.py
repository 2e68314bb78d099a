import copy
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]

# JAX's persistent compilation cache, shared by the test processes and by every stage they start (which
# inherit the environment): an SBX network compiles once per machine, not once per process (about 10 s
# each on the 2-core machine). The compiled code is the same either way; the tests that compare runs
# array for array hold with it.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(ROOT / ".pytest_cache" / "jax"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")


def stage_env() -> dict:
    return {
        **os.environ,
        # Stage commands call `python`: make it this interpreter, whether or not a venv is active.
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
        "DVC_NO_ANALYTICS": "1",
        "GIT_AUTHOR_NAME": "smoke",
        "GIT_AUTHOR_EMAIL": "smoke@example.invalid",
        "GIT_COMMITTER_NAME": "smoke",
        "GIT_COMMITTER_EMAIL": "smoke@example.invalid",
    }


def run(args: list[str], cwd: Path, extra_env: dict[str, str] | None = None) -> str:
    """Run a command with :func:`stage_env`; its output, or a failed assertion with it."""
    result = subprocess.run(args, cwd=cwd, env={**stage_env(), **(extra_env or {})}, capture_output=True, text=True)
    assert result.returncode == 0, f"{' '.join(args)} failed:\n{result.stdout}\n{result.stderr}"
    return result.stdout + result.stderr


def git_copy(dest: Path, params_document: dict) -> Path:
    """``dest`` made a git repository of the working tree (its tracked and new files) with
    ``params_document`` as params.yaml, all committed."""
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split("\0")
    for name in filter(None, listed):
        source = ROOT / name
        if source.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest / name)
    (dest / "params.yaml").write_text(yaml.safe_dump(params_document, allow_unicode=True), encoding="utf-8")
    run(["git", "init", "-q", "-b", "main"], dest)
    run(["git", "add", "-A"], dest)
    run(["git", "commit", "-q", "-m", "smoke"], dest)
    return dest


@pytest.fixture
def project_folder(tmp_path, monkeypatch):
    """An empty project folder: params.yaml only, no trained agent."""
    shutil.copy(ROOT / "params.yaml", tmp_path / "params.yaml")
    monkeypatch.chdir(tmp_path)
    return tmp_path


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


def shown_numbers(metrics: dict) -> int:
    """How many numbers ``dvc metrics show`` prints for a per-suite metrics file (it leaves out the
    intervals, which are lists, and nulls)."""
    return sum(isinstance(v, int | float) for entry in metrics.values() for v in entry.values())


@pytest.fixture(scope="session")
def default_params_document() -> dict:
    return yaml.safe_load((ROOT / "params.yaml").read_text(encoding="utf-8"))


TINY_BATCH = 32  # the tiny agents' batch_size
TINY_LANGUAGES = {"generated": ["te", "ml"]}


def tiny_document(document: dict) -> dict:
    """The default params shrunk to seconds per stage (agents: a few hundred steps)."""
    tiny = with_overrides(document, TINY_OVERRIDES)
    # The generated curriculum in two languages: half as many `seen` paths to fly. The multi curriculum
    # keeps the paper's four (its `seen` suite is the paper's Table 4 row).
    tiny["curricula"] = {
        name: {**course, "languages": TINY_LANGUAGES[name]} if name in TINY_LANGUAGES else course
        for name, course in document["curricula"].items()
    }
    tiny["training"] = {**document["training"], "eval_every": 100, "eval_episodes": 1, "checkpoint_every": 100}
    if tiny["training"]["pilot_steps"]:  # the pilot flies part of the tiny training, the agent the rest
        tiny["training"]["pilot_steps"] = 100
    holdout = {**document["evaluate"]["holdout"], "paths": 2, "episodes": 1}
    tiny["evaluate"] = {**document["evaluate"], "episodes": 1, "ablation_episodes": 1, "holdout": holdout}
    for algo in ("sac", "ppo", "ddpg"):
        section = copy.deepcopy(document[algo])
        section["steps"] = {name: 200 for name in document["curricula"]}
        section["net_arch"] = [32, 32]
        section["n_envs"] = min(section["n_envs"], 2)
        shrunk = {"learning_starts": 50, "buffer_size": 1000, "n_steps": 64, "batch_size": TINY_BATCH}
        for hyperparameters in (section["hyperparameters"], *(section.get("per_curriculum") or {}).values()):
            hyperparameters.update({key: value for key, value in shrunk.items() if key in hyperparameters})
        tiny[algo] = section
    # The Telugu agent with a batch of its own, so that the smoke test sees `per_curriculum` reach its training.
    own = tiny["sac"].get("per_curriculum") or {}
    tiny["sac"]["per_curriculum"] = {**own, "telugu": {**own.get("telugu", {}), "batch_size": TINY_BATCH // 2}}
    return tiny


@pytest.fixture(scope="session")
def tiny_params_document(default_params_document) -> dict:
    return tiny_document(default_params_document)


@pytest.fixture(scope="session")
def encoder_dir(tmp_path_factory):
    """Untrained encoders saved as the train_encoders stage saves them (the wrappers don't care)."""
    import torch

    from pipeline.embedding.encoders import BimodalEncoder, CharVocabulary, EncoderConfig
    from pipeline.language.lexicon import default_lexicon

    torch.manual_seed(0)
    lexicon = default_lexicon()
    texts = lexicon.every_phrase()
    folder = tmp_path_factory.mktemp("encoders")
    BimodalEncoder(EncoderConfig(), CharVocabulary.from_texts(texts)).save(folder)
    return folder


@pytest.fixture(scope="session")
def guidance(encoder_dir):
    from pipeline.embedding.guidance import Guidance

    return Guidance(encoder_dir, expected_embedding_dim=10)


def policy_parameters(model) -> list[np.ndarray]:
    """Every learned array of a model: SB3's state dicts, or SBX's train states (optimizers included)."""
    import jax

    if hasattr(model.policy, "actor_state") or hasattr(model.policy, "qf_state"):
        states = [getattr(model.policy, n, None) for n in ("actor_state", "qf_state", "vf_state")]
        states.append(getattr(model, "ent_coef_state", None))
        return [np.asarray(leaf) for state in states if state is not None for leaf in jax.tree_util.tree_leaves(state)]
    return [tensor.detach().cpu().numpy().copy() for tensor in model.policy.state_dict().values()]
