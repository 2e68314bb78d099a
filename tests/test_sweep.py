"""``python -m pipeline sweep``: a grid of experiments as Ray tasks, pushed by the workers and pulled back.

The end-to-end tests run the real command on tiny params, on a local Ray with 2 CPUs, with a bare git
repository as the git remote and a folder as the DVC remote; the experiments stop at train_agent, whose
metrics (and the encoders' before them) depend on the seed.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import git_copy, run, stage_env

from pipeline.cluster.grid import Experiment, apply_overrides, check_experiments, grid
from pipeline.cluster.sweep import Remotes, SweepError, SweepSettings, TaskState, find_remotes, run_tasks
from pipeline.cluster.task import TaskFailed, TaskSpec, experiment_ref_prefix
from pipeline.core.errors import ParamsError

TARGET = "train_agent"
TELUGU_STEPS = 600  # long enough for a worker to be killed between the first checkpoint (100) and the end


# --- the grid ----------------------------------------------------------------------------------------


def test_the_grid_is_every_combination_the_last_axis_fastest():
    experiments = grid(["seed=range(10,12)", "algo=sac,ppo"])
    assert [e.overrides for e in experiments] == [
        ("seed=10", "algo=sac"),
        ("seed=10", "algo=ppo"),
        ("seed=11", "algo=sac"),
        ("seed=11", "algo=ppo"),
    ]
    assert experiments[0].name.startswith("sweep-seed10-algosac-")
    assert len({e.name for e in experiments}) == 4


def test_a_comma_inside_brackets_or_quotes_belongs_to_the_value():
    experiments = grid(["sac.net_arch=[64, 64],[256,256]", "curricula.telugu.languages=['te','ml']"])
    assert [e.overrides for e in experiments] == [
        ("sac.net_arch=[64, 64]", "curricula.telugu.languages=['te','ml']"),
        ("sac.net_arch=[256,256]", "curricula.telugu.languages=['te','ml']"),
    ]
    # Only the varying axis is spelled in the name; a git ref takes none of its brackets or spaces.
    assert experiments[0].name.startswith("sweep-net_arch64_64-")


def test_names_differ_with_the_fixed_overrides_and_the_targets():
    """A second sweep of another grid on the same commit never takes the first one's experiments for its own."""
    one, other, targeted = grid(["seed=1,2", "algo=sac"]), grid(["seed=1,2", "algo=ppo"]), grid(["seed=1,2"], [TARGET])
    names = [e.name for e in one + other + targeted]
    assert len(set(names)) == 6
    assert grid(["seed=1,2", "algo=sac"]) == one  # and the same grid gives the same names


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["seed"], "an override is KEY=VALUE"),
        (["seed=1,,2"], "an empty value between commas"),
        (["sac.net_arch=[64,64"], "unbalanced brackets"),
        (["seed=range(3,3)"], "has no value"),
        (["seed=1", "seed=2"], "names seed twice"),
    ],
)
def test_a_malformed_override_is_refused_naming_it(overrides, message):
    with pytest.raises(ParamsError, match=message):
        grid(overrides)


def test_a_name_prefix_is_what_a_git_ref_takes():
    assert grid(["seed=1,2"], prefix="ppo-dev.2")[0].name.startswith("ppo-dev.2-seed1-")
    for prefix in ("", "-x", "a b", "a/b", "a..b", "a~"):
        with pytest.raises(ParamsError, match="a name prefix is letters"):
            grid(["seed=1"], prefix=prefix)


def test_every_experiments_params_are_checked_before_any_task(default_params_document):
    experiments = grid(["seed=1,-1"])
    with pytest.raises(ParamsError, match=r"experiment sweep-seed1-\w+ \(seed=-1\): 'seed' must be an integer"):
        check_experiments(default_params_document, experiments)
    with pytest.raises(ParamsError, match=r"algo=a2c\).*sac, ppo, ddpg"):
        check_experiments(default_params_document, grid(["algo=sac,a2c"]))
    check_experiments(default_params_document, grid(["seed=1,2", "sac.net_arch=[64,64]"]))


def test_overrides_are_applied_as_dvc_exp_run_applies_them(default_params_document):
    applied = apply_overrides(
        default_params_document,
        ["seed=7", "sac.net_arch=[64, 64]", "+ppo.per_curriculum.x=1", "++ddpg.n_envs=2", "++ddpg.y=3"],
    )
    assert (
        applied["seed"] == 7 and applied["sac"]["net_arch"] == [64, 64] and applied["ppo"]["per_curriculum"]["x"] == 1
    )
    assert applied["ddpg"]["n_envs"] == 2 and applied["ddpg"]["y"] == 3
    assert default_params_document["seed"] == 0  # the document given is left as it was
    # dvc exp run refuses a new key without '+', and '+' on a key that is there: so does the sweep, before any task
    with pytest.raises(
        ParamsError, match=r"params.yaml has no curricula.generated.generate.weight; -S \+KEY=VALUE adds"
    ):
        apply_overrides(default_params_document, ["curricula.generated.generate.weight=3"])
    with pytest.raises(ParamsError, match=r"params.yaml has no ppo.per_curriculum; -S \+KEY"):
        apply_overrides(default_params_document, ["ppo.per_curriculum.x=1"])
    with pytest.raises(ParamsError, match=r"has seed already; -S seed=... overrides it"):
        apply_overrides(default_params_document, ["+seed=1"])
    with pytest.raises(ParamsError, match="names seed twice"):
        grid(["seed=1,2", "++seed=3"])


def test_the_progress_reader_finds_the_stage_and_the_bars_steps_per_second(tmp_path):
    from pipeline.cluster.task import ProgressReader

    class Board:
        def __init__(self):
            self.updates = []
            self.update = self

        def remote(self, *args):
            self.updates.append(args)

    board = Board()
    spec = TaskSpec("e", (), (), "c" * 40, "", "", "", "", str(tmp_path), board)
    with open(tmp_path / "log", "wb") as log:
        reader = ProgressReader(spec, log)
        reader.feed(b"Running stage 'train_agent':\n> python -m pipeline.stages.train_agent\n")
        reader.feed(b"\rtrain_agent telugu:  45%|####5     | 90000/200000 [01:51<02:15, 812.31step/s]")
        reader.feed(b"\rtrain_agent multi:  10%|#         | 20000/200000 [01:51<02:15, 1234.5step/s]")
        reader.flush(force=True)
        assert board.updates[-1] == ("e", "running", "train_agent: telugu 45% 812 step/s, multi 10% 1,234 step/s")
        reader.feed(b"Running stage 'train_encoders':\n")
        reader.feed(b"\rtrain_encoders:   0%|          | 0/600 [00:00<?, ?epoch/s]")
        reader.feed(
            b"\rtrain_encoders:   2%|          | 12/600 [00:14<11:39,  1.17s/epoch, best_epoch=9, train=0.5505]"
        )
        reader.flush(force=True)
    assert board.updates[-1] == ("e", "running", "train_encoders: 2% 1.17 s/epoch")
    assert (tmp_path / "log").read_bytes().startswith(b"Running stage 'train_agent'")


# --- what the sweep refuses before any task -----------------------------------------------------------


@pytest.fixture
def bare_project(tmp_path):
    """A committed repository with a bare git remote holding its commit, and no DVC remote."""
    project, remote = tmp_path / "project", tmp_path / "remote.git"
    project.mkdir()
    (project / "params.yaml").write_text("seed: 0\n")
    for args in (["git", "init", "-q", "-b", "main"], ["dvc", "init", "-q"], ["git", "add", "-A"]):
        run(args if args[0] == "git" else [sys.executable, "-m", *args], project)
    run(["git", "commit", "-q", "-m", "one"], project)
    run(["git", "init", "-q", "--bare", str(remote)], tmp_path)
    run(["git", "remote", "add", "origin", str(remote)], project)
    run(["git", "push", "-q", "origin", "main"], project)
    return project


def test_the_sweep_refuses_what_the_workers_could_not_run(bare_project):
    with pytest.raises(SweepError, match="no git remote 'elsewhere'.*git remote add elsewhere URL"):
        find_remotes(bare_project, "elsewhere", None)
    with pytest.raises(SweepError, match="no DVC remote: .*dvc remote add -d NAME URL"):
        find_remotes(bare_project, "origin", None)
    run([sys.executable, "-m", "dvc", "remote", "add", "-d", "store", "../store"], bare_project)
    run(["git", "commit", "-q", "-am", "a DVC remote"], bare_project)
    with pytest.raises(SweepError, match=r"commit \w{7} is on no branch of the git remote 'origin'.*git push origin"):
        find_remotes(bare_project, "origin", None)
    run(["git", "push", "-q", "origin", "main"], bare_project)
    (bare_project / "params.yaml").write_text("seed: 1\n")
    with pytest.raises(SweepError, match="this workspace changes params.yaml: commit"):
        find_remotes(bare_project, "origin", None)
    run(["git", "checkout", "-q", "params.yaml"], bare_project)
    with pytest.raises(SweepError, match="no DVC remote 'other'; the project's: store"):
        find_remotes(bare_project, "origin", "other")
    remotes = find_remotes(bare_project, "origin", None)
    # A relative DVC remote is relative to .dvc/, as DVC reads it: the workers get the absolute path.
    assert remotes.dvc_remote == "store" and remotes.dvc_url == str((bare_project.parent / "store").resolve())


def test_an_unknown_target_is_refused_naming_the_stages():
    from conftest import ROOT

    from pipeline.cluster.sweep import check_targets

    check_targets(ROOT, ["train_agent", "evaluate@telugu"])
    with pytest.raises(SweepError, match=r"no stage 'train' in dvc.yaml; its stages: collect, pairs, .*evaluate@multi"):
        check_targets(ROOT, ["train"])


def test_the_command_refuses_a_bad_value_before_anything_runs(capsys):
    from pipeline.cli import main

    assert main(["sweep", "-S", "seed=1,x", "-S", "algo=sac"]) == 2
    assert "error: experiment sweep-seedx-" in capsys.readouterr().err


# --- the tasks on a local Ray -------------------------------------------------------------------------


# Ray starts its processes with fork and exec at once, in this process where JAX's threads run.
@pytest.mark.filterwarnings("ignore:os.fork\\(\\) was called:RuntimeWarning")
def test_one_failed_experiment_leaves_the_others_running_and_each_state_is_said(tmp_path):
    def task(spec: TaskSpec) -> dict:  # a stand-in for run_experiment: one fails at once, one takes a while
        if spec.name == "bad":
            raise TaskFailed("dvc exp run exited with status 1 on here:\nthe last lines")
        time.sleep(3)
        return {"name": spec.name, "state": "pushed", "host": "here", "machine": "a CPU", "attempt": 1, "wall_s": 3.0}

    lines = []
    experiments = [Experiment("bad", ("seed=1",)), Experiment("good", ("seed=2",))]
    states = {e.name: TaskState(e) for e in experiments}
    settings = SweepSettings(
        overrides=[], num_cpus=2, cpus_per_task=1, workdir=str(tmp_path), checkpoints=str(tmp_path)
    )
    run_tasks(settings, Remotes("c" * 40, "", "store", ""), experiments, states, task, lines.append)
    assert states["bad"].state == "failed" and states["bad"].error.startswith("dvc exp run exited with status 1")
    assert states["good"].state == "pushed" and states["good"].machine == "a CPU"
    assert "sweep: bad: queued" in lines and "sweep: good: queued" in lines
    assert "sweep: bad: failed: dvc exp run exited with status 1 on here:" in lines
    assert lines.index("sweep: good: pushed on here") > lines.index(
        "sweep: bad: failed: dvc exp run exited with status 1 on here:"
    )


# --- end to end ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cluster(tmp_path_factory, tiny_params_document) -> dict[str, Path]:
    """A tiny-params project whose commit is on a bare git remote, with a folder as its DVC remote."""
    base = tmp_path_factory.mktemp("cluster")
    document = json.loads(json.dumps(tiny_params_document))
    document[document["algo"]]["steps"]["telugu"] = TELUGU_STEPS
    (base / "project").mkdir()
    project = git_copy(base / "project", document)
    run(["git", "init", "-q", "--bare", str(base / "remote.git")], base)
    run(["git", "remote", "add", "origin", str(base / "remote.git")], project)
    run([sys.executable, "-m", "dvc", "remote", "add", "-d", "store", str(base / "store")], project)
    run(["git", "commit", "-q", "-am", "the DVC remote"], project)
    run(["git", "push", "-q", "origin", "main"], project)
    return {"base": base, "project": project, "remote": base / "remote.git"}


def sweep_command(cluster: dict, name: str, *overrides: str) -> list[str]:
    base = cluster["base"]
    return [
        *(sys.executable, "-m", "pipeline", "sweep", TARGET, "--name", name),
        *(word for override in overrides for word in ("-S", override)),
        *("--num-cpus", "2", "--cpus-per-task", "1"),
        *("--checkpoints", str(base / f"checkpoints-{name}"), "--workdir", str(base / f"work-{name}")),
        *("--summary", str(base / f"{name}.json")),
    ]


def experiment_metrics(project: Path) -> dict[str, dict]:
    """Every experiment's metrics in the project, by name, as `dvc exp show --json` gives them."""
    shown = json.loads(run([sys.executable, "-m", "dvc", "exp", "show", "--json"], project))
    found = {}
    for commit in shown:
        for experiment in commit.get("experiments") or []:
            for rev in experiment["revs"]:
                found[rev["name"]] = rev["data"]["metrics"]
    return found


@pytest.fixture(scope="module")
def here(cluster) -> dict[int, dict]:
    """Seeds 1 and 2 run by `dvc exp run` in the project itself (in a temporary folder: the workspace stays
    as committed, which the sweep needs): their metrics."""
    for seed in (1, 2):
        run(
            [sys.executable, "-m", "dvc", "exp", "run", "--temp", "-n", f"here-{seed}", "-S", f"seed={seed}", TARGET],
            cluster["project"],
        )
    found = experiment_metrics(cluster["project"])
    return {seed: found[f"here-{seed}"] for seed in (1, 2)}


@pytest.fixture(scope="module")
def swept(cluster) -> str:
    """The sweep of seeds 1 and 2: its output."""
    return run(sweep_command(cluster, "sweep", "seed=1,2"), cluster["project"])


def test_a_sweep_of_two_seeds_gives_what_dvc_exp_run_gives_here(cluster, swept, here):
    names = [e.name for e in grid(["seed=1,2"], [TARGET], "sweep")]
    commit = run(["git", "rev-parse", "HEAD"], cluster["project"]).strip()
    refs = run(["git", "ls-remote", str(cluster["remote"]), f"{experiment_ref_prefix(commit)}*"], cluster["project"])
    assert sorted(line.rsplit("/", 1)[1] for line in refs.splitlines()) == sorted(names)
    found = experiment_metrics(cluster["project"])  # pulled back: `dvc exp show` lists them
    for seed, name in zip((1, 2), names, strict=True):
        assert found[name] == here[seed], f"seed {seed}"
        assert found[name]["reports/training/telugu/metrics.json"]["data"]["step"] == TELUGU_STEPS
    assert here[1] != here[2]
    summary = json.loads((cluster["base"] / "sweep.json").read_text())
    assert [(row["name"], row["state"], row["attempts"]) for row in summary] == [(n, "pushed", 1) for n in names]
    assert all(row["machine"] and row["wall_s"] > 0 for row in summary)
    for name in names:  # a line a task as it moves: queued, running in a stage, pushed
        assert f"sweep: {name}: queued" in swept and f"sweep: {name}: pushed on " in swept
        assert f"sweep: {name}: running on " in swept
    assert "sweep: pulled 2 experiments" in swept


def test_a_repeated_sweep_runs_nothing(cluster, swept):
    logs = sorted((cluster["base"] / "work-sweep").glob("*.log"))
    before = [log.read_bytes() for log in logs]
    output = run(sweep_command(cluster, "sweep", "seed=1,2"), cluster["project"])
    assert "2 experiments of commit" in output and "2 pushed earlier" in output and "queued" not in output
    assert [log.read_bytes() for log in logs] == before  # no worker ran anything
    summary = json.loads((cluster["base"] / "sweep.json").read_text())
    assert [row["state"] for row in summary] == ["pushed earlier"] * 2


def test_a_task_whose_worker_is_killed_mid_training_is_retried_and_resumes(cluster, here):
    base, name = cluster["base"], "killed"
    process = subprocess.Popen(
        sweep_command(cluster, name, "seed=1"),
        cwd=cluster["project"],
        env=stage_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    checkpoints, log = (
        base / f"checkpoints-{name}",
        base / f"work-{name}" / f"{grid(['seed=1'], [TARGET], name)[0].name}.log",
    )
    deadline = time.monotonic() + 600
    while not list(checkpoints.glob("telugu-*/step-*")) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)  # until the Telugu agent's first checkpoint is written, its training going on
    worker = int(log.read_text().split("=== attempt 1: pid ", 1)[1].split()[0])
    os.kill(worker, signal.SIGKILL)
    output = process.communicate(timeout=900)[0]
    assert process.returncode == 0, output
    text = log.read_text()
    assert "=== attempt 2: pid " in text and "train_agent: resuming telugu from a checkpoint at" in text
    summary = json.loads((base / f"{name}.json").read_text())
    assert [(row["state"], row["attempts"]) for row in summary] == [("pushed", 2)]
    assert experiment_metrics(cluster["project"])[summary[0]["name"]] == here[1]  # as if never killed
