"""The algorithm registry: per algorithm, its class in each backend, the hyperparameters that
class takes (``pipeline.config.params`` checks a run's params against them before anything imports SB3
or JAX) and whether it learns off-policy (which warm-up it gets, ``pipeline.training.warmup``).

Each algorithm has two implementations, chosen by its params section's ``backend``: ``sb3``
(Stable-Baselines3, PyTorch) and ``sbx`` (SBX, the same algorithms in JAX by SB3's maintainers,
with SB3's API: callbacks, save/load and replay buffers work alike). On this project's small
networks SBX's SAC trains about 1.7 times as fast on a CPU core (``python -m pipeline bench agents``).

Adding an algorithm is an entry of :data:`ALGORITHMS` and a section of ``params.yaml`` named after
it (``steps``, ``n_envs``, ``net_arch``, ``hyperparameters``); a test checks each entry's
hyperparameters against its classes' signatures.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pipeline.core.errors import PARAMS_FILE, ParamsError

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm


BACKENDS = ("sb3", "sbx")  # Stable-Baselines3 (PyTorch) and SBX (JAX)
# Keyword arguments that pipeline.training.agents sets itself, never params.
RESERVED_HYPERPARAMETERS = frozenset(
    {"policy", "env", "seed", "policy_kwargs", "action_noise", "verbose", "_init_setup_model"}
)
# The keyword arguments of each class that ``hyperparameters`` may give: the class's own less the
# reserved ones, written out so that params are checked without importing SB3 or JAX.
_OFF_POLICY = frozenset(
    {"batch_size", "buffer_size", "device", "gamma", "gradient_steps", "learning_rate", "learning_starts"}
    | {"n_steps", "replay_buffer_class", "replay_buffer_kwargs", "tau", "tensorboard_log", "train_freq"}
)
_SAC = _OFF_POLICY | {
    "ent_coef",
    "sde_sample_freq",
    "stats_window_size",
    "target_entropy",
    "use_sde",
    "use_sde_at_warmup",
}
_PPO = frozenset(
    {"batch_size", "clip_range", "clip_range_vf", "device", "ent_coef", "gae_lambda", "gamma", "learning_rate"}
    | {"max_grad_norm", "n_epochs", "n_steps", "normalize_advantage", "rollout_buffer_class", "rollout_buffer_kwargs"}
    | {"sde_sample_freq", "target_kl", "tensorboard_log", "use_sde", "vf_coef"}
)


@dataclass(frozen=True)
class Algorithm:
    """One algorithm of the registry."""

    name: str
    classes: dict[str, str]
    """Backend -> the class, as ``"module:Class"`` (imported only when a run needs it)."""
    hyperparameters: dict[str, frozenset[str]]
    """Backend -> the keyword arguments its class takes that params may set."""
    off_policy: bool
    """Learns from a replay buffer: its warm-up is the pilot flying its first steps into the buffer
    (``pipeline.training.warmup.piloted``); an on-policy one has the pilot cloned into it instead."""

    def cls(self, backend: str) -> type[BaseAlgorithm]:
        module, name = self.classes[backend].split(":")
        # JAX starts only for the runs that use SBX, after use_torch_threads().
        return getattr(importlib.import_module(module), name)


ALGORITHMS: dict[str, Algorithm] = {
    "sac": Algorithm(
        "sac",
        {"sb3": "stable_baselines3:SAC", "sbx": "sbx:SAC"},
        {
            "sb3": _SAC | {"optimize_memory_usage", "target_update_interval"},
            "sbx": _SAC | {"param_resets", "policy_delay", "qf_learning_rate"},
        },
        off_policy=True,
    ),
    "ppo": Algorithm(
        "ppo",
        {"sb3": "stable_baselines3:PPO", "sbx": "sbx:PPO"},
        {"sb3": _PPO | {"stats_window_size"}, "sbx": _PPO},
        off_policy=False,
    ),
    "ddpg": Algorithm(
        "ddpg",
        {"sb3": "stable_baselines3:DDPG", "sbx": "sbx:DDPG"},
        {"sb3": _OFF_POLICY | {"optimize_memory_usage"}, "sbx": _OFF_POLICY | {"qf_learning_rate"}},
        off_policy=True,
    ),
}


def registered(name: str, backend: str = "sb3") -> Algorithm:
    """The registry's entry of algorithm ``name``, refusing an unknown name or backend."""

    if name not in ALGORITHMS:
        raise ParamsError(f"{PARAMS_FILE}: 'algo' is {name!r}; valid algorithms: {', '.join(ALGORITHMS)}")
    if backend not in BACKENDS:
        raise ParamsError(f"{PARAMS_FILE}: '{name}.backend' is {backend!r}; valid backends: {', '.join(BACKENDS)}")
    return ALGORITHMS[name]


def algorithm(name: str, backend: str = "sb3") -> type[BaseAlgorithm]:
    """The class of algorithm ``name`` in ``backend`` (``sb3`` or ``sbx``)."""
    return registered(name, backend).cls(backend)
