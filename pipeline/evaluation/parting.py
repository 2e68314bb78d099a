"""Whether the instruction is what a policy flies by: the same start, other instructions.

The ``same_start`` check flies every path of a suite from the same env seeds (episode ``e`` of
every path starts as episode ``e`` of the first: the same terrain, the same push at reset;
``fly_suites(..., same_start=True)``), so that two flights differ in their instruction alone. A
policy that ignores the text flies them alike, step for step; one that reads it parts them, and
the sooner, the sooner their paths part. Unlike an ablation, nothing the policy sees is out of the
ordinary: every instruction is one it may be given.

:func:`partings` pairs the flights of each episode: for every two paths of the suite, whether the
two flights came more than :data:`PART_DISTANCE` apart while both flew, and at which step. Pairs
whose first targets differ should part early (the scripted pilot's, on the mixed suite, within 50 steps); pairs
with the same first target only once their routes do; and two instructions of the same route in
other languages (the mixed suite has them) should not part at all: that is the agent reading the
languages as one. ``guided-lander same-start`` prints :func:`parting_table` for a trained agent or
a baseline.
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations

from pipeline.evaluation.evaluate import EpisodeRecord, wilson_interval
from pipeline.language.lexicon import default_lexicon

PART_DISTANCE = 1.0  # world units (15 px): a flight flown twice from one seed is 0 apart; a region is 4.4 high
KINDS = {
    "first_target_differs": "first targets differ",
    "route_differs_later": "same first target, routes differ later",
    "same_route": "same route, other words",
}
"""The kinds of pairs of instructions, with their labels."""
FLAT_KEYS = ("pairs", "parted_rate", "median_parting_step")  # per kind in a metrics file (``flat_summary``)


@dataclass(frozen=True)
class Parting:
    """Two flights from the same start under two instructions."""

    suite: str
    episode: int
    paths: tuple[int, int]
    """The two paths' numbers in their suite."""
    kind: str
    """One of :data:`KINDS`."""
    step: int | None
    """The first step after which the landers were more than :data:`PART_DISTANCE` apart; None: never
    while both flew."""
    faithful: tuple[bool, bool]

    @property
    def parted(self) -> bool:
        return self.step is not None


def parting_step(a: Sequence[tuple[float, float]], b: Sequence[tuple[float, float]]) -> int | None:
    """The first step after which two trajectories (positions after each step) are more than
    :data:`PART_DISTANCE` apart, over the steps both flew; None if they never are."""
    for step, ((xa, ya), (xb, yb)) in enumerate(zip(a, b, strict=False), start=1):  # until the first ends
        if math.hypot(xa - xb, ya - yb) > PART_DISTANCE:
            return step
    return None


def partings(records: Sequence[EpisodeRecord]) -> list[Parting]:
    """Every pair of flights of the same suite and episode, from records flown with ``same_start``."""
    lexicon = default_lexicon()
    flights: dict[tuple[str, int], list[EpisodeRecord]] = defaultdict(list)
    for record in records:
        flights[record.suite, record.episode].append(record)
    pairs = []
    for (suite, episode), group in flights.items():
        seeds = {record.result.seed for record in group}
        if len(seeds) != 1:
            raise ValueError(f"{suite} episode {episode} was flown from {len(seeds)} seeds: not a same_start flight")
        if len(group) < 2:
            continue  # no pair to make
        routes = {record.path_number: lexicon.parse(record.result.path).regions for record in group}  # once each
        for a, b in combinations(group, 2):
            pairs.append(
                Parting(
                    suite,
                    episode,
                    (a.path_number, b.path_number),
                    pair_kind(routes[a.path_number], routes[b.path_number]),
                    parting_step(a.result.trajectory, b.result.trajectory),
                    (a.faithful, b.faithful),
                )
            )
    return pairs


def pair_kind(a: Sequence[str], b: Sequence[str]) -> str:
    """Which of :data:`KINDS` two routes (their regions, top center first) are."""
    if tuple(a) == tuple(b):
        return "same_route"
    return "first_target_differs" if a[1] != b[1] else "route_differs_later"


def parting_summary(pairs: Sequence[Parting]) -> dict[str, dict]:
    """Per kind of pair (:data:`KINDS`): how many, the share that parted with its 95% Wilson interval,
    and the median step of parting; and the flights' faithful rate."""
    summary = {}
    for kind in KINDS:
        group = [pair for pair in pairs if pair.kind == kind]
        steps = [pair.step for pair in group if pair.parted]
        summary[kind] = {
            "pairs": len(group),
            "parted_rate": round(len(steps) / len(group), 4) if group else None,
            "parted_ci95": wilson_interval(len(steps), len(group)) if group else None,
            "median_parting_step": statistics.median(steps) if steps else None,
        }
    flights = {
        (p.suite, p.episode, number): faithful
        for p in pairs
        for number, faithful in zip(p.paths, p.faithful, strict=True)
    }
    summary["flights"] = {
        "flights": len(flights),
        "faithful_rate": round(sum(flights.values()) / len(flights), 4) if flights else None,
    }
    return summary


def suite_partings(records: Sequence[EpisodeRecord]) -> dict[str, dict]:
    """Per suite of records flown with ``same_start``, the :func:`parting_summary` of its pairs of
    flights as :func:`flat_summary`: the ``evaluate`` stage's ``same_start.json``, a DVC metrics
    file. A suite of one path has no pairs, only its flights' faithful rate."""
    by_suite: dict[str, list[EpisodeRecord]] = defaultdict(list)
    for record in records:
        by_suite[record.suite].append(record)
    summaries = {}
    for suite, group in by_suite.items():
        summaries[suite] = flat_summary(parting_summary(partings(group)))
        summaries[suite]["faithful_rate"] = round(sum(record.faithful for record in group) / len(group), 4)
    return summaries


def flat_summary(summary: dict[str, dict]) -> dict:
    """:func:`parting_summary` in one level of keys, three numbers a kind of pair (``<kind>_pairs``,
    ``<kind>_parted_rate``, ``<kind>_median_parting_step``) and the flights' ``faithful_rate``: a
    suite's ten numbers in a metrics file (its interval follows from the first two)."""
    flat = {f"{kind}_{key}": summary[kind][key] for kind in KINDS for key in FLAT_KEYS}
    flat["faithful_rate"] = summary["flights"]["faithful_rate"]
    return flat


def parting_table(pairs: Sequence[Parting]) -> str:
    """:func:`parting_summary` as a markdown table."""
    if not pairs:
        return "no pairs of flights: the suite has one path"
    summary = parting_summary(pairs)
    return summary_table(flat_summary(summary), summary["flights"]["flights"])


def summary_table(flat: dict, flights: int | None = None) -> str:
    """A :func:`flat_summary` (a suite of ``same_start.json``) as a markdown table, each share of
    pairs parted with its 95% Wilson interval; ``flights``: how many flights, for the last line."""
    lines = ["| pairs of flights | pairs | parted | median step of parting |", "|---|---:|---:|---:|"]
    for kind, label in KINDS.items():
        pairs = flat[f"{kind}_pairs"]
        if not pairs:
            continue
        parted_rate = flat[f"{kind}_parted_rate"]
        low, high = wilson_interval(round(parted_rate * pairs), pairs)  # the rate has 4 decimals: exact
        step = flat[f"{kind}_median_parting_step"]
        lines.append(
            f"| {label} | {pairs} | {parted_rate:.0%} [{low:.0%}, {high:.0%}] | "
            f"{'-' if step is None else f'{step:g}'} |"
        )
    counted = "" if flights is None else f" {flights}"
    lines += ["", f"faithful success of the{counted} flights: {flat['faithful_rate']:.0%}"]
    return "\n".join(lines)
