"""Faults a user or a machine brings: stopped stages, damaged or replaced files, shared checkpoint
folders, absurd params and arguments. Each is met before any work, or leaves what was there whole."""

import errno
import hashlib
import json
import os
import pickle
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
import torch
import yaml
from conftest import ROOT, policy_parameters, tiny_document
from PIL import Image
from test_agents import quick, train_with_checkpoints
from test_shipped import tiny_agent

from pipeline.cli import main as cli
from pipeline.config.params import MAX_STEPS, ParamsError, parse_params
from pipeline.core import outputs
from pipeline.core.errors import PipelineError
from pipeline.core.integrity import IntegrityError, check_keyed_digests
from pipeline.embedding.guidance import Guidance
from pipeline.evaluation.flight import write_gif
from pipeline.language.lexicon import InstructionError, parse_instruction
from pipeline.stages.train_agent import CHECKPOINTS_VARIABLE, check_memory
from pipeline.training.agents import MODEL_FILE, RECORD_FILE, load_agent
from pipeline.training.checkpoints import Checkpoint, checkpoint_folders, resume
from pipeline.training.envs import make_training_env
from pipeline.training.shipped import SHIPPED

PYTHON = sys.executable


@pytest.fixture(scope="module")
def params(default_params_document):
    return parse_params(default_params_document)


def stage_env(**extra: str) -> dict:
    return {**os.environ, "PATH": f"{Path(PYTHON).parent}{os.pathsep}{os.environ['PATH']}", **extra}


def run_stage(folder: Path, stage: str, *args: str) -> subprocess.CompletedProcess:
    """A stage's command run to its end in project ``folder``."""
    command = [PYTHON, "-m", f"pipeline.stages.{stage}", *args]
    return subprocess.run(command, cwd=folder, env=stage_env(), capture_output=True, text=True)


def project(folder: Path, document: dict, encoder_dir: Path) -> Path:
    """A project folder with ``document`` as params.yaml and the untrained encoders in models/encoders."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "params.yaml").write_text(yaml.safe_dump(document, allow_unicode=True), encoding="utf-8")
    shutil.copytree(encoder_dir, folder / outputs.ENCODERS)
    return folder


def snapshot(folder: Path) -> dict[str, str]:
    return {
        f.relative_to(folder).as_posix(): hashlib.md5(f.read_bytes()).hexdigest()
        for f in sorted(folder.rglob("*"))
        if f.is_file()
    }


# --- 1. A stopped stage stops all of its processes and writes nothing afterwards -------------------


@pytest.mark.parametrize("stop", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_a_stopped_training_stage_leaves_no_process_behind_and_writes_nothing_after(
    stop, default_params_document, encoder_dir, tmp_path
):
    document = tiny_document(default_params_document)
    algo = document["algo"]
    document[algo]["steps"] = {name: 10**8 for name in document["curricula"]}  # would never end
    folder = project(tmp_path / "project", document, encoder_dir)
    stage = subprocess.Popen(
        [PYTHON, "-m", "pipeline.stages.train_agent"],
        cwd=folder,
        env=stage_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    process = psutil.Process(stage.pid)
    deadline = time.monotonic() + 240
    # Until every curriculum's training has taken checkpoints: all of its processes are at work.
    while time.monotonic() < deadline and len(list((folder / outputs.CHECKPOINTS).glob("*/step-*"))) < 3:
        assert stage.poll() is None, stage.stderr.read()
        time.sleep(0.5)
    descendants = process.children(recursive=True)
    assert len(descendants) >= 4  # a manager and a training per curriculum
    stage.send_signal(stop)
    stage.wait(timeout=60)
    if stop != signal.SIGKILL:  # Ctrl-C and SIGTERM unwind: the stage says so and exits 130 / 143
        assert stage.returncode == 128 + stop and "train_agent: stopped" in stage.stderr.read()
    gone, alive = psutil.wait_procs(descendants, timeout=30)
    assert alive == [], [p.cmdline() for p in alive]
    before = snapshot(folder)
    time.sleep(3)
    assert snapshot(folder) == before
    assert not any((folder / outputs.AGENTS / name).exists() for name in document["curricula"])


# --- 2. An agent is checked against its recorded md5 before it is unpickled --------------------------


def test_a_replaced_shipped_model_is_refused_before_loading(tmp_path, monkeypatch, capsys):
    shutil.copytree(ROOT / SHIPPED, tmp_path / SHIPPED)
    shutil.copy(ROOT / "params.yaml", tmp_path / "params.yaml")
    shutil.copy(ROOT / "dvc.yaml", tmp_path / "dvc.yaml")
    model = tmp_path / SHIPPED / "generated" / MODEL_FILE
    model.write_bytes(model.read_bytes() + b"\0")  # still a zip SB3 reads; another md5
    monkeypatch.chdir(tmp_path)
    assert cli(["fly", "top center, middle center, bottom center"]) == 2
    error = capsys.readouterr().err
    assert "model.zip is damaged or was replaced" in error and len(error.strip().splitlines()) == 1


def test_a_trained_agent_is_checked_before_loading_and_damaged_files_are_one_line_errors(
    params, guidance, encoder_dir, tmp_path
):
    folder = tmp_path / "agent"
    tiny_agent("sac", "sb3", params, guidance, folder)
    load_agent(folder, encoder_dir)  # as recorded: loads
    (folder / MODEL_FILE).write_bytes((folder / MODEL_FILE).read_bytes()[:500])  # truncated
    with pytest.raises(IntegrityError, match=f"{MODEL_FILE} is damaged or was replaced.*train_agent"):
        load_agent(folder, encoder_dir)
    (folder / RECORD_FILE).write_text('{"algo": "sac", "encod')  # truncated
    with pytest.raises(PipelineError, match=f"{RECORD_FILE} is damaged.*train_agent"):
        load_agent(folder, encoder_dir)


def test_damaged_encoder_weights_are_a_one_line_error_naming_the_stage(encoder_dir, tmp_path):
    damaged = tmp_path / "encoders"
    shutil.copytree(encoder_dir, damaged)
    (damaged / "weights.pt").write_bytes((damaged / "weights.pt").read_bytes()[:300])
    with pytest.raises(PipelineError, match="weights.pt is damaged.*train_encoders"):
        Guidance(damaged)


@pytest.mark.parametrize(
    "change, reason",
    [
        ({"image_hidden": 100_000_000}, r"'image_hidden' must be an integer in \[1, 4096\], not 100000000"),
        ({"downsample": "x"}, r"'downsample' must be an integer in \[1, 200\], not 'x'"),
        ({"channels": [16, True]}, r"'channels' must be integers in \[1, 4096\]"),
        ({"frame_shape": [100, 300, 3]}, r"'frame_shape' must be \[200, 300, 3\]"),
        ({"layers": 3}, r"unknown key\(s\) \['layers'\]"),
    ],
)
def test_an_edited_encoder_config_is_blamed_on_config_json(change, reason, encoder_dir, tmp_path):
    damaged = tmp_path / "encoders"
    shutil.copytree(encoder_dir, damaged)
    config = damaged / "config.json"
    config.write_text(json.dumps({**json.loads(config.read_text()), **change}))
    with pytest.raises(PipelineError, match=f"config.json is damaged \\(ValueError: {reason}"):
        Guidance(damaged)


def test_flipped_bytes_inside_the_weights_are_refused_by_every_reader(default_params_document, encoder_dir, tmp_path):
    """64 bytes flipped in the middle of a tensor: torch.load reads other weights without a word; the
    archive's CRC-32 does not match. The embedding report, which checks no agent's record, refuses them."""
    folder = project(tmp_path / "project", tiny_document(default_params_document), encoder_dir)
    weights = folder / outputs.ENCODERS / "weights.pt"
    data = bytearray(weights.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 64] = bytes(b ^ 0xFF for b in data[middle : middle + 64])
    weights.write_bytes(bytes(data))
    with pytest.raises(
        PipelineError, match=r"weights.pt is damaged \(ValueError: its record .* does not match its CRC-32"
    ):
        Guidance(folder / outputs.ENCODERS)
    result = run_stage(folder, "embedding_report")
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "weights.pt is damaged" in result.stderr and "CRC-32" in result.stderr


def test_a_pickle_in_the_weights_is_refused_without_pytorchs_advice_to_run_it(encoder_dir, tmp_path):
    damaged = tmp_path / "encoders"
    shutil.copytree(encoder_dir, damaged)
    torch.save({"payload": Path("x")}, damaged / "weights.pt")  # a valid archive holding more than tensors
    with pytest.raises(PipelineError) as error:
        Guidance(damaged)
    assert "weights_only" not in str(error.value) and "it holds more than tensors" in str(error.value)


def test_a_stage_given_damaged_inputs_ends_on_one_line(default_params_document, encoder_dir, tmp_path):
    folder = project(tmp_path / "project", tiny_document(default_params_document), encoder_dir)
    weights = folder / outputs.ENCODERS / "weights.pt"
    weights.write_bytes(weights.read_bytes()[:300])
    result = run_stage(folder, "train_agent", "telugu")
    assert result.returncode == 2
    assert result.stderr.startswith("train_agent: error:") and len(result.stderr.strip().splitlines()) == 1
    assert "weights.pt" in result.stderr and "train_encoders" in result.stderr


def test_evaluate_given_a_damaged_model_fails_on_one_line_and_keeps_its_previous_outputs(
    default_params_document, params, guidance, encoder_dir, tmp_path
):
    folder = project(tmp_path / "project", tiny_document(default_params_document), encoder_dir)
    agent = folder / outputs.AGENTS / "telugu"
    tiny_agent("sac", "sbx", params, guidance, agent)
    (agent / MODEL_FILE).write_bytes((agent / MODEL_FILE).read_bytes()[:1000])
    previous = folder / outputs.EVAL_REPORT / "telugu" / "metrics.json"
    previous.parent.mkdir(parents=True)
    previous.write_text('{"seen": {}}')
    result = run_stage(folder, "evaluate", "telugu")
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert result.stderr.startswith("evaluate: error:") and "model.zip is damaged or was replaced" in result.stderr
    assert snapshot(previous.parent) == {"metrics.json": hashlib.md5(b'{"seen": {}}').hexdigest()}


def test_a_checkpoint_whose_files_were_replaced_is_not_unpickled(params, guidance, tmp_path, capsys):
    settings = quick(params.algos["sac"])
    train_with_checkpoints("sac", settings, guidance, tmp_path, 220, stop_at=210)
    newest, older = checkpoint_folders(tmp_path)
    marker = tmp_path / "unpickled"

    class Payload:  # what a crafted state.pkl would run when unpickled
        def __reduce__(self):
            return (Path.touch, (marker,))

    (newest / Checkpoint.STATE).write_bytes(pickle.dumps(Payload()))
    record = json.loads((newest / Checkpoint.RECORD).read_text())
    plain = hashlib.sha256((newest / Checkpoint.STATE).read_bytes()).hexdigest()  # anyone can compute it
    record["digests"][Checkpoint.STATE] = plain
    (newest / Checkpoint.RECORD).write_text(json.dumps(record))
    with pytest.raises(IntegrityError):
        check_keyed_digests(newest, record["digests"])
    run = {"algo": "sac", "settings": {"backend": settings.backend}, "encoder_checksum": guidance.checksum}
    resumed = resume(tmp_path, run, "sac", settings.backend, make_training_env(["te"], settings.n_envs, guidance, 0))
    assert not marker.exists()
    assert resumed is not None and f"step-{resumed.step:012d}" == older.name
    assert "does not match its recorded digest" in capsys.readouterr().err


# --- 3. Two runs of one run hash share a checkpoint folder safely ----------------------------------


def test_two_trainings_of_the_same_run_share_a_checkpoint_folder(default_params_document, encoder_dir, tmp_path):
    """The second, started while the first holds the run's lock, waits for it; then it restores what
    the first finished, or, if the first's stage removed that first, trains the run itself: the same
    agent either way, and neither corrupts the other's checkpoints."""
    document = tiny_document(default_params_document)
    document[document["algo"]]["steps"]["telugu"] = 1500  # long enough for the second to arrive meanwhile
    shared = tmp_path / "checkpoints"
    folders = [project(tmp_path / name, document, encoder_dir) for name in ("one", "two")]

    def start(folder: Path) -> subprocess.Popen:
        return subprocess.Popen(
            [PYTHON, "-m", "pipeline.stages.train_agent", "telugu"],
            cwd=folder,
            env=stage_env(**{CHECKPOINTS_VARIABLE: str(shared)}),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )

    first = start(folders[0])
    deadline = time.monotonic() + 300
    while not list(shared.glob("*/step-*")) and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)  # until the first is training, its run's lock held
    runs = [first, start(folders[1])]
    errors = [run.communicate(timeout=900)[1] for run in runs]
    assert [run.returncode for run in runs] == [0, 0], errors
    agents = [load_agent(folder / outputs.AGENTS / "telugu", encoder_dir)[0] for folder in folders]
    for mine, theirs in zip(*map(policy_parameters, agents), strict=True):
        np.testing.assert_array_equal(mine, theirs)
    assert "waiting for another training of the same run" in errors[1]


# --- 4. A stage that fails half way leaves its previous outputs as they were -----------------------


def test_a_stage_that_fails_half_way_leaves_its_previous_outputs(tmp_path):
    final = tmp_path / "out"
    final.mkdir()
    (final / "old.txt").write_text("previous run")
    with pytest.raises(PermissionError), outputs.replacing(final) as (building,):
        (building / "new.txt").write_text("half")
        raise PermissionError("disk said no")
    assert snapshot(final) == {"old.txt": hashlib.md5(b"previous run").hexdigest()}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    with outputs.replacing(final, tmp_path / "page.md") as (building, page):
        (building / "new.txt").write_text("whole")
        page.write_text("a page")
    assert sorted(p.name for p in final.iterdir()) == ["new.txt"] and (tmp_path / "page.md").read_text() == "a page"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "page.md"]


def test_the_collect_stage_failing_half_way_keeps_the_previous_frames(default_params_document, tmp_path, monkeypatch):
    import pipeline.stages.collect as collect_stage

    (tmp_path / "params.yaml").write_text(yaml.safe_dump(tiny_document(default_params_document), allow_unicode=True))
    monkeypatch.chdir(tmp_path)
    collect_stage.main()
    before = snapshot(tmp_path / outputs.RAW)
    encode, encoded = collect_stage.cv2.imencode, []

    def encode_until_the_disk_is_full(extension, image):
        encoded.append(extension)
        if len(encoded) > 20:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # as write() meets it: no file named
        return encode(extension, image)

    monkeypatch.setattr(collect_stage.cv2, "imencode", encode_until_the_disk_is_full)
    with pytest.raises(outputs.WriteError, match=r"^cannot write data/\.raw\.building: No space left on device$"):
        collect_stage.main()
    assert snapshot(tmp_path / outputs.RAW) == before
    assert [p.name for p in (tmp_path / "data").iterdir()] == ["raw"]


def test_a_stage_started_by_dvc_stops_when_dvc_is_killed(tmp_path):
    """dvc killed (even with SIGKILL, which it cannot pass on), the stage it started stops too, through
    its own clean-up, instead of finishing later and swapping in outputs no dvc.lock records."""
    log = tmp_path / "stage.err"
    stage = "from pipeline.stages import run_stage\nimport time\ndef main():\n    time.sleep(120)\nrun_stage(main)\n"
    dvc = (
        "import subprocess, sys\n"
        f"child = subprocess.Popen([sys.argv[1], '-c', {stage!r}], stderr=open({str(log)!r}, 'w'))\n"
        "print(child.pid, flush=True)\nchild.wait()\n"
    )
    parent = subprocess.Popen(
        [PYTHON, "-c", dvc, PYTHON], env=stage_env(DVC_STAGE="train_agent"), stdout=subprocess.PIPE, text=True
    )
    child = psutil.Process(int(parent.stdout.readline()))
    time.sleep(3)  # the stage is running main
    parent.kill()
    parent.wait()
    gone, _ = psutil.wait_procs([child], timeout=20)
    assert gone, "the stage outlived dvc"
    assert "stopped; its previous outputs are as they were" in log.read_text()


def test_a_read_only_output_folder_is_one_error_naming_it_before_anything_is_written(tmp_path, monkeypatch):
    final = tmp_path / "reports" / "data"
    final.mkdir(parents=True)
    (final / "old.txt").write_text("previous run")

    def read_only(self, *args, **kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(self))

    monkeypatch.setattr(Path, "mkdir", read_only)
    refused = "^cannot write .*/reports/.data.building: Read-only file system$"
    with pytest.raises(outputs.WriteError, match=refused), outputs.replacing(final):
        raise AssertionError("the block must not run")
    monkeypatch.undo()
    assert snapshot(final) == {"old.txt": hashlib.md5(b"previous run").hexdigest()}


@pytest.mark.parametrize(
    "error, line",
    [
        (
            "OSError(errno.EROFS, 'Read-only file system', 'reports/data/x.png')",
            "cannot write reports/data/x.png: Read-only file system",
        ),
        ("OSError(errno.ENOSPC, 'No space left on device')", "cannot write its outputs: No space left on device"),
        (
            "outputs.WriteError('cannot write models/checkpoints/telugu: No space left on device')",
            "cannot write models/checkpoints/telugu: No space left on device",
        ),
    ],
)
def test_a_write_the_machine_refuses_ends_a_stage_on_one_line(error, line, tmp_path):
    program = (
        "import errno\nfrom pipeline.core import outputs\nfrom pipeline.stages import run_stage\n"
        f"def main():\n    raise {error}\nrun_stage(main)\n"
    )
    done = subprocess.run([PYTHON, "-c", program], cwd=tmp_path, env=stage_env(), capture_output=True, text=True)
    assert done.returncode == 2 and done.stderr.splitlines() == [f"__main__: error: {line}"], done.stderr


def test_a_full_checkpoint_disk_is_one_error_naming_the_folder(tmp_path, monkeypatch):
    from pipeline.stages.train_agent import keep_finished

    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    (tmp_path / "model").mkdir()
    (tmp_path / "model" / "model.zip").write_bytes(b"model")

    def full(source, destination, **kwargs):
        raise shutil.Error([(source, str(destination), "[Errno 28] No space left on device")])

    monkeypatch.setattr(shutil, "copytree", full)
    with pytest.raises(outputs.WriteError, match="No space left on device"):
        keep_finished(tmp_path / "checkpoints", {"seed": 0}, {"model": tmp_path / "model"})


# --- 6. Params: unknown sections, upper bounds, memory ---------------------------------------------


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            lambda d: d.update(trainng=d["training"]),
            r"unknown section\(s\) \['trainng'\]; valid sections: seed, collect",
        ),
        (lambda d: d["collect"].update(episodes=10**12), r"'collect.episodes' must be an integer in \[1, 1000000\]"),
        (lambda d: d["sac"]["hyperparameters"].update(buffer_size=10**12), r"'sac.hyperparameters.buffer_size'"),
        (
            lambda d: d["sac"]["steps"].update(telugu=10**15),
            rf"'sac.steps.telugu' must be an integer in \[1, {MAX_STEPS}\]",
        ),
        (lambda d: d["sac"].update(net_arch=[True]), r"'sac.net_arch' must be a list of layer sizes"),
        (lambda d: d["collect"].update(noise=50.0), r"'collect.noise' must be a number in \[0.0, 2.0\]"),
        (lambda d: d["collect"].update(boundary_margin=3.0), r"'collect.boundary_margin' must be a number in"),
        (lambda d: d["encoders"].update(learning_rate=5.0), r"'encoders.learning_rate' must be a number in"),
        (lambda d: d["ddpg"].update(action_noise_sigma=9.0), r"'ddpg.action_noise_sigma' must be a number in"),
    ],
)
def test_absurd_params_are_refused_naming_the_key(change, message, default_params_document):
    document = json.loads(json.dumps(default_params_document))
    change(document)
    with pytest.raises(ParamsError, match=message):
        parse_params(document)


@pytest.mark.parametrize(
    ("algo", "key", "value", "message"),
    [
        (
            "sac",
            "train_freq",
            "abc",
            r"'sac.hyperparameters.train_freq' must be an integer in \[1, 1000000000\], not 'abc'",
        ),
        ("sac", "ent_coef", "xyz", r"'sac.hyperparameters.ent_coef' must be a number in \[0, 100\] or 'auto'"),
        ("ppo", "ent_coef", "auto", r"'ppo.hyperparameters.ent_coef' must be a number in \[0, 100\], not 'auto'"),
        ("ppo", "clip_range", "abc", r"'ppo.hyperparameters.clip_range' must be a number in \(0, 1\], not 'abc'"),
        ("sac", "gradient_steps", -100, r"'sac.hyperparameters.gradient_steps' must be an integer in \[1, .*\] or -1"),
        ("ppo", "use_sde", "yes", r"'ppo.hyperparameters.use_sde' must be true or false, not 'yes'"),
        ("ddpg", "learning_starts", 2.5, r"'ddpg.hyperparameters.learning_starts' must be an integer"),
        ("sac", "replay_buffer_class", "DictReplayBuffer", r"must be null \(a class is set by code, not params\)"),
    ],
)
def test_each_hyperparameter_is_typed_and_ranged(algo, key, value, message, default_params_document):
    document = json.loads(json.dumps(default_params_document))
    document[algo]["hyperparameters"][key] = value
    with pytest.raises(ParamsError, match=message):
        parse_params(document)


def test_every_hyperparameter_the_registry_allows_has_a_rule_and_the_defaults_pass_it():
    from pipeline.config.params import HYPERPARAMETER_RULES, HYPERPARAMETERS

    assert set().union(*HYPERPARAMETERS.values()) == set(HYPERPARAMETER_RULES)
    for value in ("auto", "auto_0.1", 0.05):
        assert not HYPERPARAMETER_RULES["ent_coef"].refuses(value)
    assert not HYPERPARAMETER_RULES["gradient_steps"].refuses(-1)


@pytest.mark.parametrize(
    ("algo", "change", "key"),
    [
        ("sac", lambda d: d["sac"].update(net_arch=[100_000, 100_000]), "sac.net_arch"),
        ("ppo", lambda d: d["ppo"]["hyperparameters"].update(n_steps=1_000_000_000), "ppo.hyperparameters.n_steps"),
    ],
)
def test_networks_and_rollouts_the_memory_cannot_hold_are_refused_before_training(
    algo, change, key, default_params_document
):
    document = json.loads(json.dumps(default_params_document))
    document["algo"] = algo
    change(document)
    params = parse_params(document)
    with pytest.raises(ParamsError, match=rf"'{re.escape(key)}' needs .* GiB, .* GiB in all .* free"):
        check_memory(params, list(params.curricula), jobs=1)


def test_the_paper_scale_run_passes_the_bounds(default_params_document):
    document = json.loads(json.dumps(default_params_document))
    document["sac"]["steps"] = {name: 50_000_000 for name in document["curricula"]}
    assert parse_params(document).algos["sac"].steps["telugu"] == 50_000_000


def test_a_replay_buffer_the_memory_cannot_hold_is_refused_before_training(default_params_document):
    document = json.loads(json.dumps(default_params_document))
    free = psutil.virtual_memory().available
    document["sac"]["hyperparameters"]["buffer_size"] = int(free // 100)  # 244 bytes a transition
    params = parse_params(document)
    with pytest.raises(ParamsError, match=r"buffer_size' needs .* GiB .* free"):
        check_memory(params, list(params.curricula), jobs=1)
    check_memory(parse_params(default_params_document), list(params.curricula), jobs=3)  # the defaults fit


# --- 7. fly: arguments checked before loading, GIFs whole, one route rule, short errors ------------


@pytest.mark.parametrize("gif", ["folder", "flight.txt", "flight"])
def test_fly_refuses_a_gif_path_it_cannot_write_before_flying(gif, tmp_path, monkeypatch, capsys):
    (tmp_path / "folder").mkdir()
    monkeypatch.chdir(tmp_path)
    assert cli(["fly", "top center, middle center, bottom center", "--gif", gif]) == 2
    error = capsys.readouterr().err
    assert "cannot write the GIF" in error and "using" not in error


def test_fly_refuses_a_negative_seed_as_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli(["fly", "top center, middle center, bottom center", "--seed", "-1"])
    assert exit_.value.code == 2 and "must be an integer in [0, 4294967295]" in capsys.readouterr().err


def test_gifs_written_at_once_to_one_file_leave_one_whole_gif(tmp_path):
    target = tmp_path / "flight.gif"
    pictures = {
        colour: [Image.new("RGB", (300, 200), colour) for _ in range(count)]
        for colour, count in (("red", 40), ("blue", 3))
    }
    alone = {}
    for colour, images in pictures.items():
        write_gif(images, tmp_path / f"{colour}.gif")
        alone[colour] = (tmp_path / f"{colour}.gif").read_bytes()
    writers = [
        threading.Thread(target=write_gif, args=(images, target)) for images in pictures.values() for _ in range(3)
    ]
    for writer in writers:
        writer.start()
    for writer in writers:
        writer.join()
    assert target.read_bytes() in alone.values()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blue.gif", "flight.gif", "red.gif"]


@pytest.mark.parametrize(
    ("instruction", "rule"),
    [
        ("top center, bottom center", "a path has 3 to 8 waypoints"),
        ("top center, bottom left, bottom center", "each waypoint must be a neighbouring region"),
        ("top center, " + "middle center, top center, " * 4 + "bottom center", "a path has 3 to 8 waypoints"),
    ],
)
def test_one_route_rule_for_every_instruction_naming_the_rule(instruction, rule):
    with pytest.raises(InstructionError, match=rule):
        parse_instruction(instruction)


def test_errors_quote_at_most_80_characters_of_the_input():
    with pytest.raises(InstructionError) as error:
        parse_instruction("top center, " + "x" * 1_000_000)
    assert len(str(error.value)) < 300 and "1,000,012 characters" in str(error.value)
    with pytest.raises(InstructionError) as error:
        parse_instruction("top center, " + "y" * 500 + ", bottom center")
    assert len(str(error.value)) < 300


@pytest.mark.parametrize("waypoint", ["😀", "12345", "🚀🚀"])
def test_nothing_close_gets_no_closest_phrase(waypoint):
    with pytest.raises(InstructionError, match="no phrase of the lexicon is close") as error:
        parse_instruction(f"top center, {waypoint}, bottom center")
    assert "closest" not in str(error.value)


def test_a_typo_still_gets_the_closest_phrases():
    with pytest.raises(InstructionError, match="closest valid phrases: 'middle center'"):
        parse_instruction("top center, midle center, bottom center")


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_a_gif_gets_the_mode_the_umask_gives_also_over_an_existing_file(umask, tmp_path):
    target = tmp_path / "flight.gif"
    target.write_bytes(b"old")
    target.chmod(0o644)
    old = os.umask(umask)
    try:
        write_gif([Image.new("RGB", (30, 20), "red")], target)
    finally:
        os.umask(old)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask


# --- The finished copy a stopped train_agent keeps: restored only as it was written ---------------


@pytest.fixture
def finished_copy(tmp_path, monkeypatch):
    """A finished training's outputs kept by keep_finished, under a key of the test's own."""
    from pipeline.stages.train_agent import keep_finished

    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    model, report = tmp_path / "out" / "model", tmp_path / "out" / "report"
    model.mkdir(parents=True)
    report.mkdir(parents=True)
    (model / "model.zip").write_bytes(b"the trained model")
    (model / "agent.json").write_text(json.dumps({"model_md5": "m"}))
    (report / "metrics.json").write_text("{}")
    run = {"curriculum": "telugu", "seed": 0}
    checkpoints = tmp_path / "checkpoints"
    checkpoints.mkdir()
    keep_finished(checkpoints, run, {"model": model, "report": report})
    return checkpoints, run, {"model": tmp_path / "restored" / "model", "report": tmp_path / "restored" / "report"}


def test_an_untouched_finished_copy_is_restored_byte_for_byte(finished_copy):
    from pipeline.stages.train_agent import restore_finished

    checkpoints, run, folders = finished_copy
    assert restore_finished(checkpoints, run, folders)
    assert (folders["model"] / "model.zip").read_bytes() == b"the trained model"


def test_a_forged_finished_copy_is_set_aside_not_restored(finished_copy, capsys):
    """The attack: another model.zip (one that would run code when loaded), its md5 in agent.json,
    and both files dropped from the record's digests, which were the only ones checked."""
    from pipeline.stages.train_agent import restore_finished

    checkpoints, run, folders = finished_copy
    finished = checkpoints / "finished"
    (finished / "model" / "model.zip").write_bytes(b'{"policy": {":serialized:": "pickle"}}')
    (finished / "model" / "agent.json").write_text(json.dumps({"model_md5": "forged"}))
    record_file = finished / "checkpoint.json"
    record = json.loads(record_file.read_text())
    for name in ("model/model.zip", "model/agent.json"):
        del record["digests"][name]
    record_file.write_text(json.dumps(record))
    assert not restore_finished(checkpoints, run, folders)
    assert not folders["model"].exists() and not finished.exists()
    assert (checkpoints / "damaged-finished" / "model" / "model.zip").is_file()
    assert "set aside" in capsys.readouterr().err


def test_a_finished_copy_whose_files_are_complete_but_unlisted_is_refused(finished_copy):
    """The record's own seal holds even when its digests are left whole: a file added is refused."""
    from pipeline.stages.train_agent import restore_finished

    checkpoints, run, folders = finished_copy
    (checkpoints / "finished" / "model" / "extra.pkl").write_bytes(b"more")
    assert not restore_finished(checkpoints, run, folders)


def test_a_damaged_finished_copy_is_set_aside_and_the_stage_trains_again(finished_copy):
    """One flipped byte: an IntegrityError, which used to end every rerun with status 2."""
    from pipeline.stages.train_agent import restore_finished

    checkpoints, run, folders = finished_copy
    model = checkpoints / "finished" / "model" / "model.zip"
    data = bytearray(model.read_bytes())
    data[3] ^= 0xFF
    model.write_bytes(bytes(data))
    assert not restore_finished(checkpoints, run, folders)
    assert (checkpoints / "damaged-finished").is_dir() and not (checkpoints / "finished").exists()
    assert not restore_finished(checkpoints, run, folders)  # the next run finds nothing to restore


# --- The checkpoint key: trouble with it is one error naming it, before anything is set aside ------


@pytest.fixture
def key_home(tmp_path, monkeypatch):
    """A config folder of the test's own, and a checkpoint made under its key."""
    from pipeline.core.integrity import key_file
    from pipeline.training.checkpoints import DIGESTS, folder_digests

    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    step = tmp_path / "checkpoints" / "step-000000000100"
    step.mkdir(parents=True)
    (step / Checkpoint.MODEL).write_bytes(b"a model")
    run = {"algo": "sac", "seed": 0}
    (step / Checkpoint.RECORD).write_text(json.dumps({**run, DIGESTS: folder_digests(step)}))
    return key_file(), step, run


@pytest.mark.parametrize(
    "content, mode, reason",
    [
        ("zz\n", 0o600, "not hexadecimal"),
        ("", 0o600, "holds 0 bytes, fewer than 32"),
        ("00\n", 0o600, "holds 1 bytes, fewer than 32"),
        (b"\xff\xfe".decode("latin-1"), 0o600, "cannot be read"),
        ("ab" * 32 + "\n", 0o644, "may be read by others (mode 644)"),
    ],
)
def test_a_bad_key_is_one_error_naming_it_and_the_checkpoints_stay(key_home, content, mode, reason):
    from pipeline.core.integrity import CheckpointKeyError, checkpoint_key

    key, step, run = key_home
    before = snapshot(step.parent)
    key.write_text(content, encoding="latin-1")
    key.chmod(mode)
    with pytest.raises(CheckpointKeyError, match=re.escape(reason)) as error:
        checkpoint_key()
    assert str(key) in str(error.value)
    with pytest.raises(CheckpointKeyError):
        resume(step.parent, run, "sac", "sb3", env=None)  # not "damaged": nothing set aside
    assert snapshot(step.parent) == before and step.is_dir()


def test_a_key_that_cannot_be_made_is_one_error_naming_it(tmp_path, monkeypatch):
    from pipeline.core.integrity import CheckpointKeyError, checkpoint_key

    blocked = tmp_path / "a-file"
    blocked.write_text("not a folder")
    monkeypatch.setenv("XDG_CONFIG_HOME", str(blocked))
    with pytest.raises(CheckpointKeyError, match="cannot be made .*XDG_CONFIG_HOME") as error:
        checkpoint_key()
    assert str(blocked / "guided-lander" / "checkpoint.key") in str(error.value)


def test_a_key_made_on_first_use_is_32_bytes_this_user_alone_reads(tmp_path, monkeypatch):
    from pipeline.core.integrity import checkpoint_key, key_file

    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    key = checkpoint_key()
    assert len(key) == 32 and key_file().stat().st_mode & 0o777 == 0o600
    assert checkpoint_key() == key  # read, not made again


def test_train_agent_with_a_bad_key_stops_before_a_checkpoint_is_touched(
    default_params_document, encoder_dir, tmp_path
):
    folder = project(tmp_path / "project", tiny_document(default_params_document), encoder_dir)
    step = folder / outputs.CHECKPOINTS / "telugu" / "step-000000000100"
    step.mkdir(parents=True)
    (step / Checkpoint.RECORD).write_text("{}")
    key = tmp_path / "config" / "guided-lander" / "checkpoint.key"
    key.parent.mkdir(parents=True)
    key.write_text("zz\n")
    key.chmod(0o600)
    command = [PYTHON, "-m", "pipeline.stages.train_agent", "telugu"]
    env = stage_env(XDG_CONFIG_HOME=str(tmp_path / "config"))
    done = subprocess.run(command, cwd=folder, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [
        f"train_agent: error: the checkpoint key {key} is not hexadecimal: "
        "remove it to have a new one made (checkpoints made under it are "
        "then trained again)"
    ]
    assert (step / Checkpoint.RECORD).read_text() == "{}" and not list(step.parent.glob("damaged-*"))


@pytest.mark.parametrize("linked", ["models/checkpoints/telugu", "models/checkpoints"])
def test_a_checkpoint_folder_that_is_a_link_is_refused_before_anything_is_deleted(
    linked, default_params_document, encoder_dir, tmp_path
):
    folder = project(tmp_path / "project", tiny_document(default_params_document), encoder_dir)
    elsewhere = tmp_path / "elsewhere"
    kept = elsewhere / "telugu" / "step-000000000100" if linked == "models/checkpoints" else elsewhere / "step-1"
    kept.mkdir(parents=True)
    (kept / "keep.txt").write_text("someone's")
    (folder / linked).parent.mkdir(parents=True, exist_ok=True)
    (folder / linked).symlink_to(elsewhere, target_is_directory=True)
    done = run_stage(folder, "train_agent", "telugu")
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [
        f"train_agent: error: {Path(linked)} is a symbolic link (to {elsewhere}): checkpoints are kept only in a "
        f"folder of their own; remove the link, or set {CHECKPOINTS_VARIABLE} to the folder it points to"
    ]
    assert (kept / "keep.txt").read_text() == "someone's"


def test_a_shared_checkpoint_folder_may_be_reached_through_a_link(tmp_path, monkeypatch):
    from pipeline.stages.train_agent import checkpoint_folder

    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real", target_is_directory=True)
    monkeypatch.setenv(CHECKPOINTS_VARIABLE, str(tmp_path / "link"))
    assert checkpoint_folder(Path("unused"), "telugu", {"seed": 0}).parent == tmp_path / "real"
