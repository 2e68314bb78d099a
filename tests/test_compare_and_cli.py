import json

import pytest

from pipeline.cli import main
from pipeline.compare import CompareError, averages_markdown, comparison_markdown, runs_by_algo, seeds_markdown


def metrics(reward: float, success: float, paper: float) -> dict:
    return {
        "reward": reward,
        "reward_std": 1.0,
        "success_rate": success,
        "completion": 1.0,
        "landing_rate": 1.0,
        "mean_length": 300.0,
        "episodes": 50,
        "paper_reward": paper,
        "paths": {str(n): {"reward": reward + n, "success_rate": success} for n in range(1, 6)},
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
        "| telugu | seen | 150.0 (90%) | 192.94 | -50.0 (10%) | 192.94 | -200.0 (0%) | 192.94 |",
        "| telugu | unseen_telugu | 150.0 (90%) | 183.2 | -50.0 (10%) | 183.2 | -200.0 (0%) | 183.2 |",
    ]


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
    assert "151.0 (90%) | 181" in first and "-49.0 (10%) | -418.5" in first and "-199.0 (0%) | -180.5" in first
    average = next(line for line in table_3.splitlines() if "**average**" in line)
    assert "150.0 (90%) | 183.2" in average
    seen = markdown.split("Seen paths")[1]
    assert "ఎగువ కేంద్రం, మధ్య కేంద్రం, దిగువ కేంద్రం" in seen  # training path 1 in Telugu


def test_results_across_seeds_are_summarized_as_mean_and_std():
    seeded = [
        run(f"exp-seed{seed}", "sac", reward, success) for seed, reward, success in [(0, 100.0, 0.8), (1, 200.0, 1.0)]
    ]
    for seed, entry in enumerate(seeded):
        entry["data"]["params"]["params.yaml"]["data"]["seed"] = seed
    markdown = seeds_markdown(seeded)
    row = next(line for line in markdown.splitlines() if "| unseen_telugu |" in line)
    assert row == "| sac | telugu | unseen_telugu | 0, 1 | 90% ± 10% | 150.0 ± 50.0 |"
    assert seeds_markdown(seeded[::-1]) == markdown  # seeds in order, whatever the document's


def test_seed_summary_leaves_out_runs_with_other_settings():
    seeded = [run(f"exp-seed{seed}", "sac", 100.0 * (seed + 1), 1.0) for seed in range(3)]
    for seed, entry in enumerate(seeded):
        entry["data"]["params"]["params.yaml"]["data"]["seed"] = seed
    seeded[2]["data"]["params"]["params.yaml"]["data"]["training"] = {"shaping": 0}
    markdown = seeds_markdown(seeded)
    row = next(line for line in markdown.splitlines() if "| unseen_telugu |" in line)
    assert row == "| sac | telugu | unseen_telugu | 0, 1 | 100% ± 0% | 150.0 ± 50.0 |"
    assert "Left out, their params differ in more than the seed: `exp-seed2`." in markdown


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


def test_fly_without_a_trained_agent_names_the_stage(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["fly", "top center, bottom center", "--curriculum", "telugu"]) == 2
    assert "dvc repro train_agent@telugu" in capsys.readouterr().err


def test_fly_help_explains_the_instruction(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["fly", "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert "commas" in out and "--gif" in out and "--curriculum" in out
