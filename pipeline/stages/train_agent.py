"""Stage ``train_agent`` (a DVC matrix over the curricula): train the ``algo`` agent on guided observations.

``python -m pipeline.stages.train_agent <curriculum>``. Outputs:

* ``models/agents/<curriculum>/``: ``model.zip`` (the final SB3 model) and ``agent.json`` (what
  made it: algo, settings, encoder checksum, steps, wall time, machine);
* ``reports/training/<curriculum>/``: dvclive evaluation and training curves against env steps
  (reward, episode length, success rate: the paper's Figure 7, as DVC plots), and in
  ``diagnostics/`` SB3's own training diagnostics (losses, entropy coefficient, learning rate,
  fps: ``pipeline.agents.TrainingDiagnostics``), a dvclive folder of its own, so that
  ``dvc metrics show`` keeps to the evaluation;
* ``models/checkpoints/<curriculum>/`` (not a DVC output, git-ignored): a checkpoint every
  ``training.checkpoint_every`` steps (``pipeline.agents.Checkpoint``); a run killed at any moment
  resumes from the last one and ends as if never stopped (weights, curves, evaluation); a finished
  run removes them. With the environment variable ``GUIDED_LANDER_CHECKPOINTS`` set, they go to
  ``$GUIDED_LANDER_CHECKPOINTS/<curriculum>-<run>`` instead (``<run>``: a hash of everything that
  defines the run), outside the workspace: what lets a killed ``dvc exp run --queue`` experiment,
  whose temporary workspace DVC deletes, resume when it is queued again.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import time
from dataclasses import asdict
from pathlib import Path

import torch
from dvclive import Live
from stable_baselines3.common.callbacks import CallbackList

from pipeline.agents import (
    MODEL_FILE,
    RECORD_FILE,
    Checkpoint,
    GuidedEvalCallback,
    TrainingDiagnostics,
    clone_pilot,
    discount,
    make_model,
    make_training_env,
    pilot_cloning,
    pilot_warmup,
    resume,
)
from pipeline.evaluation import route_generator
from pipeline.guidance import Guidance
from pipeline.machine import machine_description, use_torch_threads
from pipeline.params import PARAMS_FILE, ParamsError, load_params
from pipeline.shaping import Shaping
from pipeline.stages import outputs, run_stage

CHECKPOINTS_VARIABLE = "GUIDED_LANDER_CHECKPOINTS"
DIAGNOSTICS = "diagnostics"  # under the report folder: SB3's own training diagnostics (dvclive)


def checkpoint_folder(default: Path, curriculum: str, run: dict) -> Path:
    """Where the run's checkpoints go: ``default``, or a folder of its own (named for the curriculum
    and a hash of ``run``) under ``$GUIDED_LANDER_CHECKPOINTS`` when that is set."""
    shared = os.environ.get(CHECKPOINTS_VARIABLE)
    if not shared:
        return default
    digest = hashlib.sha256(json.dumps(run, sort_keys=True).encode()).hexdigest()[:12]
    return Path(shared).expanduser() / f"{curriculum}-{digest}"


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    params = load_params()
    if len(argv) != 1 or argv[0] not in params.curricula:
        raise ParamsError(f"usage: train_agent <curriculum>; curricula in {PARAMS_FILE}: {', '.join(params.curricula)}")
    curriculum = argv[0]
    use_torch_threads()
    settings = params.algos[params.algo]
    steps = settings.steps[curriculum]
    languages = params.curricula[curriculum]
    training = params.training
    gamma = discount(params.algo, settings)
    # Settings that can be refused come before any work and before anything is deleted.
    warmup = pilot_warmup(params.algo, settings.backend, training.pilot_steps, training.pilot_noise, params.seed)
    cloning = pilot_cloning(params.algo, settings.backend, training.pilot_steps, training.pilot_noise, params.seed)
    guidance = Guidance(outputs.ENCODERS, expected_embedding_dim=params.encoders.embedding_dim)

    out, report, checkpoints = outputs.agent_dirs(curriculum)
    for folder in (out, report):
        if folder.exists():
            shutil.rmtree(folder)
    out.mkdir(parents=True)

    generator = None
    if curriculum in params.generated:
        holdout = (params.evaluate.holdout.paths, params.evaluate.holdout.seed)
        generator = route_generator(params.generated[curriculum], holdout)
    shaping = Shaping(
        training.shaping,
        training.landing_shaping,
        training.touchdown_shaping,
        gamma,
        training.shaping_form,
        training.step_penalty,
    )
    away_start = params.away_starts.get(curriculum, 0.0)
    env = make_training_env(
        languages, settings.n_envs, guidance, params.seed, shaping, generator, training.part_way, away_start
    )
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
        "shaping_gamma": gamma,
        "shaping_form": training.shaping_form,
        "part_way": training.part_way,
        **({"away_start": away_start} if away_start else {}),
        **({"pilot_warmup": asdict(warmup)} if warmup else {}),
        **({"pilot_cloning": asdict(cloning)} if cloning else {}),
        "generated": asdict(params.generated[curriculum]) if generator else None,
        "settings": json.loads(json.dumps(asdict(settings))),
        "encoder_checksum": guidance.checksum,
    }
    checkpoints = checkpoint_folder(checkpoints, curriculum, run)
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
        model.learn(
            total_timesteps=max(steps - done_before, 0),
            callback=CallbackList([evaluation, checkpoint]),
            reset_num_timesteps=False,
            progress_bar=True,
        )
        model.dump_logs()  # SB3's diagnostics at the final step: every training has some
        final = evaluation.evaluate()  # the saved model's; logged last, so dvclive's summary
    wall = time.perf_counter() - started
    model.save(out / MODEL_FILE)
    checkpoint.clear()
    record = dict(run)
    record.update(
        {
            "curriculum": curriculum,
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
    print(f"train_agent: {params.algo} on {curriculum}, {model.num_timesteps} steps in {wall:.0f} s: {final}")


if __name__ == "__main__":
    run_stage(main)
