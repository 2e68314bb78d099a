"""The committed reference run: its metrics files have the schema the stages write, and the
README's results table quotes them exactly (values are not checked: they are what the run gave)."""

import json
import re

import pytest
import yaml
from conftest import ROOT

from pipeline.compare import averages_markdown, comparison_markdown, evaluated_runs, runs_by_algo, seeds_markdown
from pipeline.evaluation import SUMMARY_KEYS
from pipeline.params import ALGOS, load_params
from pipeline.suites import SEEN

PARAMS = load_params(ROOT / "params.yaml")
RESULTS_TABLE = re.compile(r"<!-- reference-run -->\n(.*?)<!-- /reference-run -->", re.S)


def read(path: str) -> dict | list:
    return json.loads((ROOT / path).read_text(encoding="utf-8"))


@pytest.mark.parametrize("curriculum", list(PARAMS.curricula))
def test_evaluation_metrics_have_the_evaluate_stages_schema(curriculum):
    metrics = read(f"reports/eval/{curriculum}/metrics.json")
    assert list(metrics) == [SEEN, *PARAMS.evaluate.suites[curriculum]]
    for entry in metrics.values():
        assert set(entry) == {*SUMMARY_KEYS, "paper_reward", "paths"}
        assert all(isinstance(entry[key], int | float) for key in SUMMARY_KEYS)
        assert 0 <= entry["success_rate"] <= 1 and 0 <= entry["completion"] <= 1
        assert entry["episodes"] == PARAMS.evaluate.episodes * len(entry["paths"])
        for path in entry["paths"].values():
            assert set(path) == {"reward", "success_rate"}


@pytest.mark.parametrize("curriculum", list(PARAMS.curricula))
def test_training_metrics_have_the_train_agent_stages_schema(curriculum):
    metrics = read(f"reports/training/{curriculum}/metrics.json")
    assert set(metrics["eval"]) == {"mean_reward", "success_rate", "completion", "mean_length"}
    assert metrics["step"] > 0
    curve = (ROOT / f"reports/training/{curriculum}/plots/metrics/eval/success_rate.tsv").read_text().splitlines()
    assert curve[0] == "step\tsuccess_rate" and len(curve) > 2  # the committed learning curve


def test_encoder_and_embedding_metrics_have_their_schema():
    assert {"pair_accuracy", "pair_roc_auc", "retrieval_top1", "cross_language_agreement"} <= set(
        read("reports/embeddings/metrics.json")
    )
    assert "best_validation_loss" in read("reports/encoders/metrics.json")


def readme_rows() -> list[list[str]]:
    match = RESULTS_TABLE.search((ROOT / "README.md").read_text(encoding="utf-8"))
    assert match, "README.md has no <!-- reference-run --> table"
    rows = [line.strip("|").split("|") for line in match.group(1).strip().splitlines()[2:]]
    return [[cell.strip() for cell in row] for row in rows]


def test_the_readme_quotes_the_committed_metrics():
    rows = readme_rows()
    expected = []
    for curriculum in PARAMS.curricula:
        for name, entry in read(f"reports/eval/{curriculum}/metrics.json").items():
            paper = "–" if entry["paper_reward"] is None else f"{entry['paper_reward']:g}"
            expected.append(
                [
                    curriculum,
                    name,
                    f"{entry['success_rate']:.0%}",
                    f"{entry['completion']:.0%}",
                    f"{entry['reward']:.1f}",
                    paper,
                ]
            )
    assert [row[:6] for row in rows] == expected


EXPERIMENTS_FILE = "reports/experiments.json"  # `dvc exp show --json` of the committed experiments
EXPERIMENTS_TABLE = re.compile(r"<!-- experiments -->\n(.*?)<!-- /experiments -->", re.S)


def experiments() -> list:
    return read(EXPERIMENTS_FILE)


def test_the_committed_experiments_hold_sac_ppo_and_ddpg_and_sac_is_the_reference_run():
    chosen = runs_by_algo(experiments())
    assert set(chosen) == set(ALGOS)
    for curriculum in PARAMS.curricula:
        assert chosen["sac"][1][curriculum] == read(f"reports/eval/{curriculum}/metrics.json")


def test_the_readme_and_the_comparison_page_quote_the_committed_experiments():
    match = EXPERIMENTS_TABLE.search((ROOT / "README.md").read_text(encoding="utf-8"))
    assert match, "README.md has no <!-- experiments --> table"
    assert match.group(1).strip() == averages_markdown(experiments()).strip()
    page = (ROOT / "reports/comparison.md").read_text(encoding="utf-8")
    assert comparison_markdown(experiments()).strip() in page


SEEDS_FILE = "reports/seeds.json"  # `dvc exp show --json` of the reference run and its other seeds
SEEDS_TABLE = re.compile(r"<!-- seeds -->\n(.*?)<!-- /seeds -->", re.S)


def test_the_committed_seeds_are_the_default_params_with_only_the_seed_changed():
    runs = evaluated_runs(read(SEEDS_FILE))
    committed = yaml.safe_load((ROOT / "params.yaml").read_text(encoding="utf-8"))
    assert runs[0][2] == committed, "reports/seeds.json's first run is not the committed params.yaml"
    for name, _, params in runs:
        assert {**params, "seed": committed["seed"]} == committed, f"{name} differs in more than the seed"
    assert len({params["seed"] for _, _, params in runs}) >= 2
    for curriculum in PARAMS.curricula:
        assert runs[0][1][curriculum] == read(f"reports/eval/{curriculum}/metrics.json")


def test_the_readme_quotes_the_seed_summary():
    match = SEEDS_TABLE.search((ROOT / "README.md").read_text(encoding="utf-8"))
    assert match, "README.md has no <!-- seeds --> table"
    assert match.group(1).strip() == seeds_markdown(read(SEEDS_FILE)).strip()
