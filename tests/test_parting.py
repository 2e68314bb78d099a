"""The same start under other instructions (pipeline/evaluation/parting.py) and the `same-start` command."""

import gymnasium as gym
import pytest

from pipeline.cli import main
from pipeline.evaluation.evaluate import EpisodeRecord, fly_suites
from pipeline.evaluation.parting import (
    PART_DISTANCE,
    parting_step,
    parting_summary,
    parting_table,
    partings,
    suite_partings,
    summary_table,
)
from pipeline.evaluation.policies import TourPolicy, pilot_policy
from pipeline.lander.episodes import EpisodeResult
from pipeline.language.suites import suite

MIXED = suite("mixed")  # paths 1 and 2 one route in other languages; the other pairs' first targets differ


def test_parting_step_is_the_first_step_more_than_the_distance_apart():
    flight = [(0.0, 10.0 - 0.1 * step) for step in range(50)]
    assert parting_step(flight, flight) is None
    other = [(x + (0.0 if step < 20 else PART_DISTANCE + 0.01), y) for step, (x, y) in enumerate(flight)]
    assert parting_step(flight, other) == 21  # positions after each step: the 21st is the first apart
    assert parting_step(flight, other[:20]) is None  # the other flight ended before they parted


def record(path_number: int, path: str, seed: int, trajectory, success: bool = True, suite="mixed") -> EpisodeRecord:
    result = EpisodeResult(path, seed, 0.0, len(trajectory), success, 3, 3, success, False, trajectory=trajectory)
    return EpisodeRecord(suite, path_number, "agent", 0, result)


def test_pairs_are_told_apart_by_their_first_target_and_one_seed_is_required():
    straight = [(10.0, 12.0 - 0.05 * step) for step in range(100)]
    left = [(10.0 - 0.1 * step, 12.0) for step in range(100)]
    records = [
        record(1, "top center, middle center, bottom center", 7, straight),
        record(2, "top center, middle center, middle left, bottom center", 7, straight),
        record(3, "top center, top left, middle left, bottom center", 7, left, success=False),
        record(4, "ఎగువ కేంద్రం, మధ్య కేంద్రం, దిగువ కేంద్రం", 7, straight),
    ]
    pairs = partings(records)
    assert [(p.paths, p.kind, p.parted) for p in pairs] == [
        ((1, 2), "route_differs_later", False),
        ((1, 3), "first_target_differs", True),
        ((1, 4), "same_route", False),
        ((2, 3), "first_target_differs", True),
        ((2, 4), "route_differs_later", False),
        ((3, 4), "first_target_differs", True),
    ]
    summary = parting_summary(pairs)
    assert summary["first_target_differs"]["pairs"] == 3 and summary["first_target_differs"]["parted_rate"] == 1.0
    assert summary["route_differs_later"]["parted_rate"] == summary["same_route"]["parted_rate"] == 0.0
    assert summary["flights"] == {"flights": 4, "faithful_rate": 0.75}
    with pytest.raises(ValueError, match="2 seeds: not a same_start flight"):
        partings([*records[:2], record(3, "top center, top left, middle left, bottom center", 8, left)])


def fly_mixed_from_one_start(policy) -> list[EpisodeRecord]:
    envs = [gym.make("GuidedLunarLander-v0") for _ in range(len(MIXED))]
    try:
        return fly_suites(envs, policy, {"mixed": MIXED}, 1, 0, "tour", same_start=True)
    finally:
        for env in envs:
            env.close()


def test_a_text_blind_tour_flies_every_instruction_alike_and_the_pilot_parts_them():
    tour = parting_summary(partings(fly_mixed_from_one_start(TourPolicy())))
    assert tour["first_target_differs"]["pairs"] == 5 and tour["first_target_differs"]["parted_rate"] == 0.0
    assert tour["same_route"]["pairs"] == 1 and tour["same_route"]["parted_rate"] == 0.0
    pilot = parting_summary(partings(fly_mixed_from_one_start(pilot_policy)))
    assert pilot["first_target_differs"]["parted_rate"] == 1.0
    assert pilot["first_target_differs"]["median_parting_step"] < 100  # on its way to the first target
    assert pilot["same_route"]["parted_rate"] == 0.0  # it reads the route, not the words
    assert pilot["flights"]["faithful_rate"] == 1.0


def test_same_start_names_the_valid_suites_and_prints_the_table(project_folder, capsys):
    assert main(["same-start", "--curriculum", "telugu", "--suite", "mixed"]) == 2
    assert "its suites: seen, unseen_telugu, holdout" in capsys.readouterr().err
    command = ["same-start", "--curriculum", "multi", "--suite", "mixed", "--episodes", "1", "--condition", "tour"]
    assert main(command) == 0
    out = capsys.readouterr().out
    assert "| first targets differ | 5 | 0% [" in out and "| same route, other words | 1 | 0% [" in out
    assert "faithful success of the 4 flights: 0%" in out


def test_a_suite_of_one_path_has_no_pairs_and_the_table_says_so():
    flight = [(10.0, 12.0)] * 10
    assert parting_table(partings([record(1, "top center, bottom center", 1, flight)])) == (
        "no pairs of flights: the suite has one path"
    )


def test_each_suite_gets_its_own_flat_summary_and_its_table_from_it():
    straight = [(10.0, 12.0 - 0.05 * step) for step in range(100)]
    left = [(10.0 - 0.1 * step, 12.0) for step in range(100)]
    records = [
        record(1, "top center, middle center, bottom center", 7, straight),
        record(2, "top center, top left, middle left, bottom center", 7, left, success=False),
        record(1, "top center, bottom center", 9, straight, suite="seen"),  # one path: no pair
    ]
    summaries = suite_partings(records)
    assert list(summaries) == ["mixed", "seen"]
    mixed = summaries["mixed"]
    assert len(mixed) == 10  # three numbers a kind of pair and the faithful rate: a small metrics file
    assert mixed["first_target_differs_pairs"] == 1 and mixed["first_target_differs_parted_rate"] == 1.0
    assert mixed["first_target_differs_median_parting_step"] == parting_step(straight, left)
    assert mixed["same_route_pairs"] == 0 and mixed["same_route_parted_rate"] is None
    assert mixed["faithful_rate"] == 0.5
    assert summaries["seen"]["first_target_differs_pairs"] == 0 and summaries["seen"]["faithful_rate"] == 1.0
    table = summary_table(mixed)
    assert "| first targets differ | 1 | 100% [21%, 100%] |" in table  # Wilson interval of 1 in 1
    assert "same route" not in table and table.endswith("faithful success of the flights: 50%")
    assert parting_table(partings(records[:2])) == summary_table(mixed, flights=2)  # the command's table
