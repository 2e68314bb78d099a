"""Stage ``train_agent``: train the ``algo`` agent of each curriculum on guided observations.

``python -m pipeline.stages.train_agent`` trains every curriculum of ``params.yaml``, all at once,
one process each (``$GUIDED_LANDER_JOBS`` at a time if set: ``1`` trains them one after the other),
with a progress bar each; ``python -m pipeline.stages.train_agent <curriculum>`` trains one. Each
training is one process on one thread whatever the others do, so its result is the same either way
(a test checks it). Outputs, per curriculum:

* ``models/agents/<curriculum>/``: ``model.zip`` (the final SB3 model) and ``agent.json`` (what
  made it: algo, settings, encoder checksum, steps, wall time, machine);
* ``reports/training/<curriculum>/``: dvclive evaluation and training curves against env steps
  (reward, episode length, success rate: the paper's Figure 7, as DVC plots), and in
  ``diagnostics/`` SB3's own training diagnostics (losses, entropy coefficient, learning rate,
  fps: ``pipeline.training.agents.TrainingDiagnostics``), a dvclive folder of its own, so that
  ``dvc metrics show`` keeps to the evaluation;
* ``models/checkpoints/<curriculum>/`` (not a DVC output, git-ignored): a checkpoint every
  ``training.checkpoint_every`` steps (``pipeline.training.agents.Checkpoint``); a run killed at any moment
  resumes from the last one and ends as if never stopped (weights, curves, evaluation). A finished
  training leaves a copy of its outputs there instead, which a rerun of a stage stopped before its
  other curricula finished restores rather than training again; the stage removes the folder when
  every curriculum is done. With the environment variable ``GUIDED_LANDER_CHECKPOINTS`` set, they go to
  ``$GUIDED_LANDER_CHECKPOINTS/<curriculum>-<run>`` instead (``<run>``: a hash of everything that
  defines the run), outside the workspace: what lets a killed ``dvc exp run --queue`` experiment,
  whose temporary workspace DVC deletes, resume when it is queued again.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import multiprocessing
import os
import shutil
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict
from multiprocessing.managers import SyncManager
from pathlib import Path
from queue import Empty

import psutil
import torch
from dvclive import Live
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from tqdm import tqdm

from pipeline.config.params import PARAMS_FILE, Params, ParamsError, load_params
from pipeline.core import outputs
from pipeline.core.errors import PipelineError
from pipeline.core.integrity import (
    RECORD_MAC,
    IntegrityError,
    check_keyed_digests,
    check_sealed,
    checkpoint_key,
    file_md5,
    sealed,
)
from pipeline.core.machine import machine_description, use_torch_threads
from pipeline.core.processes import die_with_parent
from pipeline.embedding.guidance import SENSORS, Guidance
from pipeline.evaluation.plan import route_generator
from pipeline.lander.shaping import Shaping
from pipeline.stages import run_stage
from pipeline.training.agents import MODEL_FILE, RECORD_FILE, discount, make_model
from pipeline.training.callbacks import GuidedEvalCallback, TrainingDiagnostics
from pipeline.training.checkpoints import DIGESTS, Checkpoint, checkpoint_folders, folder_digests, resume
from pipeline.training.envs import make_training_env
from pipeline.training.warmup import clone_pilot, pilot_cloning, pilot_warmup

CHECKPOINTS_VARIABLE = "GUIDED_LANDER_CHECKPOINTS"
JOBS_VARIABLE = "GUIDED_LANDER_JOBS"  # how many curricula train at once (default: all of them)
PROGRESS_EVERY = 1000  # env steps between a training process's reports to the progress bars
# Settings left out of a run's record at these values, so that runs from before they existed keep their records.
UNRECORDED = (("workers", 1), ("per_curriculum", {}))
DIAGNOSTICS = "diagnostics"  # under the report folder: SB3's own training diagnostics (dvclive)
FINISHED = "finished"  # in a checkpoint folder: a finished training's outputs, until the stage ends


def checkpoint_folder(default: Path, curriculum: str, run: dict) -> Path:
    """Where the run's checkpoints go: ``default``, or a folder of its own (named for the curriculum
    and a hash of ``run``) under ``$GUIDED_LANDER_CHECKPOINTS`` when that is set."""
    shared = os.environ.get(CHECKPOINTS_VARIABLE)
    if not shared:
        return refuse_link(default)
    digest = hashlib.sha256(json.dumps(run, sort_keys=True).encode()).hexdigest()[:12]
    return refuse_link(Path(shared).expanduser().resolve() / f"{curriculum}-{digest}")


def refuse_link(checkpoints: Path) -> Path:
    """``checkpoints``, refused if it or the folder holding it is a symbolic link: the stage deletes
    step folders and its whole checkpoint folder when done, and would do so wherever a link points
    (a folder of checkpoints for many runs is ``$GUIDED_LANDER_CHECKPOINTS``, whose own path may be a link)."""
    for path in (checkpoints.parent, checkpoints):
        if path.is_symlink():
            raise PipelineError(
                f"{path} is a symbolic link (to {os.readlink(path)}): checkpoints are kept only in a folder of "
                f"their own; remove the link, or set {CHECKPOINTS_VARIABLE} to the folder it points to"
            )
    return checkpoints


def training_jobs(curricula: int) -> int:
    """How many curricula train at once: ``$GUIDED_LANDER_JOBS``, or all of them."""
    value = os.environ.get(JOBS_VARIABLE, "").strip()
    if not value:
        return curricula
    if not value.isdigit() or int(value) < 1:
        raise PipelineError(f"{JOBS_VARIABLE} must be a whole number of processes, at least 1, not {value!r}")
    return min(int(value), curricula)


class ProgressReport(BaseCallback):
    """Sends ``(curriculum, env steps)`` to the stage's process, which draws the progress bars, every
    :data:`PROGRESS_EVERY` env steps."""

    def __init__(self, queue, curriculum: str) -> None:
        super().__init__()
        self.queue, self.curriculum = queue, curriculum
        self._next = 0

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self.queue.put((self.curriculum, self.num_timesteps))
            self._next = self.num_timesteps + PROGRESS_EVERY
        return True


def training_inputs(params: Params) -> tuple:
    """``(warmup, cloning, guidance)`` of the params' algorithm, each refusing settings it cannot take."""
    settings, training = params.algos[params.algo], params.training
    warmup = pilot_warmup(params.algo, settings.backend, training.pilot_steps, training.pilot_noise, params.seed)
    cloning = pilot_cloning(params.algo, settings.backend, training.pilot_steps, training.pilot_noise, params.seed)
    return warmup, cloning, Guidance(outputs.ENCODERS, expected_embedding_dim=params.encoders.embedding_dim)


def curriculum_generator(params: Params, curriculum: str):
    """The route generator of a generated curriculum (never a holdout route), else None."""
    generate = params.curriculum(curriculum).generate
    return None if generate is None else route_generator(generate, params.evaluate.holdout)


ACTIONS = 2  # the lander's throttles
FLOAT = 4  # bytes: SB3's buffers and the networks are float32
# Per algorithm: (network copies held, trained copies among them): SAC an actor and two critics,
# plus the critics' targets; DDPG an actor and a critic, plus the targets of both; PPO an actor and a
# value network. A trained copy also holds its gradient and Adam's two moments.
NETWORKS = {"sac": (5, 3), "ddpg": (4, 2), "ppo": (2, 2)}


def training_memory(params: Params, curriculum: str) -> dict[str, int]:
    """A lower bound on the memory ``curriculum``'s training takes, in bytes, by the params key
    that sets it: the replay buffer when full (``buffer_size``; SB3 keeps per transition the
    observation and the next one, the action, the reward, and the done and time-out flags), PPO's
    rollout buffer (``n_steps`` per env: the observation, the action and six numbers a step, held
    twice while it is shuffled into batches), and the networks (``net_arch``: each copy's weights, a
    trained copy's gradients and Adam moments, and a batch's activations through it)."""
    settings = params.algos[params.algo].for_curriculum(curriculum)
    hyperparameters = settings.hyperparameters
    observation = SENSORS + 2 * params.encoders.embedding_dim
    key = f"{params.algo}.hyperparameters"
    needed = {}
    if params.algo == "ppo":
        steps = int(hyperparameters.get("n_steps", 2048)) * settings.n_envs
        needed[f"{key}.n_steps"] = 2 * steps * FLOAT * (observation + ACTIONS + 6)
    else:
        needed[f"{key}.buffer_size"] = (
            int(hyperparameters.get("buffer_size", 1_000_000)) * FLOAT * (2 * observation + ACTIONS + 3)
        )
    widths = [observation + ACTIONS, *settings.net_arch, ACTIONS]
    weights = sum((a + 1) * b for a, b in zip(widths, widths[1:], strict=False))
    copies, trained = NETWORKS[params.algo]
    batch = int(hyperparameters.get("batch_size", 256 if params.algo != "ppo" else 64))
    activations = 2 * batch * sum(settings.net_arch)  # forward values and their gradients
    needed[f"{params.algo}.net_arch"] = FLOAT * (weights * (copies + 3 * trained) + activations * trained)
    return needed


def check_settings(params: Params, curricula: list[str], jobs: int) -> None:
    """Refuse the settings that can be refused, for every curriculum, before any work and before
    anything is deleted (what ``train`` builds from them), :func:`check_memory` first; and a
    checkpoint key that cannot be read or made, before any checkpoint is looked at."""
    check_memory(params, curricula, jobs)
    checkpoint_key()
    if not os.environ.get(CHECKPOINTS_VARIABLE):  # the folder under it is named only once training starts
        for curriculum in curricula:
            refuse_link(outputs.agent_dirs(curriculum)[2])
    training_inputs(params)
    for curriculum in curricula:
        curriculum_generator(params, curriculum)


def check_memory(params: Params, curricula: list[str], jobs: int) -> None:
    """Refuse buffers and networks, of the ``jobs`` trainings that run at once, that the machine's
    free memory cannot hold (:func:`training_memory`; before any is allocated: NumPy would fail part
    way, or the machine swap), naming the params key that asks for the most."""
    per_training = sorted((training_memory(params, c) for c in curricula), key=lambda m: -sum(m.values()))[:jobs]
    total = sum(sum(m.values()) for m in per_training)
    available = psutil.virtual_memory().available
    if total > available:
        by_key = {key: sum(m[key] for m in per_training) for key in per_training[0]}
        largest = max(by_key, key=by_key.get)
        raise ParamsError(
            f"{PARAMS_FILE}: '{largest}' needs {by_key[largest] / 2**30:.1f} GiB, {total / 2**30:.1f} GiB in all for "
            f"{len(per_training)} training(s) at once, more than the {available / 2**30:.1f} GiB free; lower it, or "
            f"train one curriculum at a time ({JOBS_VARIABLE}=1)"
        )


def keep_finished(checkpoints: Path, run: dict, folders: dict[str, Path]) -> None:
    """Put a copy of a finished training's output ``folders`` in its checkpoint folder, in place of
    its checkpoints, so that a stage stopped before its other curricula finish does not train this one
    again (:func:`restore_finished`): a killed ``dvc exp run`` loses its workspace, outputs included.
    Written under a temporary name and renamed when complete, like a checkpoint."""
    with outputs.writing(checkpoints):
        _keep_finished(checkpoints, run, folders)


def _keep_finished(checkpoints: Path, run: dict, folders: dict[str, Path]) -> None:
    partial = checkpoints / f".{FINISHED}.partial"
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    for name, folder in folders.items():
        shutil.copytree(folder, partial / name)
    record = sealed({**run, DIGESTS: folder_digests(partial)})
    (partial / Checkpoint.RECORD).write_text(json.dumps(record, indent=2) + "\n")
    shutil.rmtree(checkpoints / FINISHED, ignore_errors=True)
    partial.rename(checkpoints / FINISHED)
    for stale in checkpoint_folders(checkpoints):
        shutil.rmtree(stale, ignore_errors=True)


def restore_finished(checkpoints: Path, run: dict, folders: dict[str, Path]) -> bool:
    """Put back the outputs :func:`keep_finished` kept of the same ``run``, byte for byte; False if
    there are none. The copy is restored only if its record is the one this user's key sealed and
    every file in it, and no other, has the keyed digest the record gives: a copy in a shared
    ``$GUIDED_LANDER_CHECKPOINTS`` could otherwise hand ``fly`` a model file that runs code when
    loaded. A copy that fails is set aside (``damaged-finished``) and the curriculum trained again."""
    finished = checkpoints / FINISHED
    if not finished.exists():  # the usual case: no stopped run of the stage finished this curriculum
        return False
    record_file = finished / Checkpoint.RECORD
    try:
        record = json.loads(record_file.read_text())
        if not isinstance(record, dict):
            raise IntegrityError(f"{record_file} is not a record")
        if {k: v for k, v in record.items() if k not in (DIGESTS, RECORD_MAC)} != run:
            return False  # another run's
        check_sealed(record, record_file)
        check_keyed_digests(finished, record.get(DIGESTS), Checkpoint.RECORD)
    except (OSError, ValueError, IntegrityError) as error:
        damaged = finished.with_name(f"damaged-{FINISHED}")
        shutil.rmtree(damaged, ignore_errors=True)
        finished.rename(damaged)
        print(f"train_agent: not restoring {finished} ({error}); set aside as {damaged}", file=sys.stderr)
        return False
    for name, folder in folders.items():
        shutil.rmtree(folder, ignore_errors=True)
        shutil.copytree(finished / name, folder)
    return True


def _start_pool_process(stage_pid: int) -> None:
    """A pool process's initializer: it dies with the stage's process, however that ends
    (``pipeline.core.processes``); and it may start processes: a Pool's processes are daemons, which may
    not, and a training with ``workers`` > 1 starts its env workers (``pipeline.training.workers``), which
    die with it in turn."""
    die_with_parent(stage_pid)
    multiprocessing.current_process().daemon = False


@contextmanager
def run_lock(checkpoints: Path) -> Iterator[None]:
    """Hold the lock of one run's checkpoint folder: two trainings of the same run (the same folder
    under ``$GUIDED_LANDER_CHECKPOINTS``) take turns, the second restoring what the first finished.
    The lock file sits beside the folder, which is removed when a stage ends."""
    lock = checkpoints.with_name(f"{checkpoints.name}.lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a") as file:
        try:
            fcntl.flock(file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            print(f"train_agent: waiting for another training of the same run ({lock})", file=sys.stderr)
            fcntl.flock(file, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(file, fcntl.LOCK_UN)


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    params = load_params()
    if len(argv) > 1 or any(name not in params.curricula for name in argv):
        raise ParamsError(
            f"usage: train_agent [<curriculum>]; curricula in {PARAMS_FILE}: {', '.join(params.curricula)}"
        )
    curricula = list(argv or params.curricula)
    jobs = training_jobs(len(curricula))
    check_settings(params, curricula, jobs)
    finished = [train(curriculum) for curriculum in curricula] if jobs == 1 else _train_at_once(params, curricula, jobs)
    # Every curriculum is done: its outputs are swapped in, and the copies of them may go.
    for curriculum in curricula:
        outputs.swap_in(outputs.agent_dirs(curriculum)[:2], building_dirs(curriculum))
    for checkpoints in finished:
        with run_lock(checkpoints):
            shutil.rmtree(checkpoints, ignore_errors=True)


def building_dirs(curriculum: str) -> tuple[Path, Path]:
    """Where a curriculum's model and training report folders are built until the stage ends."""
    return tuple(outputs.building_path(folder) for folder in outputs.agent_dirs(curriculum)[:2])


def _train_at_once(params: Params, curricula: list[str], jobs: int) -> list[Path]:
    """:func:`train` each curriculum in a process of its own, ``jobs`` at a time, with a progress
    bar each; their checkpoint folders."""
    settings = params.algos[params.algo]
    context = multiprocessing.get_context("spawn")  # fresh interpreters: one torch and JAX thread each
    # Leaving the block ends the pool's processes, and a stage killed before it ends them all the same:
    # each dies with the stage's process (``_start_pool_process``).
    manager = SyncManager(ctx=context)
    manager.start(die_with_parent, (os.getpid(),))
    pool = context.Pool(jobs, initializer=_start_pool_process, initargs=(os.getpid(),))
    with manager, pool:
        queue = manager.Queue()
        runs = {curriculum: pool.apply_async(train, (curriculum, queue)) for curriculum in curricula}
        bars = {
            name: tqdm(total=settings.steps[name], desc=f"train_agent {name}", unit="step", position=i)
            for i, name in enumerate(curricula)
        }
        try:
            while not all(run.ready() for run in runs.values()):
                try:
                    curriculum, step = queue.get(timeout=1.0)
                    bars[curriculum].update(step - bars[curriculum].n)
                except Empty:
                    pass
                for run in runs.values():
                    if run.ready() and not run.successful():
                        run.get()  # raises the training's error; the others are stopped with the pool
        finally:
            for bar in bars.values():
                bar.close()
        return [run.get() for run in runs.values()]


def train(curriculum: str, progress=None) -> Path:
    """Train ``curriculum``'s agent (module docstring); with ``progress`` (a queue), report its steps
    there instead of drawing SB3's progress bar. Returns its checkpoint folder, which holds a copy of
    its outputs (:func:`keep_finished`) until the stage removes it."""
    params = load_params()
    use_torch_threads()
    settings = params.algos[params.algo].for_curriculum(curriculum)
    steps = settings.steps[curriculum]
    course = params.curriculum(curriculum)
    languages = course.languages
    training = params.training
    gamma = discount(params.algo, settings)
    warmup, cloning, guidance = training_inputs(params)
    generator = curriculum_generator(params, curriculum)

    _, _, checkpoints = outputs.agent_dirs(curriculum)
    out, report = building_dirs(curriculum)  # swapped in when every curriculum is done (main)
    for folder in (out, report):
        if folder.exists():
            shutil.rmtree(folder)
    out.mkdir(parents=True)

    shaping = Shaping.from_params(training, gamma)
    away_start = course.away_start
    # Everything that defines the run: a checkpoint of another run is not resumed.
    run = {
        "algo": params.algo,
        "seed": params.seed,
        "languages": list(languages),
        "shaping": training.shaping,
        "landing_shaping": training.landing_shaping,
        # Recorded only when on, so that the records (and checkpoints) of runs without it stay as they were.
        **({"touchdown_shaping": training.touchdown_shaping} if training.touchdown_shaping else {}),
        **({"step_penalty": training.step_penalty} if training.step_penalty != 1.0 else {}),
        **({"off_path_penalty": training.off_path_penalty} if training.off_path_penalty else {}),
        **({"corner_shaping": training.corner_shaping} if training.corner_shaping else {}),
        "shaping_gamma": gamma,
        "shaping_form": training.shaping_form,
        "reward_reading": training.reward_reading,
        "part_way": training.part_way,
        **({"away_start": away_start} if away_start else {}),
        **({"pilot_warmup": asdict(warmup)} if warmup else {}),
        **({"pilot_cloning": asdict(cloning)} if cloning else {}),
        # the walk's weight recorded only when not uniform, as above (the record of a uniform walk stays as it was)
        "generated": {k: v for k, v in asdict(course.generate).items() if (k, v) != ("bottom_sides_weight", 1.0)}
        if generator
        else None,
        # workers recorded only when more than 1, as above (a run with other workers is another run);
        # the hyperparameters as this curriculum trains with them (its ``per_curriculum`` resolved).
        "settings": json.loads(json.dumps({k: v for k, v in asdict(settings).items() if (k, v) not in UNRECORDED})),
        "encoder_checksum": guidance.checksum,
    }
    checkpoints = checkpoint_folder(checkpoints, curriculum, run)
    with run_lock(checkpoints):  # held to the end: another training of this run waits, then restores
        kept = {"model": out, "report": report}  # what a finished training leaves a copy of
        if restore_finished(checkpoints, run, kept):
            print(f"train_agent: {curriculum} had finished in a stopped run of the stage: its outputs restored")
            if progress:
                progress.put((curriculum, steps))
            return checkpoints
        env = make_training_env(
            languages,
            settings.n_envs,
            guidance,
            params.seed,
            shaping,
            generator,
            training.part_way,
            away_start,
            settings.workers,
        )
        resumed = resume(checkpoints, run, params.algo, settings.backend, env, warmup)
        if resumed is not None:
            print(f"train_agent: resuming {curriculum} from a checkpoint at {resumed.step} steps")
            model = resumed.model
        else:
            Checkpoint(checkpoints, training.checkpoint_every, run).clear()  # another run's, if any
            model = make_model(params.algo, settings, env, params.seed, warmup)
            if cloning:
                cloned = clone_pilot(model, cloning, gamma)
                print(f"train_agent: cloned the scripted pilot into {params.algo} ({cloning.steps} steps): {cloned}")

        started = time.perf_counter()
        done_before = model.num_timesteps
        live_options = {"dvcyaml": None, "save_dvc_exp": False, "report": None}
        with (
            Live(str(report), **live_options) as live,
            Live(str(report / DIAGNOSTICS), **live_options) as diagnostics_live,
        ):
            evaluation = GuidedEvalCallback(languages, guidance, training.eval_every, training.eval_episodes, live)
            diagnostics = TrainingDiagnostics(diagnostics_live, resumed.diagnostics if resumed is not None else None)
            diagnostics.attach(model)
            if resumed is not None:
                evaluation.restore(resumed.history)
            checkpoint = Checkpoint(
                checkpoints,
                training.checkpoint_every,
                run,
                history=evaluation.history,
                random_state=resumed.random_state if resumed is not None else None,
                diagnostics=diagnostics.rows,
            )
            callbacks = [evaluation, checkpoint] + ([ProgressReport(progress, curriculum)] if progress else [])
            model.learn(
                total_timesteps=max(steps - done_before, 0),
                callback=CallbackList(callbacks),
                reset_num_timesteps=False,
                progress_bar=progress is None,
            )
            model.dump_logs()  # SB3's diagnostics at the final step: every training has some
            final = evaluation.evaluate()  # the saved model's; logged last, so dvclive's summary
        wall = time.perf_counter() - started
        env.close()  # its worker processes, if any
        model.save(out / MODEL_FILE)
        record = dict(run)
        record.update(
            {
                "curriculum": curriculum,
                "model_md5": file_md5(out / MODEL_FILE),  # checked before the model is unpickled
                "steps": int(model.num_timesteps),
                "resumed_from_step": int(done_before),
                "wall_time_s": round(wall, 1),
                "env_steps_per_s": round((model.num_timesteps - done_before) / wall, 1) if wall else None,
                "machine": machine_description(),
                "torch_threads": torch.get_num_threads(),
                "final_evaluation": final,
            }
        )
        (out / RECORD_FILE).write_text(json.dumps(record, indent=2) + "\n")
        keep_finished(checkpoints, run, kept)
        print(f"train_agent: {params.algo} on {curriculum}, {model.num_timesteps} steps in {wall:.0f} s: {final}")
        return checkpoints


if __name__ == "__main__":
    run_stage(main)
