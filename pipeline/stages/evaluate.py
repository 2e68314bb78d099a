"""Stage ``evaluate`` (a DVC matrix over the curricula): fly the trained agent on its suites.

``python -m pipeline.stages.evaluate <curriculum>``. The agent of ``train_agent`` flies the
``seen`` suite and the suites of ``evaluate.suites.<curriculum>``, ``evaluate.episodes`` episodes a
path, deterministic actions, seeds disjoint from training; the scripted pilot flies the same
episodes. Outputs:

* ``reports/eval/<curriculum>/metrics.json``: per suite, the agent's mean and std of the paper's
  reward, success, completion, landing rate, episode length, the paper's average, and per path
  reward and success (DVC metrics: ``dvc metrics diff``, ``dvc exp show``);
* ``reports/eval/<curriculum>/paths.csv``: one row per path, the agent's numbers and the pilot's
  success and reward beside them (DVC plots);
* ``reports/eval/<curriculum>/pilot.json``: the pilot's summary per suite (the oracle row);
* ``data/eval/<curriculum>/episodes.parquet``: every episode with its trajectory (for the report).
"""

from __future__ import annotations

import json
import shutil
import sys

import gymnasium as gym

from pipeline.agents import load_agent, make_guided_env
from pipeline.datasets import write_table
from pipeline.evaluation import (
    EPISODES_SCHEMA,
    curriculum_suites,
    episodes_table,
    fly_suites,
    per_path,
    pilot_policy,
    policy_of,
    suite_metrics,
    summarize,
)
from pipeline.params import PARAMS_FILE, ParamsError, load_params
from pipeline.stages import paths
from pipeline.suites import paper_average

EPISODES_FILE = "episodes.parquet"


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    params = load_params()
    if len(argv) != 1 or argv[0] not in params.curricula:
        raise ParamsError(f"usage: evaluate <curriculum>; curricula in {PARAMS_FILE}: {', '.join(params.curricula)}")
    curriculum = argv[0]
    languages = params.curricula[curriculum]
    model, record, guidance = load_agent(paths.AGENTS / curriculum, paths.ENCODERS)
    suites = curriculum_suites(languages, params.evaluate.suites[curriculum])

    report, data = paths.EVAL_REPORT / curriculum, paths.EVAL_EPISODES / curriculum
    for folder in (report, data):
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)

    episodes = params.evaluate.episodes
    agent_records = fly_suites(make_guided_env(languages, guidance), policy_of(model), suites, episodes, params.seed)
    pilot_env = gym.make("GuidedLunarLander-v0")
    pilot_records = fly_suites(pilot_env, pilot_policy, suites, episodes, params.seed, pilot="pilot")
    table = episodes_table(agent_records + pilot_records)
    write_table(table, data / EPISODES_FILE, EPISODES_SCHEMA)

    frame = table.drop_columns(["trajectory_x", "trajectory_y"]).to_pandas()
    agent, pilot = frame[frame.pilot == "agent"], frame[frame.pilot == "pilot"]
    algo = record["algo"]
    paper = {name: paper_average(name, languages, algo) for name in suites}
    metrics = suite_metrics(agent, paper)
    (report / "metrics.json").write_text(json.dumps(metrics, indent=2, ensure_ascii=False) + "\n")
    pilot_summary = {name: summarize(group) for name, group in pilot.groupby("suite", sort=False)}
    (report / "pilot.json").write_text(json.dumps(pilot_summary, indent=2) + "\n")

    rows = per_path(agent).drop(columns="pilot")
    oracle = per_path(pilot)
    rows["pilot_success_rate"] = oracle.success_rate.to_numpy()
    rows["pilot_reward"] = oracle.reward.to_numpy()
    paper_rewards = {
        (name, number): entry.paper_reward.get(algo)
        for name, entries in suites.items()
        for number, entry in enumerate(entries, start=1)
    }
    rows["paper_reward"] = [paper_rewards[(s, n)] for s, n in zip(rows.suite, rows.path_number, strict=True)]
    rows.insert(0, "label", [f"{s} {n}" for s, n in zip(rows.suite, rows.path_number, strict=True)])
    rows.to_csv(report / "paths.csv", index=False)

    for name in suites:
        m = metrics[name]
        print(
            f"evaluate {curriculum} ({algo}) on {name}: success {m['success_rate']:.0%}, "
            f"completion {m['completion']:.0%}, reward {m['reward']:.1f} (paper {m['paper_reward']}); "
            f"pilot success {pilot_summary[name]['success_rate']:.0%}"
        )


if __name__ == "__main__":
    main()
