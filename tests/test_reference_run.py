"""The committed runs: their metrics files have the schema the stages write, each run is the params
its page says, and every result table of the README and docs/ is what ``compare --blocks`` makes
from them (values are not checked: they are what the runs gave)."""

import itertools
import json
import re

import numpy as np
import pytest
import yaml
from conftest import ROOT, shown_numbers

from pipeline.cli import main as cli
from pipeline.config.params import ALGOS, load_params
from pipeline.evaluation.evaluate import HOLDOUT_PARTS, SUMMARY_KEYS
from pipeline.evaluation.policies import ABLATIONS
from pipeline.language.suites import HOLDOUT, SEEN
from pipeline.results.blocks import (
    ALGORITHMS_CONFIRMATION_FILE,
    ALGORITHMS_FILE,
    CONFIRMATION_FILE,
    CONFIRMATION_PAGE,
    CONFIRMATION_RUNS,
    EXPERIMENTS_FILE,
    KANNADA_BY_LANGUAGE_FILE,
    KANNADA_ENCODERS_FILE,
    KANNADA_FILE,
    KANNADA_RUNS,
    PAPER_PROTOCOL_FILE,
    PAPER_PROTOCOL_FOLDER,
    REFERENCE_PAGE,
    SEEDS_FILE,
    SUMMARY_FILE,
    Records,
)
from pipeline.results.protocols import (
    CONFIRMATION_SEEDS,
    confirmation_params,
    paper_protocol_params,
)
from pipeline.results.runs import (
    EMBEDDING_METRICS,
    CompareError,
    evaluated_runs,
    experiment_runs,
    name_and_params,
    runs_by_algo,
    trained_with,
)
from pipeline.results.summaries import summary_document
from pipeline.results.tables import (
    comparison_markdown,
)

PARAMS = load_params(ROOT / "params.yaml")
FINGERPRINT_ATOL = 1e-6  # float32 rounding of actions in [-1, 1] on another CPU


def read(path: str) -> dict | list:
    return json.loads((ROOT / path).read_text(encoding="utf-8"))


def as_exp_show_records(metrics: dict) -> dict:
    """An evaluation ``metrics.json`` as `dvc exp show` records it: without the intervals (lists) and nulls."""
    return {
        suite: {k: v for k, v in entry.items() if v is not None and not isinstance(v, list)}
        for suite, entry in metrics.items()
    }


@pytest.mark.parametrize("curriculum", list(PARAMS.curricula))
def test_evaluation_metrics_have_the_evaluate_stages_schema(curriculum):
    suites = [SEEN, *PARAMS.evaluate.suites[curriculum], HOLDOUT]
    metrics = read(f"reports/eval/{curriculum}/metrics.json")
    assert list(metrics) == suites
    parts = read(f"reports/eval/{curriculum}/holdout_parts.json")  # the holdout's paths through bottom left or right
    assert list(parts) == list(HOLDOUT_PARTS)
    assert sum(part["episodes"] for part in parts.values()) == metrics[HOLDOUT]["episodes"]
    for name, entry in {**metrics, **parts}.items():
        assert set(entry) == {*SUMMARY_KEYS, "paper_published"}
        for rate in ("success", "faithful"):
            low, high = entry[f"{rate}_ci95"]
            assert 0 <= low <= entry[f"{rate}_rate"] <= high <= 1
        assert entry["faithful_rate"] <= entry["success_rate"]
        per_path = PARAMS.evaluate.holdout.episodes if name.startswith(HOLDOUT) else PARAMS.evaluate.episodes
        assert entry["episodes"] % per_path == 0
    assert shown_numbers(metrics) <= 60  # `dvc metrics show` stays readable
    for condition in ("pilot", "tour", *(f"ablations/{a}" for a in ABLATIONS)):
        assert list(read(f"reports/eval/{curriculum}/{condition}.json")) == suites
    same_start = read(f"reports/eval/{curriculum}/same_start.json")  # every suite from one start per episode
    assert list(same_start) == suites and shown_numbers(same_start) <= 60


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


def test_every_result_table_of_the_readme_and_docs_is_what_compare_blocks_makes(monkeypatch, capsys):
    """Each block of pipeline.results.blocks.BLOCKS, made again from the committed records by the
    command a user runs, is the one its page holds."""
    monkeypatch.chdir(ROOT)
    assert cli(["compare", "--blocks"]) == 0, capsys.readouterr().out
    assert capsys.readouterr().out.strip() == "every block is what its records make"


# Keys params.yaml gained after the committed seeds ran, with the value that trains as before they existed.
# None since the seeds of today's defaults; e.g. {("training", "pilot_steps"): 0}.
ADDED_SINCE_THE_SEEDS: dict[tuple[str, str], object] = {}


def test_the_committed_seeds_are_the_default_params_with_only_the_seed_changed(default_params_document):
    runs = [(name, metrics, trained_with(params)) for name, metrics, params in evaluated_runs(read(SEEDS_FILE))]
    committed = trained_with(default_params_document)  # a new dict: the fixture stays as it is
    for (section, key), value in ADDED_SINCE_THE_SEEDS.items():
        assert committed[section][key] == value, f"{section}.{key} is not the value the committed seeds ran with"
        committed[section] = {k: v for k, v in committed[section].items() if k != key}
    assert runs[0][2] == committed, "reports/seeds.json's first run is not the committed params.yaml"
    for name, _, params in runs:
        assert {**params, "seed": committed["seed"]} == committed, f"{name} differs in more than the seed"
    for curriculum in PARAMS.curricula:
        # every number `dvc exp show` recorded is the committed file's
        assert runs[0][1][curriculum] == as_exp_show_records(read(f"reports/eval/{curriculum}/metrics.json"))


def test_the_other_algorithms_runs_are_the_default_params_with_only_the_algo_and_seed_changed(
    default_params_document,
):
    committed = default_params_document
    document = read(ALGORITHMS_FILE)
    runs = evaluated_runs(document) if document else []
    seeds: dict[str, list[int]] = {}
    for name, _, params in runs:
        assert params["algo"] != committed["algo"], f"{name} is the default algorithm's"
        # Each run against the defaults with its algorithm selected: tuning DDPG does not date PPO's run.
        selected = trained_with({**committed, "algo": params["algo"], "seed": params["seed"]})
        assert trained_with(params) == selected, f"{name} differs from the defaults in more than algorithm and seed"
        seeds.setdefault(params["algo"], []).append(params["seed"])
    for algo, ran in seeds.items():
        assert sorted(ran) == list(range(len(ran))), f"{algo}: seeds 0, 1, ... once each, none left out: {ran}"
    # An algorithm with no run of today's code (development or confirmation seeds) is not in the
    # headline, and the README says so.
    confirmed = {params["algo"] for _, _, params in evaluated_runs(read(ALGORITHMS_CONFIRMATION_FILE))}
    missing = [a.upper() for a in ALGOS if a != committed["algo"] and a not in seeds and a not in confirmed]
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert not missing or f"not yet run on this code: {', '.join(missing)}".lower() in readme.lower(), missing


def test_the_summary_is_made_from_the_committed_seeds():
    summary = read(SUMMARY_FILE)
    assert summary == summary_document(read(SEEDS_FILE) + read(ALGORITHMS_FILE))
    seeds = summary["encoders"]["seeds"]
    assert seeds == list(range(len(seeds))), "the seeds are 0, 1, ... with none left out"
    for curriculum in PARAMS.curricula:
        assert set(summary["sac"]["ablations"]) == set(ABLATIONS)
        assert list(summary["sac"][curriculum]) == [SEEN, *PARAMS.evaluate.suites[curriculum], HOLDOUT]
        for entry in summary["sac"][curriculum].values():
            assert entry["seeds"] == seeds, "every curriculum and suite over the same seeds"
    # A result is five seeds: until the development seeds have them, the table's heading says how many.
    page = (ROOT / REFERENCE_PAGE).read_text(encoding="utf-8")
    heading = re.findall(r"^## (.*)$", page[: page.index("<!-- summary -->")], re.M)[-1]
    so_far = f"seed{'s' * (len(seeds) > 1)} {', '.join(map(str, seeds))} so far)"
    assert len(seeds) >= 5 or heading.endswith(so_far), heading
    assert "development seeds" in heading, heading


def test_the_confirmation_seeds_are_the_committed_defaults_on_fresh_seeds(default_params_document):
    """Each seed of the confirmation run (docs/evaluation.md, "Protocol") ran today's defaults with
    only its seed and the confirmation holdout changed, each confirmation seed at most once."""
    file = ROOT / CONFIRMATION_FILE
    if not file.exists():
        pytest.skip(f"{CONFIRMATION_FILE}: the confirmation run is still to be made")
    runs = evaluated_runs(read(CONFIRMATION_FILE))
    assert runs, f"{CONFIRMATION_FILE} holds no evaluated run"
    seeds = [params["seed"] for _, _, params in runs]
    assert len(set(seeds)) == len(seeds) and set(seeds) <= set(CONFIRMATION_SEEDS), seeds
    for name, _, params in runs:
        expected = trained_with(confirmation_params(default_params_document, params["seed"]))
        assert trained_with(params) == expected, f"{name} is not the committed defaults on its confirmation seed"


def confirmation_folders() -> dict[str, object]:
    """Label (the folder, as a user passes it to ``compare --per-path``) -> each seed's eval folder."""
    return Records(ROOT).run_folders(CONFIRMATION_RUNS)


def test_each_confirmation_seed_has_its_evaluation_folder_and_it_is_the_runs():
    """The folders the stratified summary reads are the recorded runs' own outputs, one per seed."""
    runs = evaluated_runs(read(CONFIRMATION_FILE))
    folders = confirmation_folders()
    by_seed = {int(label.split("/")[-2][4:]): folder for label, folder in folders.items()}
    assert sorted(by_seed) == sorted(params["seed"] for _, _, params in runs)
    for name, evaluations, params in runs:
        for curriculum, metrics in evaluations.items():
            recorded = json.loads((by_seed[params["seed"]] / curriculum / "metrics.json").read_text(encoding="utf-8"))
            assert as_exp_show_records(recorded) == metrics, f"{name}: {curriculum}'s metrics.json is not the run's"


def test_the_readme_headline_is_the_confirmation_run_once_all_its_seeds_are_in():
    """The protocol: the README's headline is the confirmation run's table, and only once it has every seed."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    if len(confirmation_folders()) < len(CONFIRMATION_SEEDS):
        assert "<!-- headline -->" not in readme, "the headline waits for every confirmation seed"
        assert CONFIRMATION_PAGE.removeprefix("docs/") in readme or CONFIRMATION_PAGE in readme
        return
    heading = re.findall(r"^### (.*)$", readme[: readme.index("<!-- headline -->")], re.M)[-1]
    assert heading.startswith("Headline") and "seeds 5-9" in heading, heading


def test_a_confirmation_seed_is_one_of_the_protocols(default_params_document):
    with pytest.raises(CompareError, match="seed 0 is not a confirmation seed; those are 5, 6, 7, 8, 9"):
        confirmation_params(default_params_document, 0)
    params = confirmation_params(default_params_document, 5)
    assert default_params_document["evaluate"]["holdout"]["seed"] == 2024  # the development holdout, untouched
    assert params["seed"] == 5 and params["evaluate"]["holdout"]["seed"] == 33429
    assert params["evaluate"]["holdout"]["paths"] == PARAMS.evaluate.holdout.paths  # the rest as committed


def test_the_paper_protocol_starts_every_paper_curriculum_at_top_center(default_params_document):
    params = paper_protocol_params(default_params_document)
    assert params["seed"] == 5 and params["evaluate"] == confirmation_params(default_params_document, 5)["evaluate"]
    for name, curriculum in params["curricula"].items():
        committed = default_params_document["curricula"][name]
        if "generate" in committed:  # away_start is not its: it stays, trained for a token number of steps
            assert curriculum == committed
            assert params["sac"]["steps"][name] < default_params_document["sac"]["steps"][name]
        else:
            assert curriculum == {**committed, "away_start": 0} and committed["away_start"] > 0
            assert params["sac"]["steps"][name] == default_params_document["sac"]["steps"][name]
    assert default_params_document["curricula"]["telugu"]["away_start"] == 0.5  # the defaults, untouched


def test_the_paper_protocol_run_is_its_params(default_params_document):
    runs = evaluated_runs(read(PAPER_PROTOCOL_FILE))
    assert len(runs) == 1, [name for name, _, _ in runs]
    (name, _, params), expected = runs[0], trained_with(paper_protocol_params(default_params_document))
    assert trained_with(params) == expected, f"{name} is not the paper protocol on the committed defaults"


def test_the_paper_protocol_folder_is_the_runs_and_stands_beside_the_headline():
    (name, evaluations, _), *_ = evaluated_runs(read(PAPER_PROTOCOL_FILE))
    for curriculum, metrics in evaluations.items():
        recorded = json.loads((ROOT / PAPER_PROTOCOL_FOLDER / curriculum / "metrics.json").read_text(encoding="utf-8"))
        assert as_exp_show_records(recorded) == metrics, f"{name}: {curriculum}'s metrics.json is not the run's"


def algorithms_confirmation_folders() -> dict[tuple[str, int], object]:
    """(algorithm, seed) -> that run's reports/eval folder."""
    by_algo = Records(ROOT).algorithms_confirmation()
    return {(algo, seed): folder for algo, runs in by_algo.items() for seed, folder in runs.items()}


def test_the_other_algorithms_fly_the_confirmation_runs_frames_and_pairs_on_any_machine():
    """The same seed makes the same frames and pairs byte for byte, on the Intel Xeon of the
    confirmation run and on another CPU (the encoders' floating point may differ with the CPU)."""
    confirmation = {
        name_and_params(run)[1]["seed"]: run["data"]["outs"] for run in experiment_runs(read(CONFIRMATION_FILE))
    }
    for run in experiment_runs(read(ALGORITHMS_CONFIRMATION_FILE)):
        name, params = name_and_params(run)
        for data in ("data/raw", "data/pairs"):
            made, confirmed = run["data"]["outs"][data]["hash"], confirmation[params["seed"]][data]["hash"]
            assert made == confirmed, f"{name}'s {data} is not the confirmation run's seed {params['seed']}'s"


def test_the_other_algorithms_confirmation_runs_are_the_confirmation_params_with_only_the_algo_changed(
    default_params_document,
):
    runs = evaluated_runs(read(ALGORITHMS_CONFIRMATION_FILE))
    folders = algorithms_confirmation_folders()
    assert sorted(folders) == sorted((params["algo"], params["seed"]) for _, _, params in runs)
    for name, evaluations, params in runs:
        assert params["algo"] != default_params_document["algo"], f"{name} is the default algorithm's"
        expected = {**confirmation_params(default_params_document, params["seed"]), "algo": params["algo"]}
        assert trained_with(params) == trained_with(expected), f"{name} differs in more than the algorithm"
        assert set(evaluations) == {name for name in PARAMS.curricula if name not in PARAMS.generated}
        for curriculum, metrics in evaluations.items():
            file = folders[(params["algo"], params["seed"])] / curriculum / "metrics.json"
            recorded = json.loads(file.read_text(encoding="utf-8"))
            assert as_exp_show_records(recorded) == metrics, f"{name}: {curriculum}'s metrics.json is not the run's"


def test_the_comparison_page_quotes_the_committed_experiments():
    experiments = read(EXPERIMENTS_FILE)
    assert set(runs_by_algo(experiments)) == set(ALGOS)
    page = (ROOT / "reports/comparison.md").read_text(encoding="utf-8")
    assert comparison_markdown(experiments).strip() in page


def locked_hashes() -> dict[str, str]:
    """Output path -> the md5 ``dvc.lock`` records for it."""
    lock = yaml.safe_load((ROOT / "dvc.lock").read_text(encoding="utf-8"))
    return {out["path"]: out["md5"] for stage in lock["stages"].values() for out in stage.get("outs", [])}


def test_the_shipped_agents_are_the_committed_runs():
    from pipeline.training.shipped import MANIFEST, SHIPPED, dvc_dir_hash, dvc_tree_hash, folder_md5s

    locked = locked_hashes()
    manifest = read(f"{SHIPPED.as_posix()}/{MANIFEST}")
    assert sorted(manifest["agents"]) == sorted(PARAMS.curricula)
    assert dvc_dir_hash(ROOT / SHIPPED / "encoders") == manifest["encoders"] == locked["models/encoders"]
    for curriculum in PARAMS.curricula:
        folder, shipped = ROOT / SHIPPED / curriculum, manifest["agents"][curriculum]
        # The run's folder, as dvc.lock records it, held exactly these files; the record is shipped as is.
        assert dvc_tree_hash(shipped["run_files"]) == shipped["run"] == locked[f"models/agents/{curriculum}"]
        assert folder_md5s(folder) == shipped["files"]
        assert shipped["files"]["agent.json"] == shipped["run_files"]["agent.json"]
        record = read(f"{SHIPPED.as_posix()}/{curriculum}/agent.json")
        assert record["curriculum"] == curriculum and record["steps"] == PARAMS.algos[record["algo"]].steps[curriculum]
        assert {path.name for path in folder.iterdir()} == {"model.zip", "agent.json"}  # no replay buffer


def test_the_shipped_agents_act_as_the_trained_ones():
    from pipeline.cli import ZERO_SHOT
    from pipeline.training.agents import load_agent
    from pipeline.training.shipped import ENCODERS, MANIFEST, SHIPPED, fingerprint_actions

    recorded = {}
    for folder in [SHIPPED, ZERO_SHOT / "kn"]:  # the reference run's, the Kannada zero-shot reference
        manifest = read(f"{folder.as_posix()}/{MANIFEST}")
        for name, shipped in manifest["agents"].items():
            recorded[folder / name] = np.array(shipped["fingerprint"]["actions"])
    for agent_dir, actions in recorded.items():
        model, _, _ = load_agent(ROOT / agent_dir, ROOT / agent_dir.parent / ENCODERS)
        # The fingerprint was taken on the machine that shipped the agents; another CPU's kernels may
        # round an action's last bit otherwise (an AMD EPYC does one of 32 by 1.2e-7 against the Intel
        # Xeon's), while any other agent acts differently by orders of magnitude more (checked below).
        np.testing.assert_allclose(fingerprint_actions(model), actions, rtol=0, atol=FINGERPRINT_ATOL)
        assert (ROOT / agent_dir / "model.zip").stat().st_size < 2_000_000
    for first, second in itertools.combinations(recorded.values(), 2):
        assert np.abs(first - second).max() > 1000 * FINGERPRINT_ATOL


def test_the_kannada_encoders_records_are_the_switch_alone_on_confirmation_seeds():
    record, by_language = read(KANNADA_ENCODERS_FILE), read(KANNADA_BY_LANGUAGE_FILE)
    assert all(
        "kn" in run["data"]["metrics"][EMBEDDING_METRICS]["data"]["pair_accuracy_by_language"] for run in by_language
    )
    for run in [*record, *by_language]:  # the switch alone, on confirmation seeds
        params = run["data"]["params"]["params.yaml"]["data"]
        assert params["pairs"]["languages"] == [*PARAMS.pairs.languages, "kn"] and params["seed"] in CONFIRMATION_SEEDS


KANNADA_SUITES = ["unseen_kannada", "mixed_kannada", "holdout_kannada"]


def test_the_kannada_zero_shot_reference_is_the_committed_runs_multi_agent():
    from pipeline.cli import ZERO_SHOT
    from pipeline.training.shipped import ENCODERS, MANIFEST, dvc_dir_hash, dvc_tree_hash, folder_md5s

    folder = ROOT / ZERO_SHOT / "kn"
    manifest = read(f"{(ZERO_SHOT / 'kn').as_posix()}/{MANIFEST}")
    (run,) = [run for run in read(KANNADA_FILE) if run["data"]["params"]["params.yaml"]["data"]["seed"] == 5]
    outs = {path: out["hash"] for path, out in run["data"]["outs"].items()}
    assert sorted(manifest["agents"]) == ["multi"]
    assert dvc_dir_hash(folder / ENCODERS) == manifest["encoders"] == outs["models/encoders"]
    shipped = manifest["agents"]["multi"]
    assert dvc_tree_hash(shipped["run_files"]) == shipped["run"] == outs["models/agents/multi"]
    assert folder_md5s(folder / "multi") == shipped["files"]
    assert shipped["files"]["agent.json"] == shipped["run_files"]["agent.json"]
    record = read(f"{(ZERO_SHOT / 'kn').as_posix()}/multi/agent.json")
    assert record["seed"] == 5 and "kn" not in record["languages"]  # trained without a Kannada phrase
    vocabulary = json.loads((folder / ENCODERS / "vocabulary.json").read_text(encoding="utf-8"))
    assert set("ಮೇಲಿನಕೇಂದ್ರಮಧ್ಯಎಡಕೆಳಗಿನಬಲ") <= set(vocabulary)  # its encoders learned Kannada's letters


def kannada_runs() -> dict[int, tuple[str, dict, dict]]:
    """Seed -> (experiment name, curriculum -> its metrics, its params) of each Kannada zero-shot run."""
    runs = {}
    for name, evaluations, params in evaluated_runs(read(KANNADA_FILE)):
        assert params["seed"] not in runs, f"seed {params['seed']} recorded twice"
        runs[params["seed"]] = (name, evaluations, params)
    return runs


def test_the_kannada_runs_never_train_their_agent_on_kannada(default_params_document):
    runs = kannada_runs()
    assert 5 in runs and set(runs) <= set(CONFIRMATION_SEEDS)  # the confirmation seeds: none chose a default
    folders = {int(folder.parent.name[4:]): folder for folder in Records(ROOT).run_folders(KANNADA_RUNS).values()}
    assert sorted(folders) == sorted(runs), "one folder per run, the folders its block is made from"
    for seed, (name, evaluations, params) in sorted(runs.items()):
        defaults = confirmation_params(default_params_document, seed)
        expected = {
            **defaults,
            "pairs": {**defaults["pairs"], "languages": [*defaults["pairs"]["languages"], "kn"]},
            "evaluate": {
                **defaults["evaluate"],
                "suites": {
                    **defaults["evaluate"]["suites"],
                    "multi": [*defaults["evaluate"]["suites"]["multi"], *KANNADA_SUITES],
                },
            },
            "sac": {**defaults["sac"], "steps": {**defaults["sac"]["steps"], "telugu": 10_000, "generated": 10_000}},
        }
        assert trained_with(params) == trained_with(expected), f"{name} is not the documented Kannada run"
        assert "kn" not in params["curricula"]["multi"]["languages"]  # zero-shot: never a Kannada phrase in training
        recorded = json.loads((folders[seed] / "multi" / "metrics.json").read_text(encoding="utf-8"))
        assert as_exp_show_records(recorded) == evaluations["multi"], f"{name}: the multi metrics are not the run's"
        assert set(KANNADA_SUITES) <= set(recorded)
