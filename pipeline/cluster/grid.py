"""A sweep's grid: every combination of its ``-S KEY=V1,V2`` overrides, one experiment each.

The syntax is ``dvc exp run``'s with Hydra's sweep lists, as ``dvc exp run --queue -S seed=1,2``
takes them: each ``-S`` is one axis, its values separated by commas (``seed=10,11,12``) or drawn from
``range(start, stop[, step])`` (``seed=range(10,15)``); a comma inside brackets, braces or quotes
belongs to the value (``sac.net_arch=[64,64],[256,256]``). Each value is read as YAML, as DVC reads it.
An experiment's name holds the values that vary across the grid and a digest of all its overrides
and targets, so that a second sweep of the same grid finds the experiments it already pushed and a
sweep of another grid never takes them for its own.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import yaml

from pipeline.config.params import PARAMS_FILE, parse_params
from pipeline.core.errors import ParamsError

RANGE = re.compile(r"^range\(\s*(-?\d+)\s*,\s*(-?\d+)\s*(?:,\s*(-?\d+)\s*)?\)$")
NAME_CHARACTERS = re.compile(r"[^A-Za-z0-9._]+")  # what a git ref name (an experiment's name) keeps as it is
PREFIX = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
MAX_NAME = 80  # characters of an experiment's name before its digest
ADD_HINT = "-S +KEY=VALUE adds a key, as dvc exp run -S does (Hydra's override grammar)"


@dataclass(frozen=True)
class Experiment:
    """One cell of the grid: its name and its ``KEY=VALUE`` overrides, in the order of the axes."""

    name: str
    overrides: tuple[str, ...]

    def label(self) -> str:
        return " ".join(self.overrides) or "(params.yaml as committed)"


def axis(override: str) -> tuple[str, list[str]]:
    """``KEY=V1,V2,...`` (or ``KEY=range(a,b)``) as its key and its values' texts."""
    key, equals, text = override.partition("=")
    key = key.strip()
    if not equals or not key or not text.strip():
        raise ParamsError(f"-S {override!r}: an override is KEY=VALUE or KEY=V1,V2,... (such as seed=10,11,12)")
    ranged = RANGE.match(text.strip())
    if ranged:
        start, stop, step = int(ranged[1]), int(ranged[2]), int(ranged[3] or 1)
        values = [str(v) for v in range(start, stop, step)] if step else []
        if not values:
            raise ParamsError(f"-S {override!r}: {text.strip()} has no value")
        return key, values
    return key, _split_values(override, text)


def _split_values(override: str, text: str) -> list[str]:
    """``text`` split at its top-level commas (not inside brackets, braces or quotes)."""
    values, current, depth, quote = [], [], 0, ""
    for character in text:
        if quote:
            quote = "" if character == quote else quote
        elif character in "'\"":
            quote = character
        elif character in "[{(":
            depth += 1
        elif character in "]})":
            depth -= 1
        elif character == "," and depth == 0:
            values.append("".join(current).strip())
            current = []
            continue
        current.append(character)
    values.append("".join(current).strip())
    if depth != 0 or quote or not all(values):
        raise ParamsError(f"-S {override!r}: unbalanced brackets or quotes, or an empty value between commas")
    return values


def grid(overrides: Sequence[str], targets: Sequence[str] = (), prefix: str = "sweep") -> list[Experiment]:
    """Every combination of the axes ``overrides`` give, in the order ``dvc exp run --queue`` queues them
    (the last axis fastest), each named ``<prefix>-<the values that vary>-<digest>``."""
    if not PREFIX.fullmatch(prefix) or ".." in prefix:
        raise ParamsError(
            f"--name {prefix!r}: a name prefix is letters, digits, '.', '_' and '-' (no '..'), a letter or digit first"
        )
    axes = [axis(override) for override in overrides]
    keys = [key for key, _ in axes]
    paths = [key.lstrip("+") for key in keys]
    repeated = sorted({path for path in paths if paths.count(path) > 1})
    if repeated:
        raise ParamsError(f"-S names {', '.join(repeated)} twice: give one -S KEY=V1,V2,... a key")
    varying = {key for key, values in axes if len(values) > 1}
    experiments = []
    for values in itertools.product(*(values for _, values in axes)):
        cell = tuple(f"{key}={value}" for key, value in zip(keys, values, strict=True))
        shown = "-".join(
            f"{key.rpartition('.')[2]}{NAME_CHARACTERS.sub('_', value).strip('_')}"
            for key, value in zip(keys, values, strict=True)
            if key in varying
        )[:MAX_NAME]
        digest = hashlib.sha256(json.dumps([cell, list(targets)]).encode()).hexdigest()[:6]
        experiments.append(Experiment("-".join(filter(None, (prefix, shown, digest))), cell))
    return experiments


def apply_overrides(document: Mapping[str, Any], overrides: Sequence[str]) -> dict:
    """``document`` (params.yaml's content) with each ``KEY=VALUE`` set, the value read as YAML, as
    ``dvc exp run -S`` sets it (Hydra's override grammar): ``KEY=`` overrides a key params.yaml has,
    ``+KEY=`` adds one it has not, ``++KEY=`` does either; the params check then judges the values."""
    applied = copy.deepcopy(dict(document))
    for override in overrides:
        key, _, text = override.partition("=")
        key = key.strip()
        adds, forced = key.startswith("+"), key.startswith("++")
        path = key.lstrip("+")
        *sections, last = path.split(".")
        node = applied
        for depth, section in enumerate(sections):
            if section not in node and not adds:
                raise ParamsError(f"-S {override!r}: params.yaml has no {'.'.join(sections[: depth + 1])}; {ADD_HINT}")
            node = node.setdefault(section, {})
            if not isinstance(node, dict):
                raise ParamsError(f"-S {override!r}: {'.'.join(sections[: depth + 1])} is not a section")
        if last not in node and not adds:
            raise ParamsError(f"-S {override!r}: params.yaml has no {path}; {ADD_HINT}")
        if last in node and adds and not forced:
            raise ParamsError(f"-S {override!r}: params.yaml has {path} already; -S {path}=... overrides it")
        try:
            node[last] = yaml.safe_load(text)
        except yaml.YAMLError as error:
            raise ParamsError(f"-S {override!r}: the value is not valid YAML ({error})") from None
    return applied


def check_experiments(document: Mapping[str, Any], experiments: Sequence[Experiment]) -> None:
    """Every experiment's params pass the pipeline's checks, before any task starts: the first that
    does not is named with the reason."""
    for experiment in experiments:
        try:
            parse_params(apply_overrides(document, experiment.overrides))
        except ParamsError as error:
            message = str(error).removeprefix(f"{PARAMS_FILE}: ")
            raise ParamsError(f"experiment {experiment.name} ({experiment.label()}): {message}") from None
