"""The paper's paths as data: the 9 training routes and the evaluation suites (paper Tables 3-6; docs/design.md).

The paths live in ``language/suites.json``; this module turns them into :class:`~pipeline.language.lexicon.Instruction`
objects written with the lexicon.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from importlib import resources

import numpy as np

from pipeline.grid.regions import BOTTOM_SIDES
from pipeline.grid.routes import draw_routes
from pipeline.language.lexicon import Instruction, InstructionError, Lexicon, default_lexicon

PAPER_LANGUAGES = ("en", "te", "ta", "ml")


SEEN = "seen"  # the suite of a curriculum's own training paths


@dataclass(frozen=True)
class SuitePath:
    """One evaluation path and the average reward the paper reports for it, per algorithm."""

    path: Instruction
    paper_published: dict[str, float]
    """Algorithm -> the paper's average reward on this path; empty where the paper gives none."""


@cache
def _document() -> dict:
    source = resources.files("pipeline").joinpath("language/suites.json")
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
    """The evaluation suites ``evaluate.suites`` may list (``seen`` is per curriculum): the paper's
    suites of unseen and mixed-language paths, the zero-shot ones, and those of the holdout's routes
    in one language (:func:`holdout_language`)."""
    return tuple(_document()["suites"])


def listed_suite_names() -> tuple[str, ...]:
    """The suites whose paths ``language/suites.json`` lists (the rest are drawn with the holdout)."""
    return tuple(name for name in suite_names() if holdout_language(name) is None)


def holdout_language(name: str) -> str | None:
    """The language suite ``name`` writes the holdout's routes in (``holdout_kannada``: ``kn``), every
    waypoint in it; None for a suite of listed paths."""
    return _document()["suites"].get(name, {}).get("holdout_language")


def suite_title(name: str) -> str:
    if name == SEEN:
        return "Seen paths (the curriculum's training paths)"
    return _document()["suites"][name]["title"]


def seen_suite(languages: Sequence[str], lexicon: Lexicon | None = None) -> list[SuitePath]:
    """The ``seen`` suite of a curriculum: its training paths (the paper reports no per-path numbers)."""
    return [SuitePath(path=path, paper_published={}) for path in training_paths(languages, lexicon)]


def paper_average(name: str, languages: Sequence[str], algo: str) -> float | None:
    """The paper's average reward of ``algo`` on suite ``name`` (``seen``: for a curriculum of
    ``languages``); None where the paper gives no number."""
    if name == SEEN:
        return _document()["seen_paper_reward"].get(" ".join(sorted(languages)), {}).get(algo)
    rewards = [entry.paper_published.get(algo) for entry in suite(name)]
    return None if None in rewards else round(sum(rewards) / len(rewards), 2)


def suite_languages(name: str) -> tuple[str, ...]:
    """The languages the paths of evaluation suite ``name`` are written in."""
    if holdout_language(name) is not None:
        return (holdout_language(name),)
    return tuple(dict.fromkeys(language for entry in suite(name) for language in entry.path.languages))


def suite(name: str, lexicon: Lexicon | None = None) -> list[SuitePath]:
    """The paths of evaluation suite ``name`` (one of :func:`listed_suite_names`)."""
    suites = _document()["suites"]
    if name not in suites:
        raise InstructionError(f"unknown suite {name!r}; valid suites: {', '.join(suites)}")
    if holdout_language(name) is not None:
        raise InstructionError(f"suite {name!r} is the holdout's routes, drawn with evaluate.holdout (suite_entries)")
    lexicon = lexicon or default_lexicon()
    return [
        SuitePath(
            path=lexicon.make_path([r for r, _ in entry["waypoints"]], [lang for _, lang in entry["waypoints"]]),
            paper_published=dict(entry["paper_reward"]),
        )
        for entry in suites[name]["paths"]
    ]


def all_paths(lexicon: Lexicon | None = None) -> dict[str, list[Instruction]]:
    """Every path of the paper by group: the 36 training paths, then each evaluation suite."""
    groups = {"training": training_paths(PAPER_LANGUAGES, lexicon)}
    groups.update({name: [entry.path for entry in suite(name, lexicon)] for name in listed_suite_names()})
    return groups


HOLDOUT = "holdout"  # the generated suite
HOLDOUT_TITLE = "Holdout: generated paths, none of the paper's"


def through_bottom_sides(route: Sequence[str]) -> bool:
    """The route visits bottom left or bottom right: the regions no paper path visits, reported apart."""
    return any(region in BOTTOM_SIDES for region in route)


def holdout_suite(languages: Sequence[str], count: int, seed: int, lexicon: Lexicon | None = None) -> list[SuitePath]:
    """``count`` generated paths (``pipeline.grid.routes``: 3 to 8 waypoints, at least half of them flying
    upward or revisiting a region) through all nine regions, none a training route or a path
    of the paper's suites, each waypoint in a language drawn from ``languages``. ``seed`` is the
    suite's own (``evaluate.holdout.seed``), not the pipeline's: every seed's agents fly the same paths."""
    lexicon = lexicon or default_lexicon()
    languages = lexicon.check_languages(languages)
    excluded = [
        *training_routes(),
        *(entry.path.regions for name in listed_suite_names() for entry in suite(name, lexicon)),
    ]
    routes = draw_routes(count, seed, excluded=excluded)
    rng = np.random.default_rng([seed, 1])  # the languages apart from the routes: same routes for every curriculum
    return [
        SuitePath(lexicon.make_path(route, [languages[i] for i in rng.integers(len(languages), size=len(route))]), {})
        for route in routes
    ]
