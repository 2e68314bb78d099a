"""What a run's params ask to fly: each curriculum's evaluation suites with their episode counts, the
holdout's paths, and the routes that every evaluation flies (which the generated curriculum never
trains on). The paths themselves are the paper's, as data (:mod:`pipeline.language.suites`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from pipeline.config.params import EvaluateParams, GenerateParams, HoldoutParams
from pipeline.grid.routes import RouteGenerator
from pipeline.language.lexicon import Lexicon
from pipeline.language.suites import (
    HOLDOUT,
    HOLDOUT_TITLE,
    SEEN,
    SuitePath,
    holdout_language,
    holdout_suite,
    listed_suite_names,
    seen_suite,
    suite,
    suite_title,
    training_routes,
)


def suite_entries(name: str, holdout: HoldoutParams, lexicon: Lexicon | None = None) -> list[SuitePath]:
    """The paths of suite ``name``: its listed ones, or the holdout's routes (``evaluate.holdout``)
    all in its :func:`holdout_language`, the same routes as the holdout suite's, in the same order."""
    language = holdout_language(name)
    if language is None:
        return suite(name, lexicon)
    return holdout_suite([language], holdout.paths, holdout.seed, lexicon)


def evaluation_routes(holdout: HoldoutParams) -> frozenset[tuple[str, ...]]:
    """The route of every path any evaluation flies: the training routes (``seen``), the paper's
    suites and the ``holdout`` suite (``evaluate.holdout``: its paths and seed). A generated
    curriculum never trains on one of them."""
    routes = {tuple(route) for route in training_routes()}
    routes |= {entry.path.regions for name in listed_suite_names() for entry in suite(name)}
    routes |= {entry.path.regions for entry in holdout_suite(["en"], holdout.paths, holdout.seed)}  # any languages
    return frozenset(routes)


def route_generator(settings: GenerateParams, holdout: HoldoutParams) -> RouteGenerator:
    """The generated curriculum's routes: through all nine regions, none an evaluation route."""
    return RouteGenerator(
        excluded=evaluation_routes(holdout),
        min_waypoints=settings.min_waypoints,
        max_waypoints=settings.max_waypoints,
        bottom_sides_weight=settings.bottom_sides_weight,
    )


@dataclass(frozen=True)
class Suite:
    """An evaluation suite as a curriculum's agent flies it: its paths and how many times each."""

    name: str
    title: str
    entries: list[SuitePath]
    episodes: int
    """Episodes per path flown by the agent and by the pilot."""
    ablation_episodes: int
    """Episodes per path flown by each ablation."""
    generated: bool
    """Drawn with its own seed (the holdout suite), not one of the paper's: it has no paper numbers."""


def curriculum_suites(
    languages: Sequence[str], extra: Sequence[str], holdout: HoldoutParams | None = None
) -> dict[str, list[SuitePath]]:
    """``seen`` (the training paths in ``languages``), each suite of listed paths named in ``extra``,
    then, given ``holdout`` (``evaluate.holdout``: its paths and seed), the :func:`holdout_suite` and
    the suites of ``extra`` that write its routes in one language."""
    drawn = [name for name in extra if holdout_language(name) is not None]
    suites = {SEEN: seen_suite(languages), **{name: suite(name) for name in extra if name not in drawn}}
    if holdout is not None:
        # After the holdout, so that the earlier suites keep their paths and episode seeds (the
        # batches of the holdout's last flights can still change).
        suites[HOLDOUT] = holdout_suite(languages, holdout.paths, holdout.seed)
        suites.update({name: suite_entries(name, holdout) for name in drawn})
    return suites


def evaluation_suites(languages: Sequence[str], extra: Sequence[str], settings: EvaluateParams) -> dict[str, Suite]:
    """The :func:`curriculum_suites` an agent trained on ``languages`` flies, each with its episode
    counts from the ``evaluate`` section: the drawn ones (the holdout and its one-language
    rewritings) as many as ``evaluate.holdout.episodes``."""
    holdout = settings.holdout
    suites = {}
    for name, entries in curriculum_suites(languages, extra, holdout).items():
        drawn = name == HOLDOUT or holdout_language(name) is not None
        episodes = holdout.episodes if drawn else settings.episodes
        title = HOLDOUT_TITLE if name == HOLDOUT else suite_title(name)
        ablation_episodes = min(settings.ablation_episodes, episodes) if drawn else settings.ablation_episodes
        suites[name] = Suite(name, title, entries, episodes, ablation_episodes, generated=drawn)
    return suites
