"""The protocols a result is claimed under (docs/evaluation.md): the confirmation run's seeds, holdout and
targets, and the paper protocol's params."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from pipeline.language.suites import (
    HOLDOUT,
    SEEN,
    paper_average,
)
from pipeline.results.runs import CompareError

# The confirmation run (docs/evaluation.md, "Protocol"): seeds and a holdout that no default was chosen on.
CONFIRMATION_SEEDS = (5, 6, 7, 8, 9)
CONFIRMATION_HOLDOUT_SEED = 33429


def confirmation_params(defaults: dict, seed: int) -> dict:
    """The params a confirmation seed runs with: ``defaults`` with ``seed`` and the confirmation
    holdout (``dvc exp run -S seed=<seed> -S evaluate.holdout.seed=33429``)."""
    if seed not in CONFIRMATION_SEEDS:
        raise CompareError(
            f"seed {seed} is not a confirmation seed; those are {', '.join(map(str, CONFIRMATION_SEEDS))}"
        )
    evaluate = {
        **defaults["evaluate"],
        "holdout": {**defaults["evaluate"]["holdout"], "seed": CONFIRMATION_HOLDOUT_SEED},
    }
    return {**defaults, "seed": seed, "evaluate": evaluate}


PAPER_PROTOCOL_SEED = 5  # one run: a confirmation seed, on the confirmation holdout
PAPER_PROTOCOL_GENERATED_STEPS = 10_000  # away_start is not the generated curriculum's: its row is seed 5's


def paper_protocol_params(defaults: dict) -> dict:
    """The params of the paper-protocol run: :func:`confirmation_params` of seed 5 with every paper
    curriculum (one that trains the paper's routes, not drawn ones) starting each episode at top
    center (``away_start: 0``), so that no leg of an unseen path is ever practised; the generated
    curriculum, which ``away_start`` does not touch and whose row is the confirmation run's, trained
    for a token number of steps."""
    params = confirmation_params(defaults, PAPER_PROTOCOL_SEED)
    curricula = {
        name: curriculum if "generate" in curriculum else {**curriculum, "away_start": 0}
        for name, curriculum in defaults["curricula"].items()
    }
    algo = defaults["algo"]
    steps = {
        **defaults[algo]["steps"],
        **{n: PAPER_PROTOCOL_GENERATED_STEPS for n, c in curricula.items() if "generate" in c},
    }
    return {**params, "curricula": curricula, algo: {**defaults[algo], "steps": steps}}


ZERO_SHOT_TARGET = 0.9  # on a language never trained, >= 90% of the agent's own rate on the same routes


@dataclass(frozen=True)
class Target:
    """A number the confirmation run sets out to reach on one curriculum's suite, read against the
    mean over seeds and paths (:func:`per_path_summary`)."""

    curriculum: str
    suite: str
    measure: str
    """``faithful``, ``success`` or ``reward`` (the paper reading)."""
    threshold: float
    above: bool = False
    """Strictly above (the paper's own reward) rather than at least."""
    source: str = ""
    """Where the number comes from."""


def confirmation_targets(curricula: Mapping[str, Sequence[str]]) -> list[Target]:
    """The targets of the confirmation run (SAC defaults): every region flown by the generated
    curriculum's agent, and the paper's SAC reward beaten on each of its suites (``curricula``: the
    paper curricula's languages, which pick the paper's seen-paths number)."""
    targets = [
        Target("generated", HOLDOUT, "success", 0.95, source="every region"),
        Target("generated", HOLDOUT, "faithful", 0.90, source="every region"),
        Target("generated", "holdout_sides", "success", 0.90, source="every region"),
    ]
    for curriculum, name in (
        ("telugu", SEEN),
        ("telugu", "unseen_telugu"),
        ("multi", SEEN),
        ("multi", "mixed"),
        ("multi", "unseen_multi"),
    ):
        paper = paper_average(name, curricula[curriculum], "sac")
        targets.append(Target(curriculum, name, "reward", paper, above=True, source="the paper's SAC"))
    return targets


def overrides(defaults: dict, params: dict, prefix: str = "") -> list[str]:
    """``key=value`` for each params value where ``params`` differs from ``defaults`` (nested keys
    dotted, values as YAML reads them): what ``dvc exp run -S`` needs to run ``params``."""
    changed = []
    for key, value in params.items():
        name = f"{prefix}{key}"
        before = defaults.get(key) if isinstance(defaults, dict) else None
        if isinstance(value, dict) and isinstance(before, dict):
            changed += overrides(before, value, f"{name}.")
        elif value != before:
            changed.append(f"{name}={json.dumps(value)}")
    return changed


PROTOCOLS = ("confirmation", "paper")


def protocol_command(defaults: dict, protocol: str, seed: int | None = None) -> str:
    """The ``dvc exp run`` command of one run of ``protocol`` (a confirmation seed, or the paper
    protocol's one run) on the ``defaults`` params."""
    if protocol == "confirmation":
        if seed is None:
            raise CompareError(f"a confirmation run needs --seed, one of {', '.join(map(str, CONFIRMATION_SEEDS))}")
        params, name = confirmation_params(defaults, seed), f"confirm-seed{seed}"
    elif protocol == "paper":
        if seed not in (None, PAPER_PROTOCOL_SEED):
            raise CompareError(f"the paper protocol is one run, on seed {PAPER_PROTOCOL_SEED}")
        params, name = paper_protocol_params(defaults), f"paper-protocol-seed{PAPER_PROTOCOL_SEED}"
    else:
        raise CompareError(f"unknown protocol {protocol!r}; valid: {', '.join(PROTOCOLS)}")
    return " ".join(["dvc exp run", *(f"-S '{flag}'" for flag in overrides(defaults, params)), "-n", name])
