import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import ROOT

from pipeline.cli import main
from pipeline.results.runs import EMBEDDING_METRICS, CompareError, evaluated_runs, runs_by_algo, select_runs
from pipeline.results.statistics import mean_interval
from pipeline.results.summaries import per_path_summary, summary_document
from pipeline.results.tables import averages_markdown, comparison_markdown, summary_markdown


def metrics(reward: float, success: float, paper: float) -> dict:
    return {
        "reward": reward,
        "reward_std": 1.0,
        "reward_strict": reward - 20,
        "success_rate": success,
        "completion": 1.0,
        "landing_rate": 1.0,
        "mean_length": 300.0,
        "episodes": 50,
        "paper_published": paper,
        "paths": {
            str(n): {"reward": reward + n, "reward_strict": reward + n - 20, "success_rate": success}
            for n in range(1, 6)
        },
    }


def run(name: str, algo: str, reward: float, success: float) -> dict:
    return {
        "rev": f"{name}-rev",
        "name": name,
        "data": {
            "rev": f"{name}-rev",
            "params": {"params.yaml": {"data": {"algo": algo, "curricula": {"telugu": {"languages": ["te"]}}}}},
            "metrics": {
                "reports/eval/telugu/metrics.json": {
                    "data": {"seen": metrics(reward, success, 192.94), "unseen_telugu": metrics(reward, success, 183.2)}
                },
                "reports/embeddings/metrics.json": {"data": {"pair_accuracy": 0.98}},
            },
        },
    }


# The shape of `dvc exp show --json` (DVC 3): the workspace, then each commit with its experiments.
DOCUMENT = [
    {**run("workspace", "sac", 150.0, 0.9), "name": None, "rev": "workspace"},
    {
        **run("main", "sac", 140.0, 0.8),
        "experiments": [
            {"revs": [run("exp-ppo", "ppo", -50.0, 0.1)], "executor": None, "name": "exp-ppo"},
            {"revs": [run("exp-ddpg", "ddpg", -200.0, 0.0)], "executor": None, "name": "exp-ddpg"},
            {"revs": [run("exp-ppo-older", "ppo", -300.0, 0.0)], "executor": None, "name": "exp-ppo-older"},
        ],
    },
]


def test_the_first_run_per_algorithm_is_chosen():
    chosen = runs_by_algo(DOCUMENT)
    assert {algo: name for algo, (name, _, _) in chosen.items()} == {
        "sac": "workspace",
        "ppo": "exp-ppo",
        "ddpg": "exp-ddpg",
    }


def test_averages_table_has_one_row_per_curriculum_and_suite():
    markdown = averages_markdown(DOCUMENT)
    rows = [line for line in markdown.splitlines() if line.startswith("| telugu")]
    assert rows == [
        "| telugu | seen | 150.0 / 130.0 (90%) | 192.94 | -50.0 / -70.0 (10%) | 192.94 | -200.0 / -220.0 (0%) "
        "| 192.94 |",
        "| telugu | unseen_telugu | 150.0 / 130.0 (90%) | 183.2 | -50.0 / -70.0 (10%) | 183.2 | -200.0 / -220.0 (0%) "
        "| 183.2 |",
    ]


def test_a_run_made_before_the_two_readings_shows_its_strict_reward_alone():
    old = {key: value for key, value in metrics(150.0, 0.9, 192.94).items() if key != "reward_strict"}
    old["paper_reward"] = old.pop("paper_published")
    old["paths"] = {"1": {"reward": 151.0, "success_rate": 0.9}}
    document = [run("old", "sac", 0.0, 0.0)]
    document[0]["data"]["metrics"]["reports/eval/telugu/metrics.json"]["data"] = {"seen": old}
    read = evaluated_runs(document)[0][1]["telugu"]["seen"]
    assert "reward" not in read and read["reward_strict"] == 150.0 and read["paper_published"] == 192.94
    assert read["paths"]["1"] == {"reward_strict": 151.0, "success_rate": 0.9}
    assert "| telugu | seen | – / 150.0 (90%) | 192.94 |" in averages_markdown(document)


def test_queued_running_and_failed_experiments_are_skipped():
    # They carry the baseline's committed metrics files, which are not theirs.
    document = [
        {
            **run("main", "sac", 140.0, 0.8),
            "experiments": [
                {"revs": [run(f"exp-{state}", "ddpg", 1.0, 1.0)], "executor": {"state": state}, "name": f"exp-{state}"}
                for state in ("queued", "running", "failed")
            ]
            + [{"revs": [run("exp-done", "ddpg", -200.0, 0.0)], "executor": {"state": "success"}, "name": "exp-done"}],
        },
    ]
    assert runs_by_algo(document)["ddpg"][0] == "exp-done"


def test_comparison_tables_put_sac_ppo_ddpg_side_by_side_with_the_paper():
    markdown = comparison_markdown(DOCUMENT)
    assert "SAC ours | SAC paper | PPO ours | PPO paper | DDPG ours | DDPG paper" in markdown
    table_3 = markdown.split("Unseen paths, Telugu (paper Table 3)")[1]
    first = next(line for line in table_3.splitlines() if line.startswith("| 1 |"))
    # Path 1 of Table 3 in Telugu script, ours (reward + path number in the made-up metrics) and the paper's.
    assert "ఎగువ కేంద్రం, మధ్య కుడి, ఎగువ కుడి" in first
    assert "151.0 / 131.0 (90%) | 181" in first and "-49.0 / -69.0 (10%) | -418.5" in first
    assert "-199.0 / -219.0 (0%) | -180.5" in first
    average = next(line for line in table_3.splitlines() if "**average**" in line)
    assert "150.0 / 130.0 (90%) | 183.2" in average
    seen = markdown.split("Seen paths")[1]
    assert "ఎగువ కేంద్రం, మధ్య కేంద్రం, దిగువ కేంద్రం" in seen  # training path 1 in Telugu


def seeded_runs(values: list[tuple[float, float]]) -> list[dict]:
    runs = [run(f"exp-seed{seed}", "sac", reward, success) for seed, (reward, success) in enumerate(values)]
    for seed, entry in enumerate(runs):
        entry["data"]["params"]["params.yaml"]["data"]["seed"] = seed
        for name in ("seen", "unseen_telugu"):
            entry["data"]["metrics"]["reports/eval/telugu/metrics.json"]["data"][name]["faithful_rate"] = 0.5
        pilot = {"seen": metrics(10.0, 1.0, None), "unseen_telugu": metrics(10.0, 1.0, None)}
        entry["data"]["metrics"]["reports/eval/telugu/pilot.json"] = {"data": pilot}
        blind = {"seen": metrics(-100.0, 0.0, None), "unseen_telugu": metrics(-100.0, 0.1 * seed, None)}
        entry["data"]["metrics"]["reports/eval/telugu/ablations/text_zeroed.json"] = {"data": blind}
        embeddings = {"pair_accuracy": 0.95 + 0.01 * seed, "pair_roc_auc": 0.99, "retrieval_top1": {"te": 1.0}}
        entry["data"]["metrics"]["reports/embeddings/metrics.json"] = {"data": embeddings}
    return runs


def test_results_across_seeds_get_a_bootstrap_interval_and_every_seeds_value():
    runs = seeded_runs([(100.0, 0.8), (200.0, 1.0), (150.0, 0.9), (120.0, 0.7), (180.0, 0.6)])
    summary = summary_document(runs)
    entry = summary["sac"]["telugu"]["unseen_telugu"]
    assert entry["seeds"] == [0, 1, 2, 3, 4] and entry["episodes"] == 250
    assert entry["success"]["mean"] == 0.8 and entry["success"]["per_seed"] == [0.8, 1.0, 0.9, 0.7, 0.6]
    low, high = entry["success"]["ci95"]
    assert 0.6 <= low < 0.8 < high <= 1.0
    assert entry["faithful"] == {"mean": 0.5, "ci95": [0.5, 0.5], "per_seed": [0.5] * 5}
    assert entry["reward"]["mean"] == 150.0
    assert summary["sac"]["pilot"]["telugu"]["seen"]["success"]["mean"] == 1.0
    zeroed = summary["sac"]["ablations"]["text_zeroed"]["telugu"]["unseen_telugu"]["success"]
    assert zeroed["per_seed"] == [0.0, 0.1, 0.2, 0.3, 0.4]
    assert summary_document(runs[::-1]) == summary  # seeds in order, whatever the document's
    row = next(line for line in summary_markdown(summary).splitlines() if "| unseen_telugu |" in line)
    # faithful first, then success
    faithful, success = "50% [50%, 50%]", f"80% [{low:.0%}, {high:.0%}]"
    assert row.startswith(f"| sac | telugu | unseen_telugu | 0, 1, 2, 3, 4 | {faithful} | {success} |")
    assert row.endswith("| 100% [100%, 100%] | – | – |")  # the pilot; no tour in these runs
    encoders = summary["encoders"]
    assert encoders["seeds"] == [0, 1, 2, 3, 4] and set(encoders) == {"seeds", "pair_accuracy", "pair_roc_auc"}
    assert encoders["pair_accuracy"]["per_seed"] == [0.95, 0.96, 0.97, 0.98, 0.99]
    low, high = encoders["pair_accuracy"]["ci95"]
    assert f"| 0, 1, 2, 3, 4 | 0.970 [{low:.3f}, {high:.3f}] | 0.990 [0.990, 0.990] |" in summary_markdown(summary)


def test_the_bootstrap_interval_is_scipys_and_none_for_one_seed():
    assert mean_interval([0.7]) == {"mean": 0.7, "ci95": None, "per_seed": [0.7]}
    wide, narrow = mean_interval([0.0, 1.0, 0.5, 0.2, 0.9]), mean_interval([0.5, 0.52, 0.48, 0.5, 0.51])
    assert wide["ci95"][1] - wide["ci95"][0] > 5 * (narrow["ci95"][1] - narrow["ci95"][0])
    assert mean_interval([0.0, 1.0, 0.5, 0.2, 0.9]) == wide  # a fixed resampling seed


def test_seed_summary_leaves_out_runs_with_other_settings():
    runs = seeded_runs([(100.0, 1.0), (200.0, 1.0), (300.0, 1.0)])
    runs[2]["data"]["params"]["params.yaml"]["data"]["training"] = {"shaping": 0}
    summary = summary_document(runs)
    assert summary["sac"]["telugu"]["unseen_telugu"]["seeds"] == [0, 1]
    assert summary["left_out"] == ["exp-seed2"]
    assert summary["encoders"]["seeds"] == [0, 1]
    assert "Left out, their params differ in more than the seed: exp-seed2." in summary_markdown(summary)


def test_seed_summary_ignores_the_other_algorithms_sections():
    # The stages read only the selected algorithm's section (`${algo}` in dvc.yaml): retuning PPO
    # leaves SAC's seeds one setting.
    runs = seeded_runs([(100.0, 1.0), (200.0, 1.0), (300.0, 1.0)])
    runs[2]["data"]["params"]["params.yaml"]["data"]["ppo"] = {"n_envs": 8}
    summary = summary_document(runs)
    assert summary["sac"]["telugu"]["unseen_telugu"]["seeds"] == [0, 1, 2] and "left_out" not in summary
    runs[2]["data"]["params"]["params.yaml"]["data"]["sac"] = {"n_envs": 8}
    assert summary_document(runs)["left_out"] == ["exp-seed2"]


def trial_document() -> list[dict]:
    """A commit whose own run has the default params, and a trial queued on it: three seeds with
    ``training.pilot_steps`` changed, named ``trial-seed<s>``, beside an unrelated experiment."""
    trial = seeded_runs([(100.0, 1.0), (200.0, 0.5), (300.0, 0.75)])
    for entry in trial:
        entry["name"] = entry["name"].replace("exp-", "trial-")
        entry["data"]["params"]["params.yaml"]["data"]["training"] = {"pilot_steps": 20000}
    baseline, other = seeded_runs([(-50.0, 0.0), (1.0, 1.0)])
    other["name"] = "other"
    baseline["data"]["metrics"]["reports/embeddings/metrics.json"] = {"data": {"pair_accuracy": 0.9}}
    return [
        {**baseline, "name": None, "rev": "workspace"},
        {
            **baseline,
            "name": "main",
            "experiments": [{"revs": [e], "executor": None, "name": e["name"]} for e in [*trial, other]],
        },
    ]


def test_a_trial_is_summarized_without_the_commit_it_was_queued_on():
    document = trial_document()
    # Unselected, the commit's own run (seed 0, other params) is the reference: the trial is left out.
    assert summary_document(document)["left_out"] == ["trial-seed0", "trial-seed1", "trial-seed2"]
    summary = summary_document(select_runs(document, "trial-seed*"))
    assert "left_out" not in summary
    assert summary["sac"]["telugu"]["seen"]["success"]["per_seed"] == [1.0, 0.5, 0.75]
    assert summary["encoders"]["seeds"] == [0, 1, 2]
    with pytest.raises(CompareError, match=r"named like 'pilot\*'; finished: other, trial-seed0"):
        select_runs(document, "pilot*")


def test_metrics_an_experiment_did_not_rebuild_are_not_taken_for_its_own():
    document = trial_document()
    multi = {"reports/eval/multi/metrics.json": {"data": {"seen": metrics(5.0, 0.5, 187.19)}}}
    document[1]["data"]["metrics"].update(multi)  # the commit's own run evaluated multi too
    trials = [run["revs"][0] for run in document[1]["experiments"]]
    for entry in trials:
        entry["data"]["metrics"].update(multi)  # `dvc exp show` shows the baseline's file
    trials[0]["data"]["metrics"]["reports/eval/multi/metrics.json"] = {"data": {"seen": metrics(7.0, 0.7, 187.19)}}
    summary = summary_document(select_runs(document, "trial-*"))
    assert summary["sac"]["multi"]["seen"]["seeds"] == [0]  # the one trial that evaluated multi itself
    assert summary["sac"]["telugu"]["seen"]["seeds"] == [0, 1, 2]
    # The pilot flies the same episodes for the same seed: equal to the baseline's, and the trial's own.
    assert summary["sac"]["pilot"]["telugu"]["seen"]["seeds"] == [0, 1, 2]


def test_compare_selects_experiments_by_name(tmp_path, capsys):
    file = tmp_path / "exp.json"
    file.write_text(json.dumps(trial_document()), encoding="utf-8")
    saved = tmp_path / "trial.json"
    assert main(["compare", "--seeds", "--input", str(file), "--experiments", "trial-*", "--save", str(saved)]) == 0
    out = capsys.readouterr().out
    assert "| sac | telugu | seen | 0, 1, 2 | 50% [50%, 50%] | 75% [" in out and "Left out" not in out
    assert main(["compare", "--seeds", "--input", str(saved)]) == 0
    assert capsys.readouterr().out == out
    assert main(["compare", "--seeds", "--input", str(saved), "--experiments", "trial-seed[01]"]) == 0
    assert "| sac | telugu | seen | 0, 1 |" in capsys.readouterr().out
    assert main(["compare", "--seeds", "--input", str(file), "--experiments", "nothing*"]) == 2
    assert "no finished experiment is named like 'nothing*'" in capsys.readouterr().err


def test_compare_seeds_writes_the_summary_file(tmp_path, capsys):
    file, out = tmp_path / "exp.json", tmp_path / "summary.json"
    file.write_text(json.dumps(seeded_runs([(100.0, 1.0), (200.0, 0.5)])), encoding="utf-8")
    assert main(["compare", "--seeds", "--input", str(file), "--summary", str(out)]) == 0
    assert json.loads(out.read_text())["sac"]["telugu"]["seen"]["seeds"] == [0, 1]
    assert "| sac | telugu | seen | 0, 1 |" in capsys.readouterr().out


def test_compare_takes_the_runs_of_several_input_files_together(tmp_path, capsys):
    seeds, other = tmp_path / "seeds.json", tmp_path / "ppo.json"
    seeds.write_text(json.dumps(seeded_runs([(100.0, 1.0), (200.0, 0.5)])), encoding="utf-8")
    ppo = run("ppo-seed0", "ppo", 50.0, 0.25)
    ppo["data"]["params"]["params.yaml"]["data"]["seed"] = 0
    other.write_text(json.dumps([ppo]), encoding="utf-8")
    out = tmp_path / "summary.json"
    assert main(["compare", "--seeds", "--input", str(seeds), "--input", str(other), "--summary", str(out)]) == 0
    summary = json.loads(out.read_text())
    assert summary["sac"]["telugu"]["seen"]["seeds"] == [0, 1]
    assert summary["ppo"]["telugu"]["seen"]["success"]["per_seed"] == [0.25]
    assert "| ppo | telugu | seen |" in capsys.readouterr().out


def test_a_document_without_evaluations_is_a_clear_error():
    empty = [{"rev": "workspace", "name": None, "data": {"params": {}, "metrics": {}}}]
    with pytest.raises(CompareError, match="evaluation metrics"):
        comparison_markdown(empty)


def test_compare_command_reads_a_saved_document(tmp_path, capsys):
    file = tmp_path / "exp.json"
    file.write_text(json.dumps(DOCUMENT), encoding="utf-8")
    assert main(["compare", "--input", str(file)]) == 0
    assert "DDPG = `exp-ddpg`" in capsys.readouterr().out


def test_fly_with_a_bad_instruction_exits_2_with_the_parsers_message(capsys):
    assert main(["fly", "top center, middle centre, bottom center"]) == 2
    err = capsys.readouterr().err
    assert "unknown waypoint 'middle centre'" in err and "middle center" in err and "Traceback" not in err


def test_fly_without_a_trained_agent_names_the_stage(project_folder, capsys):
    assert main(["fly", "top center, middle center, bottom center", "--curriculum", "telugu"]) == 2
    err = capsys.readouterr().err
    assert "dvc repro train_agent" in err and "Traceback" not in err


def test_fly_with_a_damaged_agent_is_a_set_up_error(project_folder, capsys):
    agent = project_folder / "models/agents/generated"  # the curriculum `fly` takes by default
    agent.mkdir(parents=True)
    (agent / "model.zip").write_bytes(b"not a zip")
    (agent / "agent.json").write_text("{truncated", encoding="utf-8")
    assert main(["fly", "top center, middle center, bottom center"]) == 2
    err = capsys.readouterr().err
    assert "cannot load your own run's agent (models/agents/generated)" in err and "dvc repro train_agent" in err


@pytest.mark.parametrize("curriculum", ["kannada", "../../etc", "/tmp/agent"])
def test_fly_takes_only_a_curriculum_of_the_params(project_folder, capsys, curriculum):
    assert main(["fly", "top center, middle center, bottom center", "--curriculum", curriculum]) == 2
    assert "curricula (params.yaml, shipped agents): generated, multi, telugu" in capsys.readouterr().err


def test_fly_checks_the_gif_path_before_flying(project_folder, capsys):
    code = main(["fly", "top center, middle center, bottom center", "--gif", "/no/such/folder/flight.gif"])
    assert code == 2 and "not a writable folder" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv", [["bench", "env", "--steps", "0"], ["bench", "env", "--rounds", "-1"], ["pilot", "--seeds", "0"]]
)
def test_counts_below_one_are_refused(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2 and "must be an integer >= 1" in capsys.readouterr().err


def test_compare_on_a_missing_or_invalid_file_is_a_clear_error(tmp_path, capsys):
    assert main(["compare", "--input", str(tmp_path / "missing.json")]) == 2
    (tmp_path / "bad.json").write_text("{", encoding="utf-8")
    assert main(["compare", "--input", str(tmp_path / "bad.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("cannot read") == 2 and "Traceback" not in err


def test_fly_help_explains_the_instruction(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["fly", "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert "commas" in out and "--gif" in out and "--curriculum" in out


def test_fly_uses_the_shipped_agent_when_there_is_no_own_run(project_folder, capsys):
    shutil.copytree(ROOT / "models/shipped", project_folder / "models/shipped")
    gif = project_folder / "flight.gif"
    code = main(["fly", "top center, middle left, bottom center", "--curriculum", "telugu", "--gif", str(gif)])
    out = capsys.readouterr().out
    outcomes = ("success: every waypoint", "crashed", "time limit", "came to rest")
    assert code == (0 if outcomes[0] in out else 1) and any(outcome in out for outcome in outcomes)
    assert "using the shipped reference agent (models/shipped/telugu)" in out
    assert gif.stat().st_size > 0


KANNADA_INSTRUCTION = "ಮೇಲಿನ ಕೇಂದ್ರ, ಮಧ್ಯ ಎಡ, ಕೆಳಗಿನ ಕೇಂದ್ರ"  # top center, middle left, bottom center


def test_fly_takes_the_zero_shot_reference_for_a_language_the_default_encoders_never_learned(project_folder, capsys):
    from pipeline.cli import ZERO_SHOT

    shutil.copytree(ROOT / "models/shipped", project_folder / "models/shipped")
    shutil.copytree(ROOT / ZERO_SHOT, project_folder / ZERO_SHOT)
    code = main(["fly", KANNADA_INSTRUCTION])
    out = capsys.readouterr().out
    assert code == (0 if "success: every waypoint" in out else 1)
    assert "the generated agent's encoders never learned Kannada" in out
    assert "using the shipped reference agent (models/zero_shot/kn/multi)" in out
    assert "zero-shot: the multi agent never trained on Kannada" in out
    assert "reached ಮಧ್ಯ ಎಡ (middle left, kn)" in out  # the agent reads the Kannada phrase, not a blank


def test_a_chosen_curriculum_that_cannot_read_the_language_names_the_zero_shot_reference(project_folder, capsys):
    from pipeline.cli import ZERO_SHOT

    shutil.copytree(ROOT / "models/shipped", project_folder / "models/shipped")
    assert main(["fly", KANNADA_INSTRUCTION, "--curriculum", "telugu"]) == 2
    assert "--curriculum multi" not in capsys.readouterr().err  # no zero-shot reference here
    shutil.copytree(ROOT / ZERO_SHOT, project_folder / ZERO_SHOT)
    assert main(["fly", KANNADA_INSTRUCTION, "--curriculum", "telugu"]) == 2
    err = capsys.readouterr().err
    assert "the encoders never learned Kannada (kn)" in err and "zero-shot reference agent: --curriculum multi" in err


def test_a_damaged_zero_shot_manifest_is_a_set_up_error(project_folder, capsys):
    from pipeline.cli import ZERO_SHOT

    shutil.copytree(ROOT / ZERO_SHOT, project_folder / ZERO_SHOT)
    (project_folder / ZERO_SHOT / "kn" / "shipped.json").write_text("{", encoding="utf-8")
    assert main(["fly", KANNADA_INSTRUCTION]) == 2
    err = capsys.readouterr().err
    assert "cannot read the shipped agents' manifests" in err and "Traceback" not in err


def test_an_own_run_takes_precedence_over_the_shipped_agent(project_folder):
    from pipeline.training.shipped import agent_source

    shutil.copytree(ROOT / "models/shipped", project_folder / "models/shipped")
    assert agent_source("multi").shipped
    own = project_folder / "models/agents/multi"
    own.mkdir(parents=True)
    (own / "model.zip").write_bytes(b"")
    source = agent_source("multi")
    assert not source.shipped and source.agent_dir.as_posix() == "models/agents/multi"
    assert source.encoder_dir.as_posix() == "models/encoders"


def test_fly_warns_of_regions_and_legs_the_agents_curriculum_never_trains():
    from pipeline.evaluation.flight import trained_legs, untrained_parts
    from pipeline.language.lexicon import default_lexicon

    lexicon = default_lexicon()
    corner = lexicon.parse("top center, middle left, bottom left, bottom center")
    paper = {"generated": None, "away_start": 0.5}
    untrained = ["bottom left", "middle left -> bottom left", "bottom left -> bottom center"]
    assert untrained_parts(paper, corner) == untrained
    assert untrained_parts({"generated": {"min_waypoints": 3}}, corner) == []
    seen = lexicon.parse("top center, middle center, bottom center")
    assert untrained_parts(paper, seen) == []
    # an away start trains upward legs; without it, only the nine routes' own legs
    upward = lexicon.parse("top center, middle left, top left, middle left, bottom center")
    assert untrained_parts(paper, upward) == []
    assert "middle left -> top left" in untrained_parts({"generated": None, "away_start": 0.0}, upward)
    assert ("bottom left", "bottom center") in trained_legs({"generated": {}})


def paths_folder(root, label: str, faithful: list[float], paths: list[str] | None = None, sides=None):
    """A run's reports/eval folder with one curriculum's paths.csv (the columns compare reads; with
    ``sides``, whether each path goes through bottom left or right)."""
    import pandas as pd

    folder = root / label
    (folder / "telugu").mkdir(parents=True)
    paths = paths or [f"path {i}" for i in range(len(faithful))]
    success = [min(1.0, f + 0.1) for f in faithful]
    rows = pd.DataFrame({"suite": "holdout", "path": paths, "faithful_rate": faithful, "success_rate": success})
    if sides is not None:
        rows["through_bottom_sides"] = sides
    rows.to_csv(folder / "telugu" / "paths.csv", index=False)
    return folder


def test_the_stratified_bootstrap_resamples_seeds_within_each_path():
    import numpy as np

    from pipeline.results.statistics import stratified_estimates

    scores = np.array([[1.0, 0.0, 0.5, 1.0], [0.8, 0.2, 0.5, 1.0], [0.6, 0.0, 0.5, 0.9]])
    estimate = stratified_estimates(scores, resamples=2000)
    assert estimate["mean"] == pytest.approx(scores.mean(), abs=1e-4)
    assert estimate["iqm"] == pytest.approx(np.sort(scores.ravel())[3:9].mean(), abs=1e-4)  # the middle half
    assert estimate["per_seed"] == [pytest.approx(v, abs=1e-4) for v in scores.mean(axis=1)]
    low, high = estimate["mean_ci95"]
    assert low < estimate["mean"] < high
    # Within a path the seeds are resampled, never mixed across paths: path 2's 0.5 in every
    # resample, so the interval stays inside what any path-wise resample can give.
    lows = np.sort(scores, axis=0)[0].mean()
    highs = np.sort(scores, axis=0)[-1].mean()
    assert lows <= low and high <= highs
    assert stratified_estimates(scores, resamples=2000) == estimate  # a fixed resampling seed
    one = stratified_estimates(scores[:1])
    assert one["mean_ci95"] is None and one["iqm_ci95"] is None


def test_compare_per_path_summarizes_runs_and_refuses_other_paths(tmp_path, capsys):
    a = paths_folder(tmp_path, "seed5", [1.0, 0.5, 0.0])
    b = paths_folder(tmp_path, "seed6", [0.9, 0.7, 0.1])
    out = tmp_path / "summary.json"
    assert main(["compare", "--per-path", str(a), str(b), "--summary", str(out)]) == 0
    summary = json.loads(out.read_text())
    entry = summary["telugu"]["holdout"]
    assert entry["paths"] == 3 and entry["faithful"]["per_seed"] == [0.5, pytest.approx(0.5667, abs=1e-4)]
    assert "| telugu | holdout | 3 |" in capsys.readouterr().out
    assert summary["machines"] == {str(a): None, str(b): None}
    assert "same_start_parted" not in entry  # no same_start.json in these runs
    other = paths_folder(tmp_path, "seed7", [1.0, 1.0, 1.0], paths=["x", "y", "z"])
    assert main(["compare", "--per-path", str(a), str(other)]) == 2
    assert "other paths" in capsys.readouterr().err
    assert main(["compare", "--per-path", str(tmp_path / "nothing")]) == 2
    assert "paths.csv" in capsys.readouterr().err


def test_compare_per_path_counts_the_machines_and_the_same_start_partings(tmp_path, capsys):
    runs = {}
    for label, machine, parted in (
        ("seed5", "Intel Xeon", 1.0),
        ("seed6", "Intel Xeon", 0.9),
        ("seed7", "AMD EPYC", 0.5),
    ):
        folder = paths_folder(tmp_path, label, [1.0, 0.5, 0.0], sides=[False, True, True])
        (folder / "telugu" / "machine.json").write_text(json.dumps({"trained_on": machine}))
        same_start = {"first_target_differs_parted_rate": parted, "same_route_parted_rate": None}
        (folder / "telugu" / "same_start.json").write_text(json.dumps({"holdout": same_start}))
        runs[label] = folder
    assert main(["compare", "--per-path", *map(str, runs.values())]) == 0
    out = capsys.readouterr().out
    assert "Trained on: 2 runs on Intel Xeon; 1 run on AMD EPYC." in out
    parted = per_path_summary(runs)["telugu"]["holdout"]["same_start_parted"]
    assert parted["per_seed"] == [1.0, 0.9, 0.5] and parted["mean"] == pytest.approx(0.8)
    assert "same_route_parted" not in per_path_summary(runs)["telugu"]["holdout"]  # a run without such pairs
    assert "| telugu | holdout | 3 | 50% [" in out and "| 80% [" in out
    # The holdout's paths through bottom left or right, and the rest, as rows of their own.
    parts = per_path_summary(runs)["telugu"]
    assert parts["holdout_sides"]["paths"] == 2 and parts["holdout_sides"]["faithful"]["mean"] == 0.25
    assert parts["holdout_rest"]["paths"] == 1 and parts["holdout_rest"]["faithful"]["mean"] == 1.0
    low, high = parts["holdout_sides"]["faithful"]["mean_ci95"]  # two-level: the draw of its two paths
    assert "| telugu | holdout_sides | 2 | 25% [" in out and low <= 0.25 <= high and low < high


def test_compare_per_path_puts_the_ablations_and_baselines_over_runs_and_paths(tmp_path, capsys):
    import pandas as pd

    from pipeline.results.summaries import PER_PATH_CHECKS

    folders = []
    for label, zeroed in (("seed5", [0.0, 0.2]), ("seed6", [0.0, 0.4])):
        folder = paths_folder(tmp_path, label, [1.0, 0.5])
        rows = pd.read_csv(folder / "telugu" / "paths.csv")
        rows["text_zeroed_success_rate"] = zeroed
        rows["tour_faithful_rate"] = 0.0
        rows.to_csv(folder / "telugu" / "paths.csv", index=False)
        folders.append(str(folder))
    assert main(["compare", "--per-path", *folders]) == 0
    out = capsys.readouterr().out
    header = "| curriculum | suite | paths | faithful | success | " + " | ".join(PER_PATH_CHECKS.values()) + " |"
    assert header in out
    row = out.split(header)[1].splitlines()[2]  # after the header and its rule
    assert row.startswith("| telugu | holdout | 2 | 75% [")
    cells = [cell.strip() for cell in row.strip("|").split("|")]
    checks = dict(zip(PER_PATH_CHECKS.values(), cells[5:], strict=True))
    assert checks["text_zeroed success"].startswith("15% [") and checks["tour faithful"] == "0% [0%, 0%]"
    assert checks["pilot success"] == "–"  # a column these runs do not have


def test_compare_per_path_lays_a_paper_suite_out_as_the_papers_table(tmp_path, capsys):
    import pandas as pd

    from pipeline.language.suites import suite

    paths = [entry.path.instruction for entry in suite("unseen_telugu")]
    folders = []
    for label, reward in (("seed5", 150.0), ("seed6", 170.0)):
        folder = tmp_path / label / "telugu"
        folder.mkdir(parents=True)
        rows = {"suite": "unseen_telugu", "path": paths, "faithful_rate": 0.9, "success_rate": 1.0}
        pd.DataFrame({**rows, "reward": reward, "reward_strict": reward - 60}).to_csv(folder / "paths.csv", index=False)
        folders.append(str(folder.parent))
    assert main(["compare", "--per-path", *folders]) == 0
    out = capsys.readouterr().out
    paper = suite("unseen_telugu")[0].paper_published
    assert "| # | path | paper SAC | paper PPO | paper DDPG | reward | strict reward | faithful | success |" in out
    assert f"| 1 | {paths[0]} | {paper['sac']:g} | {paper['ppo']:g} | {paper['ddpg']:g} | 160.0 [150.0, 170.0] |" in out


def test_the_targets_table_reads_each_target_against_the_mean_and_its_interval():
    from pipeline.results.protocols import Target, confirmation_targets
    from pipeline.results.tables import targets_markdown

    targets = confirmation_targets({"telugu": ("te",), "multi": ("en", "te", "ta", "ml")})
    # The paper's SAC averages come from the suites' data, not typed in twice.
    assert Target("telugu", "seen", "reward", 192.94, above=True, source="the paper's SAC") in targets
    assert {(t.curriculum, t.suite) for t in targets} >= {("generated", "holdout_sides"), ("multi", "unseen_multi")}
    summary = {
        "generated": {
            "holdout": {
                "success": {"mean": 0.96, "mean_ci95": [0.93, 0.98]},
                "faithful": {"mean": 0.90, "mean_ci95": [0.91, 0.95]},
            }
        },
        "telugu": {"seen": {"reward": {"mean": 192.94, "mean_ci95": None}}},
    }
    rows = {tuple(line.split(" | ")[:3]): line for line in targets_markdown(summary, targets).splitlines()}
    assert rows[("| generated", "holdout", "success")].endswith("| 96% [93%, 98%] | yes | no |")
    assert rows[("| generated", "holdout", "faithful")].endswith(
        "| >= 90% (every region) | 90% [91%, 95%] | yes | yes |"
    )
    # Equal to the paper's number is not above it; one run has no interval.
    assert rows[("| telugu", "seen", "reward")].endswith("| > 192.94 (the paper's SAC) | 192.9 | no | – |")
    assert rows[("| multi", "mixed", "reward")].endswith("| not run | – | – |")


def test_compare_encoders_tables_encoder_only_runs_with_retrieval_per_language(tmp_path, capsys):
    def encoder_run(name: str, seed: int, kannada: float, by_language: bool = False) -> dict:
        measures = {
            "pair_accuracy": 0.98,
            **(
                {"pair_accuracy_by_language": {"en": 0.99, "kn": 0.97}, "pair_accuracy_min": 0.97}
                if by_language
                else {}
            ),
            "pair_roc_auc": 0.99,
            "retrieval_top1": {"en": 1.0, "kn": kannada},
            "retrieval_top1_min": min(1.0, kannada),
            "cross_language_agreement": 1.0,
        }
        params = {"algo": "sac", "seed": seed, "pairs": {"languages": ["en", "kn"]}}
        data = {"params": {"params.yaml": {"data": params}}, "metrics": {EMBEDDING_METRICS: {"data": measures}}}
        return {"rev": f"{name}-rev", "name": name, "data": data}

    document = [
        {"rev": "main", "data": {"params": {}}, "experiments": [{"revs": [encoder_run("kn5", 5, 0.9)]}]},
        encoder_run("kn6", 6, 0.96),
    ]
    file = tmp_path / "exp.json"
    file.write_text(json.dumps(document))
    assert main(["compare", "--input", str(file), "--encoders"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("| run | seed | pair accuracy |") and "| retrieval top-1, kn |" in lines[0]
    assert lines[2] == "| kn5 | 5 | 0.980 | 0.990 | 1.000 | 1.000 | 0.900 | 0.900 |"
    assert lines[-1].startswith("| mean [95% interval over runs] | 5, 6 | 0.980 [0.980, 0.980] |")
    assert "| 0.930 [0.900, 0.960] |" in lines[-1]  # Kannada's retrieval over the two runs
    # Pair accuracy per language where a run has it ("–" where another has not, and no mean over runs).
    document[1] = encoder_run("kn6", 6, 0.96, by_language=True)
    file.write_text(json.dumps(document))
    assert main(["compare", "--input", str(file), "--encoders"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(
        "| run | seed | pair accuracy | pair accuracy, en | pair accuracy, kn | pair accuracy, worst language |"
    )
    assert lines[2].startswith("| kn5 | 5 | 0.980 | – | – | – | 0.990 |")
    assert lines[3].startswith("| kn6 | 6 | 0.980 | 0.990 | 0.970 | 0.970 | 0.990 |")
    assert lines[-1].split(" | ")[3:6] == ["–", "–", "–"]
    file.write_text(json.dumps([{"rev": "main", "data": {"params": {}}}]))
    assert main(["compare", "--input", str(file), "--encoders"]) == 2
    assert "dvc exp run embedding_report" in capsys.readouterr().err


def test_phrases_offers_every_language_of_the_lexicon(capsys):
    """A language is data: the help and the table come from the lexicon, Kannada included."""
    from pipeline.language.lexicon import default_lexicon

    lexicon = default_lexicon()
    with pytest.raises(SystemExit):
        main(["phrases", "--help"])
    assert f"({', '.join(lexicon.languages)})" in " ".join(capsys.readouterr().out.split())
    assert main(["phrases", "kn"]) == 0
    table = capsys.readouterr().out
    assert "Kannada (kn)" in table and lexicon.phrase("top center", "kn") in table


def test_compare_zero_shot_puts_a_language_never_trained_beside_the_same_routes_in_its_own(tmp_path, capsys):
    import pandas as pd

    from pipeline.evaluation.evaluate import wilson_interval
    from pipeline.language.suites import suite

    own, kannada = suite("unseen_multi"), suite("unseen_kannada")
    assert [e.path.regions for e in own] == [e.path.regions for e in kannada]  # the same routes
    folders = []
    for label, zero_shot in (("seed5", [1.0, 0.5, 1.0, 0.0, 1.0]), ("seed6", [0.9, 0.5, 1.0, 0.2, 1.0])):
        folder = tmp_path / label / "multi"
        folder.mkdir(parents=True)
        rows = [
            {"suite": name, "path": e.path.instruction, "faithful_rate": rate, "success_rate": 1.0, "episodes": 10}
            for name, entries, rates in (("unseen_multi", own, [1.0] * 5), ("unseen_kannada", kannada, zero_shot))
            for e, rate in zip(entries, rates, strict=True)
        ]
        pd.DataFrame(rows).iloc[::-1].to_csv(folder / "paths.csv", index=False)  # rows in any order
        folders.append(str(folder.parent))
    out_file = tmp_path / "zero_shot.json"
    assert main(["compare", "--per-path", *folders, "--zero-shot", "kn", "--summary", str(out_file)]) == 0
    entry = json.loads(out_file.read_text())["curricula"]["multi"]["unseen_kannada"]
    assert entry["paths"] == 5 and entry["own_suites"] == ["unseen_multi"]
    assert entry["faithful_zero_shot"]["mean"] == pytest.approx(0.71) and entry["faithful_own"]["mean"] == 1.0
    assert entry["faithful_ratio"] == pytest.approx(0.71) and entry["success_ratio"] == 1.0
    low, high = entry["faithful_zero_shot"]["ci95"]
    assert low < 0.71 < high  # stratified over the two runs and the five paths
    out = capsys.readouterr().out
    assert "| multi | unseen_kannada | 5 | unseen_multi | 71% [" in out and "0.71 (not met)" in out
    assert "1.00 (met)" in out
    # One run: the interval is Wilson's over its 50 episodes (36 faithful).
    assert main(["compare", "--per-path", folders[0], "--zero-shot", "kn", "--summary", str(out_file)]) == 0
    one = json.loads(out_file.read_text())["curricula"]["multi"]["unseen_kannada"]["faithful_zero_shot"]
    assert one["mean"] == 0.7 and one["ci95"] == [pytest.approx(v, abs=1e-4) for v in wilson_interval(35, 50)]
    assert "Wilson" in capsys.readouterr().out
    # A run that flew no suite in the language, an unknown language, and the flag alone: clear errors.
    plain = tmp_path / "plain" / "multi"
    plain.mkdir(parents=True)
    pd.read_csv(tmp_path / "seed5" / "multi" / "paths.csv").query("suite == 'unseen_multi'").to_csv(plain / "paths.csv")
    assert main(["compare", "--per-path", str(plain.parent), "--zero-shot", "kn"]) == 2
    assert "evaluate.suites" in capsys.readouterr().err
    assert main(["compare", "--per-path", folders[0], "--zero-shot", "xx"]) == 2
    assert "kn" in capsys.readouterr().err
    assert main(["compare", "--zero-shot", "kn"]) == 2
    assert "--per-path" in capsys.readouterr().err


def test_zero_shot_takes_a_routes_twin_from_another_suite_before_the_training_paths(tmp_path):
    import pandas as pd

    from pipeline.language.suites import seen_suite, suite
    from pipeline.results.summaries import zero_shot_summary

    folder = tmp_path / "seed5" / "multi"
    folder.mkdir(parents=True)
    named = {"seen": seen_suite(["en"]), "mixed": suite("mixed"), "unseen_multi": suite("unseen_multi")}
    named["mixed_kannada"] = suite("mixed_kannada")
    rate = {"seen": 1.0, "mixed": 0.5, "unseen_multi": 0.5, "mixed_kannada": 0.5}
    rows = [
        {"suite": name, "path": e.path.instruction, "faithful_rate": rate[name], "success_rate": 1.0, "episodes": 10}
        for name, entries in named.items()
        for e in entries
    ]
    pd.DataFrame(rows).to_csv(folder / "paths.csv", index=False)
    entry = zero_shot_summary({"seed5": folder.parent}, "kn")["curricula"]["multi"]["mixed_kannada"]
    assert entry["paths"] == 9 and entry["own_suites"] == ["mixed", "unseen_multi"]  # not its training paths
    assert entry["faithful_own"]["mean"] == 0.5 and entry["faithful_ratio"] == 1.0


def test_the_holdout_in_kannada_is_put_beside_the_holdout(tmp_path):
    import pandas as pd

    from pipeline.config.params import HoldoutParams
    from pipeline.evaluation.plan import suite_entries
    from pipeline.language.suites import holdout_suite
    from pipeline.results.summaries import zero_shot_summary

    holdout = HoldoutParams(paths=6, episodes=10, seed=2024)
    named = {"holdout": holdout_suite(["en", "te"], 6, 2024)}
    named["holdout_kannada"] = suite_entries("holdout_kannada", holdout)
    rates = {"holdout": [1.0, 1.0, 0.5, 0.5, 1.0, 1.0], "holdout_kannada": [1.0, 0.5, 0.5, 0.5, 1.0, 0.5]}
    folder = tmp_path / "seed5" / "multi"
    folder.mkdir(parents=True)
    rows = [
        {"suite": name, "path": e.path.instruction, "faithful_rate": rate, "success_rate": 1.0, "episodes": 10}
        for name, entries in named.items()
        for e, rate in zip(entries, rates[name], strict=True)
    ]
    pd.DataFrame(rows).to_csv(folder / "paths.csv", index=False)
    entry = zero_shot_summary({"seed5": folder.parent}, "kn")["curricula"]["multi"]["holdout_kannada"]
    assert entry["paths"] == 6 and entry["own_suites"] == ["holdout"]
    assert entry["faithful_ratio"] == pytest.approx(4 / 5, abs=1e-3)  # (2/3) / (5/6), to 4 places


def test_the_headline_keeps_the_rates_and_four_checks_and_the_protocol_table_puts_runs_beside_it(tmp_path):
    import pandas as pd

    from pipeline.results.tables import HEADLINE_CHECKS, headline_table, protocol_table

    folders = {}
    for label, went in (("seed5", [1.0, 0.5, 0.0]), ("seed6", [1.0, 0.5, 1.0])):
        folder = paths_folder(tmp_path, label, [1.0, 0.5, 0.0])
        rows = pd.read_csv(folder / "telugu" / "paths.csv")
        rows["text_swapped_went_to_shown_rate"] = went
        rows.to_csv(folder / "telugu" / "paths.csv", index=False)
        folders[label] = folder
    summary = per_path_summary(folders)
    table = headline_table(summary).splitlines()
    assert table[0].startswith("Trained on: 2 runs on a machine not recorded. Mean over 2 runs")
    assert table[2].endswith(" | ".join(HEADLINE_CHECKS.values()) + " |")
    row = [cell.strip() for cell in table[4].strip("|").split("|")]
    # Both seeds alike on each of 3 drawn paths (1, 0.5, 0): the two-level interval is the draw of the paths.
    assert row[:3] == ["telugu", "holdout", "3"] and row[3] == "50% [0%, 100%]" and row[4].startswith("57% [")
    assert row[5] == "–" and row[6] == "–" and row[7].startswith("67% [") and row[8:] == ["–", "–"]  # not run
    # Another protocol's one run beside the summary: on the holdout's drawn paths, its rates over the draw
    # of its paths (two-level, one seed); its reward from its metrics.
    other = paths_folder(tmp_path, "protocol", [0.0, 0.5, 0.25, 0.25]) / "telugu"
    metrics = {"faithful_rate": 0.25, "faithful_ci95": [0.1, 0.5], "success_rate": 0.5}
    (other / "metrics.json").write_text(json.dumps({"holdout": {**metrics, "success_ci95": [0.3, 0.7], "reward": -5}}))
    table = protocol_table(summary, "default, 2 runs", {"paper protocol, seed 5": other.parent}, ["telugu"])
    assert table.splitlines()[2].startswith("| telugu | holdout | default, 2 runs | 50% [")
    row = table.splitlines()[3]
    assert row.startswith("| telugu | holdout | paper protocol, seed 5 | 25% [") and row.endswith(" | -5.0 |")
    assert "25% [10%, 50%]" not in row  # not the Wilson interval of its episodes
    (other / "metrics.json").write_text(json.dumps({"seen": metrics}))
    with pytest.raises(CompareError, match="did not fly holdout"):
        protocol_table(summary, "default", {"paper protocol": other.parent}, ["telugu"])
    with pytest.raises(CompareError, match="stage evaluate"):
        protocol_table(summary, "default", {"nothing": tmp_path / "nothing"}, ["telugu"])


def test_the_algorithms_table_puts_each_algorithms_seeds_beside_the_papers_reward_for_it(tmp_path):
    import pandas as pd

    from pipeline.results.tables import algorithms_table

    summaries = {}
    for label, faithful in (("SAC, seeds 5-6", [1.0, 0.5]), ("PPO, seeds 5-6", [0.5, 0.0])):
        runs = {}
        for seed in (5, 6):
            folder = paths_folder(tmp_path / label, f"seed{seed}", faithful, paths=["a", "b"])
            rows = pd.read_csv(folder / "telugu" / "paths.csv")
            seen = rows.head(1).assign(suite="seen", path="ఎగువ కేంద్రం, దిగువ కేంద్రం")
            pd.concat([seen, rows]).assign(reward=10.0).to_csv(folder / "telugu" / "paths.csv", index=False)
            runs[f"seed{seed}"] = folder
        summaries[label] = per_path_summary(runs)
    algos = {"SAC, seeds 5-6": "sac", "PPO, seeds 5-6": "ppo"}
    lines = algorithms_table(summaries, algos, {"telugu": ["te"]}).splitlines()
    assert lines[0].endswith("| reward | the paper's reward |") and len(lines) == 6
    assert (
        lines[2]
        == "| telugu | seen | SAC, seeds 5-6 | 100% [100%, 100%] | 100% [100%, 100%] | 10.0 [10.0, 10.0] | 192.94 |"
    )
    assert lines[3].startswith("| telugu | seen | PPO, seeds 5-6 | 50% [") and lines[3].endswith("| -184.53 |")
    assert lines[5].startswith("| telugu | holdout | PPO, seeds 5-6 | 25% [") and lines[5].endswith("| – |")
    del summaries["PPO, seeds 5-6"]["telugu"]["holdout"]
    with pytest.raises(CompareError, match="PPO, seeds 5-6: its telugu agent did not fly holdout"):
        algorithms_table(summaries, algos, {"telugu": ["te"]})
    with pytest.raises(CompareError, match="no summaries given"):
        algorithms_table({}, algos, {"telugu": ["te"]})


def test_phrases_into_a_closed_pipe_ends_quietly():
    """`guided-lander phrases | head -1`: the reader stops early; no BrokenPipeError traceback."""
    import subprocess
    import sys

    result = subprocess.run(
        f"{sys.executable} -m pipeline phrases | head -1", shell=True, capture_output=True, text=True, check=False
    )
    assert result.stdout.count("\n") == 1
    assert "Traceback" not in result.stderr and "BrokenPipe" not in result.stderr


def test_version_prints_the_package_version(capsys):
    from pipeline import __version__

    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0 and capsys.readouterr().out.strip() == f"guided-lander {__version__}"


def test_a_gif_path_ending_in_a_separator_is_named_a_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_:
        main(["fly", "top center, middle center, bottom center", "--gif", "missing/"])
    error = capsys.readouterr().err
    assert exit_.value.code == 2 and "'missing/' names a folder" in error and "missing/flight.gif" in error


def test_comparison_of_runs_whose_metrics_carry_no_paths_gives_the_averages_and_says_where_paths_are():
    """Today's evaluate stage keeps per-path numbers in paths.csv, which `dvc exp show` leaves out:
    the tables then hold each suite's average per algorithm, not empty per-path headers."""
    import copy

    document = copy.deepcopy(DOCUMENT)

    def strip(node):
        if isinstance(node, dict):
            node.pop("paths", None)
            for value in node.values():
                strip(value)
        elif isinstance(node, list):
            for value in node:
                strip(value)

    strip(document)
    markdown = comparison_markdown(document)
    assert "| telugu | unseen_telugu |" in markdown and "150.0 / 130.0 (90%) | 183.2" in markdown
    assert "--per-path" in markdown and "| 1 |" not in markdown


def test_compare_blocks_finds_a_table_typed_by_hand_and_writes_it_back(tmp_path, monkeypatch, capsys):
    import pipeline.results.blocks as blocks

    (tmp_path / "params.yaml").write_text("seed: 0\n")
    (tmp_path / "dvc.yaml").write_text("stages: {}\n")
    page = tmp_path / "page.md"
    page.write_text("intro\n<!-- table -->\n| a | 2 |\n<!-- /table -->\nafter\n")
    monkeypatch.setattr(blocks, "BLOCKS", (blocks.Block("page.md", "table", lambda records: "| a | 1 |"),))
    monkeypatch.chdir(tmp_path)
    assert main(["compare", "--blocks"]) == 1
    assert capsys.readouterr().out.strip() == "differs: page.md: table"
    assert main(["compare", "--blocks", "--write"]) == 0
    assert page.read_text() == "intro\n<!-- table -->\n| a | 1 |\n<!-- /table -->\nafter\n"
    assert main(["compare", "--blocks"]) == 0
    page.write_text("no block here\n")
    assert main(["compare", "--blocks", "--write"]) == 1  # a page that lost its block is not written
    assert "page.md: table (no such block)" in capsys.readouterr().out


def test_compare_write_without_blocks_is_a_usage_error(capsys):
    assert main(["compare", "--write"]) == 2
    assert "--write writes the blocks: give it with --blocks" in capsys.readouterr().err


@pytest.mark.parametrize("protocol, seed", [("confirmation", 7), ("paper", None)])
def test_the_protocol_command_runs_exactly_the_protocols_params(protocol, seed, default_params_document, capsys):
    """Its -S overrides, applied to params.yaml as `dvc exp run` applies them, give the protocol's params."""
    import shlex

    from pipeline.cluster.grid import apply_overrides
    from pipeline.results.protocols import confirmation_params, paper_protocol_params

    assert main(["protocol", protocol, *(["--seed", str(seed)] if seed else [])]) == 0
    words = shlex.split(capsys.readouterr().out)
    assert words[:3] == ["dvc", "exp", "run"] and words[-2] == "-n"
    assert set(words[3:-2:2]) == {"-S"}
    applied = apply_overrides(default_params_document, words[4:-2:2])
    expected = (
        confirmation_params(default_params_document, seed) if seed else paper_protocol_params(default_params_document)
    )
    assert applied == expected


def test_the_protocol_command_refuses_a_seed_outside_the_protocol(capsys):
    assert main(["protocol", "confirmation", "--seed", "0"]) == 2
    assert "seed 0 is not a confirmation seed; those are 5, 6, 7, 8, 9" in capsys.readouterr().err
    assert main(["protocol", "confirmation"]) == 2


def test_a_folder_bundled_into_one_file_comes_back_byte_for_byte(tmp_path, capsys):
    from pipeline.results.runs import run_folders

    folder = tmp_path / "trial"
    for name, data in {"seed5/eval/telugu/metrics.json": b'{"seen": 1}\n', "seed10/eval/a.csv": b"x,y\n1,2\n"}.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(data)
    (folder / "curve.parquet").write_bytes(bytes(range(256)))  # not text
    assert main(["bundle", str(folder)]) == 0
    bundle = tmp_path / "trial.files.json"
    assert "3 files of" in capsys.readouterr().out and bundle.is_file()
    assert main(["bundle", "--unpack", str(bundle), "--into", str(tmp_path / "back")]) == 0
    originals = {f.relative_to(folder): f.read_bytes() for f in folder.rglob("*") if f.is_file()}
    assert {
        f.relative_to(tmp_path / "back"): f.read_bytes() for f in (tmp_path / "back").rglob("*") if f.is_file()
    } == originals
    runs = run_folders("trial.files.json:seed*/eval", tmp_path)
    assert list(runs) == ["trial.files.json:seed5/eval", "trial.files.json:seed10/eval"]  # by seed, not by text
    assert (runs["trial.files.json:seed5/eval"] / "telugu" / "metrics.json").read_text() == '{"seen": 1}\n'


def test_a_bundle_naming_a_file_outside_its_folder_is_refused(tmp_path):
    from pipeline.results.runs import BUNDLE_FORMAT, CompareError, unpack_folder

    bundle = tmp_path / "evil.files.json"
    bundle.write_text(json.dumps({"format": BUNDLE_FORMAT, "files": {"../outside.txt": "x"}}))
    with pytest.raises(CompareError, match="names a file outside its folder"):
        unpack_folder(bundle, tmp_path / "into")
    assert not (tmp_path / "outside.txt").exists()


def test_per_path_reads_runs_inside_a_bundle_as_from_their_folders(monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    bundled = main(
        ["compare", "--per-path", "reports/trials/kannada_zero_shot.files.json:seed*/eval", "--zero-shot", "kn"]
    )
    assert bundled == 0 and "Zero-shot in kn: 5 runs" in capsys.readouterr().out
    assert main(["compare", "--per-path", "reports/trials/nothing.files.json:seed*/eval"]) == 2


def test_the_trial_records_are_a_few_files():
    assert len([f for f in (ROOT / "reports/trials").rglob("*") if f.is_file()]) < 200


def documented_views() -> list[str]:
    """The `dvc metrics` and `dvc dag` commands the README and docs/pipeline.md give, comments cut."""
    views = []
    for page in ("README.md", "docs/pipeline.md"):
        for block in re.findall(r"```bash\n(.*?)```", (ROOT / page).read_text(encoding="utf-8"), re.S):
            for line in block.splitlines():
                if line.startswith(("dvc metrics", "dvc dag")):
                    views.append(re.sub(r"\s+#.*$", "", line))
    return views


@pytest.mark.parametrize("view", documented_views())
def test_every_documented_dvc_view_fits_120_columns(view):
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}", "COLUMNS": "200"}
    done = subprocess.run(["bash", "-c", view], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    widest = max((len(line) for line in done.stdout.splitlines()), default=0)
    assert widest <= 120, f"{view}: {widest} columns"
    assert done.stdout or " diff" in view  # a diff of the committed run against itself is empty


def test_the_two_level_bootstrap_holds_the_draw_of_the_paths_where_the_stratified_one_cannot():
    """50 drawn paths, half flown and half not, by every seed alike: the binomial's 50% +- 1.96 x 7.1%."""
    from pipeline.results.statistics import stratified_estimates, suite_estimates, two_level_estimates

    scores = np.tile(np.r_[np.zeros(25), np.ones(25)], (5, 1))
    low, high = two_level_estimates(scores)["mean_ci95"]
    assert low == pytest.approx(0.5 - 1.96 * np.sqrt(0.25 / 50), abs=0.02)
    assert high == pytest.approx(0.5 + 1.96 * np.sqrt(0.25 / 50), abs=0.02)
    assert stratified_estimates(scores)["mean_ci95"] == [0.5, 0.5]  # what the holdout was given before
    assert suite_estimates(scores, drawn=True)["mean_ci95"] == [low, high]
    assert suite_estimates(scores, drawn=False)["mean_ci95"] == [0.5, 0.5]
    one_seed = two_level_estimates(scores[:1])["mean_ci95"]  # one seed: the paths alone
    assert one_seed[0] < 0.4 and one_seed[1] > 0.6


def test_the_two_level_bootstrap_keeps_each_seeds_agent_whole():
    """A seed effect alone (each seed one score on every path): the interval of the seeds' means, which
    resampling each path's seeds independently narrows."""
    from pipeline.results.statistics import stratified_estimates, two_level_estimates

    seeds = np.array([0.2, 0.5, 0.6, 0.9, 1.0])
    scores = np.tile(seeds[:, None], (1, 50))
    two_level = two_level_estimates(scores)
    assert two_level["mean_ci95"] == pytest.approx(mean_interval(list(seeds))["ci95"], abs=0.03)
    assert two_level["per_seed"] == [0.2, 0.5, 0.6, 0.9, 1.0]
    narrow = stratified_estimates(scores)["mean_ci95"]
    assert narrow[1] - narrow[0] < (two_level["mean_ci95"][1] - two_level["mean_ci95"][0]) / 3


def fake_eval(folder, rates: dict[str, list[float]]) -> Path:
    """A reports/eval folder with one curriculum's paths.csv: per suite, each path's rate."""
    rows = [
        {"suite": suite, "path": f"{suite} {i}", "success_rate": r, "faithful_rate": r, "episodes": 10}
        for suite, values in rates.items()
        for i, r in enumerate(values)
    ]
    (folder / "telugu").mkdir(parents=True)
    pd.DataFrame(rows).to_csv(folder / "telugu" / "paths.csv", index=False)
    return folder


def test_a_paired_difference_pairs_seed_with_seed_and_path_with_path(tmp_path, capsys):
    from pipeline.results.summaries import paired_summary

    base = {"seen": [0.2, 0.9, 0.5], "holdout": [0.0, 1.0, 0.4, 0.6]}
    shifted = {suite: [min(r + 0.1, 1.0) if r < 1 else r for r in values] for suite, values in base.items()}
    runs = {f"new{s}": fake_eval(tmp_path / f"new{s}", shifted) for s in range(3)}
    baseline = {f"old{s}": fake_eval(tmp_path / f"old{s}", base) for s in range(3)}
    summary = paired_summary(runs, baseline)["curricula"]["telugu"]
    # Path by path the same shift on every seed: a difference with no spread, however far apart the paths are.
    assert summary["seen"]["success"]["difference"] == pytest.approx(0.1)
    assert summary["seen"]["success"]["ci95"] == pytest.approx([0.1, 0.1])
    assert summary["holdout"]["faithful"]["difference"] == pytest.approx(0.075)  # 3 of 4 drawn paths shifted
    low, high = summary["holdout"]["faithful"]["ci95"]
    assert 0 <= low < 0.075 < high <= 0.1  # the draw of the paths: some resamples hold the unshifted one more
    with pytest.raises(CompareError, match="as many runs on each side"):
        paired_summary(runs, dict(list(baseline.items())[:2]))
    # a baseline run that also flew another curriculum: refused, unless the curricula to pair are named
    (tmp_path / "old0" / "multi").mkdir()
    pd.DataFrame([{"suite": "seen", "path": "p", "success_rate": 1.0, "faithful_rate": 1.0, "episodes": 1}]).to_csv(
        tmp_path / "old0" / "multi" / "paths.csv", index=False
    )
    with pytest.raises(CompareError, match="multi: no paths.csv in old1, old2"):
        paired_summary(runs, baseline)
    assert list(paired_summary(runs, baseline, curricula=["telugu"])["curricula"]) == ["telugu"]
    (tmp_path / "old0" / "multi" / "paths.csv").unlink()
    assert main(["compare", "--against", str(tmp_path / "old0")]) == 2
    assert "--against pairs runs with those of --per-path" in capsys.readouterr().err
    folders = [str(folder) for folder in runs.values()]
    assert main(["compare", "--per-path", *folders, "--against", *map(str, baseline.values())]) == 0
    assert "| telugu | seen | 3 |" in capsys.readouterr().out


def test_bench_save_records_the_machine_commit_and_command_beside_the_output(tmp_path, monkeypatch, capsys):
    """The record a docs block of docs/performance.md reads (``compare --blocks``)."""
    import pipeline.results.bench as bench
    from pipeline.results.blocks import Records, bench_block

    monkeypatch.setattr(bench, "bench_env", lambda steps, rounds, seed: f"| variant | steps/s |\n| plain | {steps} |")
    (tmp_path / "reports/bench").mkdir(parents=True)
    saved = tmp_path / "reports/bench/env.json"
    assert main(["bench", "env", "--steps", "7", "--rounds", "2", "--save", str(saved)]) == 0
    record = json.loads(saved.read_text(encoding="utf-8"))
    assert record["command"] == "python -m pipeline bench env --steps 7 --rounds 2 --seed 0"
    assert (
        record["output"].endswith("| plain | 7 |") and record["machine"] and "| plain | 7 |" in capsys.readouterr().out
    )
    block = bench_block("env")(Records(tmp_path))
    assert block.startswith(f"Run of commit `{record['commit'] or 'unknown'}` on {record['machine']}: `python -m")
    assert block.endswith("| plain | 7 |")


# --- round 2's selection rule ----------------------------------------------------------------------


def candidate_runs(base: Path, name: str, change=None, pair_accuracy: float | None = None, minutes=None) -> dict:
    """Two development "seeds" of a candidate: copies of the reference run's evaluation (and encoder
    measures) with ``change(curriculum, table)`` applied to each curriculum's paths.csv."""
    runs = {}
    for seed in (0, 1):
        folder = base / name / f"seed{seed}" / "eval"
        shutil.copytree(ROOT / "reports/eval", folder)
        metrics = json.loads((ROOT / "reports/embeddings/metrics.json").read_text())
        if pair_accuracy is not None:
            metrics["pair_accuracy"] = pair_accuracy
        (folder.parent / "embeddings").mkdir()
        (folder.parent / "embeddings/metrics.json").write_text(json.dumps(metrics))
        for curriculum in ("telugu", "multi", "generated"):
            table = pd.read_csv(folder / curriculum / "paths.csv")
            if change is not None:
                table = change(curriculum, table)
            table.to_csv(folder / curriculum / "paths.csv", index=False)
            if minutes is not None:
                (folder.parent / "agents" / curriculum).mkdir(parents=True)
                (folder.parent / "agents" / curriculum / "agent.json").write_text(
                    json.dumps({"wall_time_s": minutes * 60})
                )
        runs[f"{name} seed{seed}"] = folder
    return runs


def holdout_faithful(
    shift: float, curriculum_wanted: str = "generated", suite_wanted: str = "holdout", spread: float = 0.0
):
    """A change raising one suite's faithful success by ``shift``, path by path ``+- spread`` in turn."""

    def change(curriculum, table):
        if curriculum == curriculum_wanted:
            rows = table.suite == suite_wanted
            turns = np.where(np.arange(rows.sum()) % 2 == 0, spread, -spread)
            table.loc[rows, "faithful_rate"] = (table.loc[rows, "faithful_rate"] + shift + turns).clip(0, 1)
        return table

    return change


def test_the_selection_rule_takes_the_best_eligible_candidate_and_the_faster_of_a_tie(tmp_path, capsys):
    from pipeline.results.selection import select

    candidates = {
        "default": candidate_runs(tmp_path, "default"),
        "better": candidate_runs(tmp_path, "better", holdout_faithful(0.25), minutes=60),
        "as_good_faster": candidate_runs(tmp_path, "as_good_faster", holdout_faithful(0.2, spread=0.2), minutes=30),
        "best_but_worse_on_paper": candidate_runs(
            tmp_path,
            "best_but_worse_on_paper",
            lambda c, t: holdout_faithful(-1, "telugu", "unseen_telugu")(c, holdout_faithful(0.3)(c, t)),
        ),
        "best_but_weak_encoders": candidate_runs(tmp_path, "best_but_weak_encoders", holdout_faithful(0.3), 0.9),
    }
    selection = select(candidates, "default")
    rows = selection["candidates"]
    assert rows["best_but_worse_on_paper"]["reasons"] == ["worse than the default on telugu unseen_telugu -100%"]
    assert rows["best_but_weak_encoders"]["reasons"] == ["encoders under 0.97 on a seed (0.900)"]
    assert rows["better"]["eligible"] and rows["better"]["faithful"] > rows["as_good_faster"]["faithful"]
    low, high = rows["as_good_faster"]["against_best"]
    assert low < 0 < high  # the paired difference from the best holds zero: a tie
    assert rows["as_good_faster"]["tied_with_best"] and not rows["default"].get("tied_with_best")
    assert selection["chosen"] == "as_good_faster"  # ties with the best, and trained in half the time

    patterns = [f"--select={name}={tmp_path / name}/seed*/eval" for name in candidates]
    assert main(["compare", *patterns, "--default", "default"]) == 0
    printed = capsys.readouterr().out
    assert "Chosen: **as_good_faster**." in printed and "| 90 min |" in printed  # three trainings of 30 minutes a seed
    assert main(["compare", *patterns]) == 2
    assert "--select needs --default NAME" in capsys.readouterr().err
