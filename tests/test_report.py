"""The results page's description of how the agents were trained comes from their records."""

import pandas as pd

from pipeline.evaluation.evaluate import diagonal_legs
from pipeline.language.lexicon import parse_instruction
from pipeline.stages.report import away_start_note, pilot_warmup_note, reward_costs


def test_the_page_names_the_curricula_that_started_away_from_the_path_and_the_warm_up():
    records = {
        "telugu": {"away_start": 0.5, "pilot_warmup": {"steps": 20000, "noise": 0.3}},
        "generated": {"pilot_warmup": {"steps": 20000, "noise": 0.3}},
    }
    assert away_start_note(records) == ", training episodes started away from the path: telugu 50%"
    assert pilot_warmup_note(records) == ", the scripted pilot flying the first 20,000 env steps (noise 0.3)"
    assert away_start_note({"generated": {}}) == "" and pilot_warmup_note({"generated": {}}) == ""


def test_the_reward_costs_split_successes_by_whether_their_path_has_a_diagonal_leg():
    straight, diagonal = "top center, middle center, bottom center", "top center, middle left, bottom center"
    assert diagonal_legs(parse_instruction(straight).regions) == 0
    assert diagonal_legs(parse_instruction(diagonal).regions) == 2  # both legs change row and column
    episodes = pd.DataFrame(
        {
            "suite": ["seen"] * 4 + ["holdout"],
            "path": [straight, straight, diagonal, diagonal, straight],
            "success": [True, False, True, True, False],
            "reward_strict": [190.0, -100.0, 100.0, 80.0, -50.0],
            "off_path_steps": [0, 5, 60, 70, 9],
            "steps": [200, 50, 300, 320, 80],
        }
    )
    # The failures count nowhere; a suite without successes has no row. Other costs: 200 - strict reward - off path.
    assert reward_costs("telugu", episodes) == [
        "| telugu | seen | no diagonal leg (1) | 1 | 190.0 | 200 | 0.0 | 10.0 |",
        "| telugu | seen | a diagonal leg (1) | 2 | 90.0 | 310 | 65.0 | 45.0 |",
    ]
