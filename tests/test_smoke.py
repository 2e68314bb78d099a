"""End to end: the real ``dvc repro`` on tiny params, in a temporary git copy of the project.

This is the guard that ``dvc.yaml`` is wired right: every stage runs, writes what it declares,
a second run does nothing, and a param change reruns only the stages that read it.
"""

import json
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from conftest import git_copy, policy_parameters, run, shown_numbers, stage_env, with_overrides

from pipeline.config.params import RECORD_VARIABLE
from pipeline.evaluation.evaluate import BASELINES, HOLDOUT_PARTS, SUMMARY_KEYS
from pipeline.evaluation.parting import KINDS
from pipeline.evaluation.policies import ABLATIONS
from pipeline.training.warmup import CLONED_STD, CLONING_EPOCHS

STAGES = (
    "collect",
    "pairs",
    "data_report",
    "train_encoders",
    "embedding_report",
    "train_agent",
    "evaluate@telugu",
    "evaluate@multi",
    "evaluate@generated",
    "report",
)
MAX_FIGURE_BYTES = 400_000  # small enough to commit
PARAMS_READ = "params_read.tsv"  # beside the project: what each stage of its `dvc repro` read
EMBEDDING_REPORT_FILES = (
    "metrics.json",
    "README.md",
    "text_umap.png",
    "text_umap.csv",
    "image_umap.png",
    "image_umap.csv",
    "table2.md",
    "text_similarity.png",
    "text_similarity.csv",
)


def dvc(*args: str, cwd: Path) -> str:
    return run([sys.executable, "-m", "dvc", *args], cwd)


@pytest.fixture(scope="module")
def project(tmp_path_factory, tiny_params_document) -> Path:
    """A git copy of the working tree (tracked and new files) with tiny params, after `dvc repro`."""
    dest = git_copy(tmp_path_factory.mktemp("project"), tiny_params_document)
    # Each stage's process (and those it starts) records the params keys it reads.
    result = subprocess.run(
        [sys.executable, "-m", "dvc", "repro"],
        cwd=dest,
        env={**stage_env(), RECORD_VARIABLE: str(dest.parent / PARAMS_READ)},
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, f"dvc repro failed:\n{result.stdout}\n{result.stderr}"
    return dest


def test_dvc_repro_runs_every_stage_and_writes_its_outputs(project, tiny_params_document):
    frames = pd.read_parquet(project / "data/raw/frames.parquet")
    assert len(frames) == 9 * tiny_params_document["collect"]["frames_per_region"]
    assert all((project / "data/raw" / f).is_file() for f in frames.file)
    pairs = pd.read_parquet(project / "data/pairs/pairs.parquet")
    assert len(pairs) == 4 * tiny_params_document["pairs"]["per_language"]
    for name in ("pairs.png", "counts.md", "counts.csv"):
        assert (project / "reports/data" / name).stat().st_size > 0
    for name in ("weights.pt", "vocabulary.json", "config.json"):
        assert (project / "models/encoders" / name).is_file()


def test_embedding_report_writes_every_file_it_declares(project):
    for name in EMBEDDING_REPORT_FILES:
        assert (project / "reports/embeddings" / name).stat().st_size > 0, name
    metrics = json.loads((project / "reports/embeddings/metrics.json").read_text())
    assert set(metrics["retrieval_top1"]) == {"en", "te", "ta", "ml"}
    assert 0.0 <= metrics["cross_language_agreement"] <= 1.0


def markdown_tables(text: str) -> list[list[str]]:
    """The tables of a Markdown page, each as its lines (a table: consecutive lines starting with '|')."""
    tables, current = [], []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            current.append(line)
        elif current:
            tables.append(current)
            current = []
    return tables


@pytest.mark.parametrize("page", ["reports/embeddings/README.md", "reports/README.md", "reports/data/counts.md"])
def test_every_table_row_has_as_many_cells_as_its_header(project, page):
    tables = markdown_tables((project / page).read_text(encoding="utf-8"))
    assert tables, page
    for table in tables:
        cells = [len(line.strip().strip("|").split("|")) for line in table]
        assert len(set(cells)) == 1, "\n".join(table)


@pytest.mark.parametrize("curriculum", ["telugu", "multi", "generated"])
def test_tiny_agents_are_trained_for_every_curriculum(project, tiny_params_document, curriculum):
    record = json.loads((project / "models/agents" / curriculum / "agent.json").read_text())
    assert record["algo"] == "sac" and record["curriculum"] == curriculum
    assert record["steps"] >= 200 and len(record["encoder_checksum"]) == 64
    # Its hyperparameters as it trained with them: the Telugu agent's own batch (tiny params), resolved.
    own = tiny_params_document["sac"]["per_curriculum"].get(curriculum, {})
    assert record["settings"]["hyperparameters"] == {**tiny_params_document["sac"]["hyperparameters"], **own}
    assert "per_curriculum" not in record["settings"] and (curriculum != "telugu" or own)
    assert (project / "models/agents" / curriculum / "model.zip").is_file()
    assert (project / "reports/training" / curriculum / "plots/metrics/eval/success_rate.tsv").is_file()
    diagnostics = project / "reports/training" / curriculum / "diagnostics/plots/metrics"
    assert (diagnostics / "time/fps.tsv").is_file() and (diagnostics / "train/actor_loss.tsv").is_file()
    assert not (project / "models/checkpoints" / curriculum).exists()  # a finished run clears it


def test_metrics_and_plots_are_wired(project):
    shown = dvc("metrics", "show", cwd=project)
    assert "pair_accuracy" in shown and "best_validation_loss" in shown
    plots = json.loads(dvc("plots", "show", "--json", cwd=project))
    assert not plots.get("errors"), plots.get("errors")  # every declared plot file is there
    assert "loss.tsv" in json.dumps(plots["data"]["encoder loss (paper Figure 6)"])
    assert not any("diagnostics" in name for name in plots["data"])  # SB3's own: asked for by path
    dvc("plots", "show", "-o", "plots-page", cwd=project)
    page = (project / "plots-page" / "index.html").read_text(encoding="utf-8")
    assert "vegaEmbed" in page and not re.search(r"<script[^>]+src=", page)  # Vega inlined: renders offline
    shutil.rmtree(project / "plots-page")
    diagnostics = "reports/training/telugu/diagnostics/plots/metrics"
    asked = json.loads(dvc("plots", "show", "--json", diagnostics, cwd=project))
    assert f"{diagnostics}/train/critic_loss.tsv" in asked["data"]


def test_the_headline_metrics_fit_a_terminal(project):
    files = [
        f"reports/eval/{c}/{rate}.json" for rate in ("success", "faithful") for c in ("telugu", "multi", "generated")
    ]
    shown = dvc("metrics", "show", *files, cwd=project)
    lines = shown.strip().splitlines()
    assert len(lines) == 1 + len(files) and max(map(len, lines)) <= 120, shown
    assert "holdout" in lines[0] and "unseen_multi" in lines[0]


@pytest.mark.parametrize(
    ("curriculum", "suites"),
    [
        ("telugu", ["seen", "unseen_telugu", "holdout"]),
        ("multi", ["seen", "mixed", "unseen_multi", "holdout"]),
        ("generated", ["seen", "mixed", "unseen_telugu", "unseen_multi", "holdout"]),
    ],
)
def test_evaluation_writes_metrics_per_suite_and_every_episode(project, tiny_params_document, curriculum, suites):
    folder = project / "reports/eval" / curriculum
    languages = sorted(tiny_params_document["curricula"][curriculum]["languages"])
    paper_experiment = languages in (["te"], ["en", "ml", "ta", "te"])  # Telugu alone, or the four
    metrics = json.loads((folder / "metrics.json").read_text())
    assert list(metrics) == suites
    parts = json.loads((folder / "holdout_parts.json").read_text())  # the holdout split by the bottom sides
    assert set(parts) <= set(HOLDOUT_PARTS) and parts
    assert sum(part["episodes"] for part in parts.values()) == metrics["holdout"]["episodes"]
    for name, entry in {**metrics, **parts}.items():
        assert set(entry) == {*SUMMARY_KEYS, "paper_published"}
        # the paper gives every SAC average but the holdout's, `seen`'s for its experiments' languages only
        published = not name.startswith("holdout") and (name != "seen" or paper_experiment)
        assert (entry["paper_published"] is not None) == published, name
        low, high = entry["success_ci95"]
        assert 0 <= low <= entry["success_rate"] <= high <= 1
    swapped_keys = {"went_to_shown_rate", "went_to_shown_ci95"}  # how often the region shown was entered first
    for condition in (*BASELINES, *(f"ablations/{a}" for a in ABLATIONS)):
        other = json.loads((folder / f"{condition}.json").read_text())
        extra = swapped_keys if condition.endswith("text_swapped") else set()
        assert list(other) == suites and set(other["seen"]) == {*SUMMARY_KEYS, *extra}, condition
    same_start = json.loads((folder / "same_start.json").read_text())  # each episode's paths from one env seed
    assert list(same_start) == suites
    machine = json.loads((folder / "machine.json").read_text())
    assert set(machine) == {"trained_on", "evaluated_on"} and "cores" in machine["evaluated_on"]
    paths = pd.read_csv(folder / "paths.csv")
    assert len(paths) == sum(metrics[name]["episodes"] for name in suites)  # 1 episode per path
    holdout = paths[paths.suite == "holdout"]
    assert holdout.through_bottom_sides.sum() == parts.get("holdout_sides", {}).get("episodes", 0)
    assert {f"{c}_success_rate" for c in (*BASELINES, *ABLATIONS)} <= set(paths.columns)
    assert {"tour_faithful_rate", "text_swapped_went_to_shown_rate"} <= set(paths.columns)
    for name, entry in same_start.items():  # 1 episode a path: every two paths of the suite make one pair
        count = int((paths.suite == name).sum())
        assert sum(entry[f"{kind}_pairs"] for kind in KINDS) == count * (count - 1) // 2, name
        assert len(entry) == 10 and 0 <= entry["faithful_rate"] <= 1, name
    episodes = pd.read_parquet(project / "data/eval" / curriculum / "episodes.parquet")
    conditions = {"agent", *BASELINES, *ABLATIONS}
    assert set(episodes.condition) == conditions and len(episodes) == len(conditions) * len(paths)
    assert not episodes[episodes.condition != "text_swapped"].went_to_shown.any()


def test_evaluation_records_do_not_depend_on_the_worker_processes(project, monkeypatch):
    """The stage flies each condition's paper and holdout suites in parallel processes; one condition
    flown here, in this process, gives the very episodes the stage wrote, in the same order."""
    from pipeline.evaluation.evaluate import episodes_table
    from pipeline.stages.evaluate import fly_condition

    monkeypatch.chdir(project)
    written = pd.read_parquet(project / "data/eval/telugu/episodes.parquet")
    for condition in ("agent", "text_shuffled"):
        here = episodes_table(fly_condition("telugu", condition, False) + fly_condition("telugu", condition, True))
        here = here.to_pandas()
        there = written[written.condition == condition].reset_index(drop=True)
        assert len(here) == len(there) > 0
        pd.testing.assert_frame_equal(
            here.drop(columns=["trajectory_x", "trajectory_y"]), there.drop(columns=["trajectory_x", "trajectory_y"])
        )


def test_dvc_metrics_show_stays_readable(project):
    shown = dvc("metrics", "show", "--json", cwd=project)
    document = json.loads(shown)
    files = next(iter(document.values()))["data"]
    checked = (
        "metrics.json",
        "pilot.json",
        "tour.json",
        "same_start.json",
        "ablations/text_zeroed.json",
        "ablations/text_swapped.json",
    )
    for name in checked:
        data = files[f"reports/eval/generated/{name}"]["data"]
        assert shown_numbers(data) <= 60, name


def test_the_report_renders_with_every_picture_it_links(project):
    page = (project / "reports/README.md").read_text(encoding="utf-8")
    for table in ("paper Table 3", "paper Table 4", "paper Table 5", "Headline"):
        assert table in page
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", page)
    assert any(link.endswith(".gif") for link in links) and any(link.endswith(".png") for link in links)
    for link in links:
        file = project / "reports" / link
        assert file.is_file(), link
        assert 0 < file.stat().st_size < MAX_FIGURE_BYTES, link
    assert "ఎగువ కేంద్రం" in page  # paths in their own scripts
    assert page.count("The same start, other instructions") == page.count("### ")  # one a suite
    shown = dvc("metrics", "show", cwd=project)
    assert "reports/eval/telugu/metrics.json" in shown and "unseen_telugu" in shown


def test_fly_prints_the_flight_and_writes_a_gif(project):
    gif = project / "flight.gif"
    result = subprocess.run(
        [sys.executable, "-m", "pipeline", "fly", "top center, మధ్య కుడి, நடு மையம், bottom center", "--gif", str(gif)],
        cwd=project,
        capture_output=True,
        text=True,
    )
    assert result.returncode in (0, 1), result.stderr  # 1: the tiny agent's flight fails
    assert "paper reading" in result.stdout and "strict reading" in result.stdout and "waypoints" in result.stdout
    assert gif.stat().st_size > 0
    bad = subprocess.run(
        [sys.executable, "-m", "pipeline", "fly", "top center, middle centre"],
        cwd=project,
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "middle centre" in bad.stderr and "Traceback" not in bad.stderr


def test_every_stage_reads_only_the_params_dvc_yaml_declares_for_it(project):
    from dvc.dependency.param import ParamsDependency
    from dvc.repo import Repo

    with Repo(str(project)) as repo:
        declared = {
            stage.name: [key for dep in stage.deps if isinstance(dep, ParamsDependency) for key in dep.params]
            for stage in repo.index.stages
        }
    read: dict[str, set[str]] = {}
    for line in (project.parent / PARAMS_READ).read_text(encoding="utf-8").splitlines():
        stage, key = line.split("\t")
        read.setdefault(stage, set()).add(key)
    assert set(read) == set(declared)  # every stage ran and read its params
    for stage, keys in read.items():
        undeclared = sorted(k for k in keys if not any(k == d or k.startswith(f"{d}.") for d in declared[stage]))
        assert undeclared == [], f"{stage} reads params that dvc.yaml does not declare for it"


def test_outputs_and_experiments_move_between_machines_through_a_dvc_remote(project, tmp_path):
    """As two machines share a run: the pipeline's outputs and an experiment pushed to a DVC remote
    (a local folder) and a git remote (a bare repository), pulled into a fresh clone, read back."""
    machine, origin, storage = tmp_path / "machine", tmp_path / "origin.git", tmp_path / "storage"
    shutil.copytree(project, machine, symlinks=True)
    run(["git", "init", "-q", "--bare", str(origin)], tmp_path)
    dvc("remote", "add", "-d", "storage", str(storage), cwd=machine)
    run(["git", "add", "-A"], machine)
    run(["git", "commit", "-q", "-m", "the run"], machine)
    run(["git", "remote", "add", "origin", str(origin)], machine)
    run(["git", "push", "-q", "origin", "HEAD:main"], machine)
    dvc("push", cwd=machine)
    dvc("exp", "save", "-n", "shared-run", cwd=machine)
    dvc("exp", "push", "origin", "shared-run", cwd=machine)

    other = tmp_path / "other"
    run(["git", "clone", "-q", "--branch", "main", str(origin), str(other)], tmp_path)
    assert not (other / "models/agents/telugu").exists()
    dvc("pull", cwd=other)
    for folder in ("data/pairs", "models/encoders", "models/agents/telugu"):
        assert file_bytes(other / folder) == file_bytes(machine / folder), folder
    dvc("exp", "pull", "origin", "shared-run", cwd=other)
    shown = json.loads(dvc("exp", "show", "--json", cwd=other))
    (tmp_path / "runs.json").write_text(json.dumps(shown))
    summary = run(
        [sys.executable, "-m", "pipeline", "compare", "--seeds", "--input", str(tmp_path / "runs.json")], other
    )
    assert "| sac | telugu | seen | 0 |" in summary


def test_second_repro_does_nothing(project):
    output = dvc("repro", cwd=project)
    assert "Running stage" not in output
    assert "up to date" in dvc("status", cwd=project)


def test_dag_shows_the_stages(project):
    output = dvc("dag", cwd=project)
    assert all(stage in output for stage in STAGES)


def test_a_param_change_reruns_only_the_stages_that_read_it(project, tiny_params_document):
    changed = with_overrides(tiny_params_document, {"data_report": {"samples": 4}})
    (project / "params.yaml").write_text(yaml.safe_dump(changed, allow_unicode=True), encoding="utf-8")
    try:
        dry = dvc("repro", "--dry", cwd=project)
        assert "Running stage 'data_report'" in dry
        assert "Running stage 'collect'" not in dry and "Running stage 'pairs'" not in dry
    finally:
        (project / "params.yaml").write_text(yaml.safe_dump(tiny_params_document, allow_unicode=True), encoding="utf-8")


def test_an_evaluation_param_change_reruns_only_evaluate_and_report(project, tiny_params_document):
    changed = with_overrides(tiny_params_document, {"evaluate": {"episodes": 2}})
    (project / "params.yaml").write_text(yaml.safe_dump(changed, allow_unicode=True), encoding="utf-8")
    try:
        dry = dvc("repro", "--dry", cwd=project)
        ran = set(re.findall(r"Running stage '([^']+)'", dry))
        assert ran == {"evaluate@telugu", "evaluate@multi", "evaluate@generated", "report"}
    finally:
        (project / "params.yaml").write_text(yaml.safe_dump(tiny_params_document, allow_unicode=True), encoding="utf-8")


def test_another_algorithms_settings_leave_the_agents_up_to_date(project, tiny_params_document):
    """train_agent depends on the selected algorithm's section only (``${algo}`` in dvc.yaml)."""
    changed = with_overrides(tiny_params_document, {"ppo": {"n_envs": 3}, "ddpg": {"action_noise_sigma": 0.2}})
    (project / "params.yaml").write_text(yaml.safe_dump(changed, allow_unicode=True), encoding="utf-8")
    try:
        assert "up to date" in dvc("status", "train_agent", cwd=project)
        sac = with_overrides(tiny_params_document, {"sac": {"n_envs": 1}})
        (project / "params.yaml").write_text(yaml.safe_dump(sac, allow_unicode=True), encoding="utf-8")
        assert "modified:           sac" in dvc("status", "train_agent", cwd=project)
    finally:
        (project / "params.yaml").write_text(yaml.safe_dump(tiny_params_document, allow_unicode=True), encoding="utf-8")


def test_dvc_exp_run_with_another_algo_retrains_only_the_agents(project, tiny_params_document):
    """The experiments leave their results in the workspace. Every algorithm trains through the real
    stage: SAC (SBX) above, PPO (SB3) and DDPG (SBX) here, with the pilot warm-up asked for: the
    off-policy DDPG flies it into its buffer, the on-policy PPO clones it. Up to ``train_agent``
    only (its evaluation is the SAC one's code, run above)."""
    for algo, backend in (("ppo", "sb3"), ("ddpg", "sbx")):
        overrides = ["-S", f"algo={algo}", "-S", f"{algo}.backend={backend}", "-S", "training.pilot_steps=120"]
        output = dvc("exp", "run", "train_agent", *overrides, cwd=project)
        assert "Running stage 'train_agent'" in output
        assert "Running stage 'train_encoders'" not in output and "Running stage 'collect'" not in output
        assert ("cloned the scripted pilot into ppo (120 steps)" in output) == (algo == "ppo")
        for curriculum in ("telugu", "multi", "generated"):
            record = json.loads((project / "models/agents" / curriculum / "agent.json").read_text())
            assert record["algo"] == algo and record["settings"]["backend"] == backend
            warmup = {"steps": 120, "noise": tiny_params_document["training"]["pilot_noise"], "seed": 0}
            assert record.get("pilot_warmup") == (warmup if algo == "ddpg" else None)
            cloning = {**warmup, "epochs": CLONING_EPOCHS, "std": CLONED_STD}
            assert record.get("pilot_cloning") == (cloning if algo == "ppo" else None)


def file_bytes(folder: Path) -> dict[str, bytes]:
    return {f.relative_to(folder).as_posix(): f.read_bytes() for f in sorted(folder.rglob("*")) if f.is_file()}


def training_outcome(project: Path, curriculum: str) -> tuple[list, dict, dict]:
    """A trained agent's learned arrays, its final evaluation, and its curves (steps and values)."""
    from pipeline.config.algorithms import algorithm

    folder = project / "models/agents" / curriculum
    record = json.loads((folder / "agent.json").read_text())
    model = algorithm(record["algo"], record["settings"]["backend"]).load(folder / "model.zip")
    curves = {
        str(path.relative_to(project)): pd.read_csv(path, sep="\t")[["step", path.stem]].values.tolist()
        for path in sorted((project / "reports/training" / curriculum / "plots/metrics").rglob("*.tsv"))
    }
    return policy_parameters(model), record["final_evaluation"], curves


def test_curricula_trained_at_once_are_those_trained_alone(project, tmp_path, tiny_params_document):
    """The stage trains its curricula at once, one process each; one after the other
    (GUIDED_LANDER_JOBS=1), each alone on the machine, they come out the same, array for array."""
    copy = tmp_path / "project"
    shutil.copytree(project, copy, symlinks=True)
    (copy / "params.yaml").write_text(yaml.safe_dump(tiny_params_document, allow_unicode=True), encoding="utf-8")
    output = run([sys.executable, "-m", "pipeline.stages.train_agent"], copy)
    assert all(f"train_agent {c}" in output for c in ("telugu", "multi", "generated"))  # a bar each
    at_once = {c: training_outcome(copy, c) for c in ("telugu", "generated")}
    run([sys.executable, "-m", "pipeline.stages.train_agent"], copy, extra_env={"GUIDED_LANDER_JOBS": "1"})
    alone = {c: training_outcome(copy, c) for c in at_once}
    for curriculum, (parameters, final, curves) in at_once.items():
        assert final == alone[curriculum][1] and curves == alone[curriculum][2], curriculum
        for mine, theirs in zip(parameters, alone[curriculum][0], strict=True):
            np.testing.assert_array_equal(mine, theirs)


def test_a_training_killed_part_way_resumes_and_ends_as_if_never_stopped(project, tmp_path):
    copy = tmp_path / "project"
    shutil.copytree(project, copy, symlinks=True)
    stage = [sys.executable, "-m", "pipeline.stages.train_agent", "telugu"]
    params = yaml.safe_load((copy / "params.yaml").read_text(encoding="utf-8"))
    params["sac"]["steps"]["telugu"] = 300  # checkpoints every 100 steps
    (copy / "params.yaml").write_text(yaml.safe_dump(params, allow_unicode=True), encoding="utf-8")
    run(stage, copy)
    uninterrupted = training_outcome(copy, "telugu")

    checkpoints = copy / "models/checkpoints/telugu"
    training = subprocess.Popen(stage, cwd=copy, env=stage_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while not list(checkpoints.glob("step-*")) and training.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    training.send_signal(signal.SIGKILL)
    assert training.wait() == -signal.SIGKILL, "the training ended before its first checkpoint"
    resumed = run(stage, copy)
    assert "resuming telugu from a checkpoint" in resumed
    parameters, final, curves = training_outcome(copy, "telugu")
    assert final == uninterrupted[1] and curves == uninterrupted[2]
    for mine, theirs in zip(parameters, uninterrupted[0], strict=True):
        np.testing.assert_array_equal(mine, theirs)
    assert not checkpoints.exists()


def test_a_stage_killed_after_a_curriculum_finished_does_not_train_it_again(project, tmp_path):
    """One after the other (GUIDED_LANDER_JOBS=1): killed once the first curriculum is done, the
    stage has not touched its outputs (they are swapped in when every curriculum is done); its rerun
    in a workspace without them (as a killed ``dvc exp run`` leaves it) puts the finished
    curriculum's as the stopped run made them, record (wall time included) and curves, and trains
    the rest; at the end no checkpoint is left."""
    copy = tmp_path / "project"
    shutil.copytree(project, copy, symlinks=True)
    environment = {**stage_env(), "GUIDED_LANDER_JOBS": "1"}
    stage = [sys.executable, "-m", "pipeline.stages.train_agent"]
    checkpoints = copy / "models/checkpoints"
    untouched = {c: file_bytes(copy / "models/agents" / c) for c in ("telugu", "multi", "generated")}
    training = subprocess.Popen(stage, cwd=copy, env=environment, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while not list(checkpoints.glob("*/finished")) and training.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    training.send_signal(signal.SIGKILL)
    assert training.wait() == -signal.SIGKILL, "the stage ended before it was killed"
    (first,) = [folder.parent.name for folder in checkpoints.glob("*/finished")]
    # The outputs as they were (what the stopped run built is beside them, in .<curriculum>.building).
    assert {c: file_bytes(copy / "models/agents" / c) for c in untouched} == untouched
    finished = checkpoints / first / "finished"
    kept = {"record": (finished / "model" / "agent.json").read_bytes(), "report": file_bytes(finished / "report")}
    for outputs in ("models/agents", "reports/training"):
        shutil.rmtree(copy / outputs)

    output = run(stage, copy, extra_env={"GUIDED_LANDER_JOBS": "1"})
    assert f"{first} had finished in a stopped run of the stage: its outputs restored" in output, output
    trained = [c for c in ("telugu", "multi", "generated") if re.search(rf"train_agent: \w+ on {c}, ", output)]
    assert sorted(trained) == sorted({"telugu", "multi", "generated"} - {first}), output
    assert (copy / "models/agents" / first / "agent.json").read_bytes() == kept["record"]  # the model's md5 in it
    assert file_bytes(copy / "reports/training" / first) == kept["report"]
    assert all((copy / "models/agents" / c / "model.zip").exists() for c in trained)
    assert not [p for p in checkpoints.iterdir() if p.is_dir()]  # the runs' lock files stay beside


MADE_UP_PHRASES = {  # a made-up language in Latin letters: no font to install
    "top left": "zup lof",
    "top center": "zup mido",
    "top right": "zup rak",
    "middle left": "mel lof",
    "middle center": "mel mido",
    "middle right": "mel rak",
    "bottom left": "dun lof",
    "bottom center": "dun mido",
    "bottom right": "dun rak",
}


def test_a_language_is_its_lexicon_entry_and_nothing_else(project, tmp_path):
    """Adding a language to the lexicon and to ``pairs.languages`` is all the data stages and the
    encoders need: its pairs, counts, retrieval and plots follow."""
    copy = tmp_path / "project"
    shutil.copytree(project, copy, symlinks=True)
    lexicon_file = copy / "pipeline/language/lexicon.json"
    lexicon = json.loads(lexicon_file.read_text(encoding="utf-8"))
    lexicon["languages"]["xx"] = {"name": "Made-up", "script": "Latin", "phrases": MADE_UP_PHRASES}
    lexicon_file.write_text(json.dumps(lexicon, ensure_ascii=False), encoding="utf-8")
    params = yaml.safe_load((copy / "params.yaml").read_text(encoding="utf-8"))
    params["pairs"]["languages"] = [*params["pairs"]["languages"], "xx"]
    (copy / "params.yaml").write_text(yaml.safe_dump(params, allow_unicode=True), encoding="utf-8")
    dvc("repro", "data_report", "embedding_report", cwd=copy)
    pairs = pd.read_parquet(copy / "data/pairs/pairs.parquet")
    assert set(pairs.language) == {"en", "te", "ta", "ml", "xx"}
    assert (pairs.language == "xx").sum() == params["pairs"]["per_language"]
    assert "xx" in (copy / "reports/data/counts.csv").read_text(encoding="utf-8")
    metrics = json.loads((copy / "reports/embeddings/metrics.json").read_text())
    assert set(metrics["retrieval_top1"]) == {"en", "te", "ta", "ml", "xx"}
    umap = pd.read_csv(copy / "reports/embeddings/text_umap.csv")
    assert set(umap.language) == {"en", "te", "ta", "ml", "xx"}


def test_a_language_added_to_the_runs_trained_agents_leaves_every_other_embedding(project, tmp_path):
    """``add-language`` on the tiny run's encoders: a made-up language in letters they never saw
    gets its own table, the trained languages embed byte for byte as before, and the run's own agent
    flies an instruction in it through the added encoders, nothing retrained."""
    copy = tmp_path / "project"
    shutil.copytree(project, copy, symlinks=True)
    lexicon_file = copy / "pipeline/language/lexicon.json"
    lexicon = json.loads(lexicon_file.read_text(encoding="utf-8"))
    greek = {
        region: phrase.translate(str.maketrans("zuplofmidrakeun", "ζυπλοφμιδρακευν"))
        for region, phrase in MADE_UP_PHRASES.items()
    }
    lexicon["languages"]["xx"] = {"name": "Made-up", "script": "Greek", "phrases": greek}
    lexicon_file.write_text(json.dumps(lexicon, ensure_ascii=False), encoding="utf-8")
    added = run([sys.executable, "-m", "pipeline", "add-language", "xx", "--pairs", "18", "--test-pairs", "18"], copy)
    assert "Made-up (xx) added to models/encoders in models/languages/xx: 18 pairs" in added
    check = (
        "import json, numpy as np\n"
        "from pipeline.embedding.guidance import Guidance\n"
        "before, after = Guidance('models/encoders'), Guidance('models/languages/xx')\n"
        "print(json.dumps({'added': list(after.added_languages), 'same': bool(np.array_equal("
        "before.text_embeddings[:-9], after.text_embeddings[:-9])), 'checksum': before.checksum == after.checksum}))\n"
    )
    result = json.loads(run([sys.executable, "-c", check], copy).strip().splitlines()[-1])
    assert result == {"added": ["xx"], "same": True, "checksum": True}
    flight = subprocess.run(
        [
            sys.executable,
            "-m",
            "pipeline",
            "fly",
            f"{greek['top center']}, {greek['middle left']}, {greek['bottom center']}",
        ],
        cwd=copy,
        capture_output=True,
        text=True,
    )
    assert flight.returncode in (0, 1), flight.stderr
    assert "Made-up: read through the encoders models/languages/xx (added by add-language)" in flight.stdout
    assert "using your own run's agent (models/agents/generated)" in flight.stdout
