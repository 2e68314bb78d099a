"""The paper's paths as data: the 9 training routes and the evaluation suites (paper Tables 3-6; docs/design.md).

The paths live in ``data/suites.json``; this module turns them into :class:`~pipeline.lexicon.Instruction`
objects written with the lexicon.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from importlib import resources

from pipeline.lexicon import Instruction, InstructionError, Lexicon, default_lexicon

PAPER_LANGUAGES = ("en", "te", "ta", "ml")


SEEN = "seen"  # the suite of a curriculum's own training paths


@dataclass(frozen=True)
class SuitePath:
    """One evaluation path and the average reward the paper reports for it, per algorithm."""

    path: Instruction
    paper_reward: dict[str, float]
    """Algorithm -> the paper's average reward on this path; empty where the paper gives none."""


@cache
def _document() -> dict:
    source = resources.files("pipeline").joinpath("data/suites.json")
    return json.loads(source.read_text(encoding="utf-8"))


def training_routes() -> tuple[tuple[str, ...], ...]:
    """The 9 training routes of paper Table 6, as region sequences."""
    return tuple(tuple(route) for route in _document()["training_routes"])


def training_paths(languages: Sequence[str], lexicon: Lexicon | None = None) -> list[Instruction]:
    """The training routes written in each of ``languages`` (9 paths per language)."""
    lexicon = lexicon or default_lexicon()
    languages = lexicon.check_languages(languages)
    return [lexicon.make_path(route, lang) for lang in languages for route in training_routes()]


def suite_names() -> tuple[str, ...]:
    """The paper's evaluation suites of unseen and mixed-language paths (``seen`` is per curriculum)."""
    return tuple(_document()["suites"])


def suite_title(name: str) -> str:
    if name == SEEN:
        return "Seen paths (the curriculum's training paths)"
    return _document()["suites"][name]["title"]


def seen_suite(languages: Sequence[str], lexicon: Lexicon | None = None) -> list[SuitePath]:
    """The ``seen`` suite of a curriculum: its training paths (the paper reports no per-path numbers)."""
    return [SuitePath(path=path, paper_reward={}) for path in training_paths(languages, lexicon)]


def paper_average(name: str, languages: Sequence[str], algo: str) -> float | None:
    """The paper's average reward of ``algo`` on suite ``name`` (``seen``: for a curriculum of
    ``languages``); None where the paper gives no number."""
    if name == SEEN:
        return _document()["seen_paper_reward"].get(" ".join(sorted(languages)), {}).get(algo)
    rewards = [entry.paper_reward.get(algo) for entry in suite(name)]
    return None if None in rewards else round(sum(rewards) / len(rewards), 2)


def suite(name: str, lexicon: Lexicon | None = None) -> list[SuitePath]:
    """The paths of evaluation suite ``name`` (one of :func:`suite_names`)."""
    suites = _document()["suites"]
    if name not in suites:
        raise InstructionError(f"unknown suite {name!r}; valid suites: {', '.join(suites)}")
    lexicon = lexicon or default_lexicon()
    return [
        SuitePath(
            path=lexicon.make_path([r for r, _ in entry["waypoints"]], [lang for _, lang in entry["waypoints"]]),
            paper_reward=dict(entry["paper_reward"]),
        )
        for entry in suites[name]["paths"]
    ]


def all_paths(lexicon: Lexicon | None = None) -> dict[str, list[Instruction]]:
    """Every path of the paper by group: the 36 training paths, then each evaluation suite."""
    groups = {"training": training_paths(PAPER_LANGUAGES, lexicon)}
    groups.update({name: [entry.path for entry in suite(name, lexicon)] for name in suite_names()})
    return groups
