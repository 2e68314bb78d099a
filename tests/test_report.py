"""The results page's description of how the agents were trained comes from their records."""

from pipeline.stages.report import away_start_note, pilot_warmup_note


def test_the_page_names_the_curricula_that_started_away_from_the_path_and_the_warm_up():
    records = {
        "telugu": {"away_start": 0.5, "pilot_warmup": {"steps": 20000, "noise": 0.3}},
        "generated": {"pilot_warmup": {"steps": 20000, "noise": 0.3}},
    }
    assert away_start_note(records) == ", training episodes started away from the path: telugu 50%"
    assert pilot_warmup_note(records) == ", the scripted pilot flying the first 20,000 env steps (noise 0.3)"
    assert away_start_note({"generated": {}}) == "" and pilot_warmup_note({"generated": {}}) == ""
