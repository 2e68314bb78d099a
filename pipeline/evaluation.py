"""Flying the evaluation suites (SPEC section 4) and summarizing the episodes.

An agent is evaluated on the ``seen`` suite (its curriculum's training paths) and on the unseen and
mixed-language suites the params assign to its curriculum; each path is flown ``episodes`` times
with deterministic actions and seeds that no training or training-time evaluation uses. The
scripted pilot flies the same episodes (same paths, same seeds, so the same terrains) as the
oracle row.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import gymnasium as gym
import pandas as pd
import pyarrow as pa
from tqdm import tqdm

from pipeline.episodes import EpisodeResult, Policy, run_episode
from pipeline.params import MAX_EPISODES_PER_PATH
from pipeline.suites import SEEN, SuitePath, seen_suite, suite

# Seeds of evaluation episodes: far above those of training (small) and of the training-time
# evaluations (pipeline.agents.EVAL_SEED_OFFSET + env steps), below 2**32.
TEST_SEED_OFFSET = 2_000_000_000
TRAJECTORY_EVERY = 2  # env steps between the recorded trajectory points

EPISODES_SCHEMA = pa.schema(
    [
        pa.field("suite", pa.string(), nullable=False),
        pa.field("path_number", pa.int16(), nullable=False),  # 1-based, as in the paper's tables
        pa.field("path", pa.string(), nullable=False),  # the instruction
        pa.field("pilot", pa.string(), nullable=False),  # "agent" or "pilot" (the scripted oracle)
        pa.field("episode", pa.int16(), nullable=False),
        pa.field("seed", pa.int64(), nullable=False),
        pa.field("reward", pa.float64(), nullable=False),  # the paper's reward
        pa.field("steps", pa.int16(), nullable=False),
        pa.field("success", pa.bool_(), nullable=False),
        pa.field("waypoints_reached", pa.int8(), nullable=False),
        pa.field("path_length", pa.int8(), nullable=False),
        pa.field("landed", pa.bool_(), nullable=False),
        pa.field("crashed", pa.bool_(), nullable=False),
        pa.field("trajectory_x", pa.list_(pa.float32()), nullable=False),  # world units, every 2nd step
        pa.field("trajectory_y", pa.list_(pa.float32()), nullable=False),
    ]
)

SUMMARY_KEYS = ("reward", "reward_std", "success_rate", "completion", "landing_rate", "mean_length", "episodes")


def curriculum_suites(languages: Sequence[str], extra: Sequence[str]) -> dict[str, list[SuitePath]]:
    """``seen`` (the training paths in ``languages``), then each suite named in ``extra``."""
    return {SEEN: seen_suite(languages), **{name: suite(name) for name in extra}}


def episode_seed(seed: int, path_number: int, episode: int) -> int:
    """The env seed of one evaluation episode; ``seed`` is the params' seed."""
    if not 0 <= episode < MAX_EPISODES_PER_PATH:
        raise ValueError(f"episode must be in [0, {MAX_EPISODES_PER_PATH}), not {episode}")
    return TEST_SEED_OFFSET + seed * 1_000_000 + path_number * MAX_EPISODES_PER_PATH + episode


@dataclass(frozen=True)
class EpisodeRecord:
    suite: str
    path_number: int
    pilot: str
    episode: int
    result: EpisodeResult

    def row(self) -> dict:
        r = self.result
        xs, ys = zip(*r.trajectory[::TRAJECTORY_EVERY], strict=True) if r.trajectory else ((), ())
        return {
            "suite": self.suite,
            "path_number": self.path_number,
            "path": r.path,
            "pilot": self.pilot,
            "episode": self.episode,
            "seed": r.seed,
            "reward": r.reward,
            "steps": r.steps,
            "success": r.success,
            "waypoints_reached": r.waypoints_reached,
            "path_length": r.path_length,
            "landed": r.landed,
            "crashed": r.crashed,
            "trajectory_x": list(xs),
            "trajectory_y": list(ys),
        }


def fly_suites(
    env: gym.Env,
    policy_for: Callable[[gym.Env], Policy],
    suites: dict[str, list[SuitePath]],
    episodes: int,
    seed: int,
    pilot: str = "agent",
) -> list[EpisodeRecord]:
    """Fly every path of ``suites`` ``episodes`` times; ``policy_for(env)`` gives each episode's policy."""
    total = episodes * sum(map(len, suites.values()))
    records = []
    with tqdm(total=total, desc=f"evaluate {pilot}", unit="ep") as bar:
        for name, entries in suites.items():
            for number, entry in enumerate(entries, start=1):
                for episode in range(episodes):
                    result = run_episode(
                        env,
                        policy_for(env),
                        seed=episode_seed(seed, number, episode),
                        instruction=entry.path,
                        record_trajectory=True,
                    )
                    records.append(EpisodeRecord(name, number, pilot, episode, result))
                    bar.update()
    return records


def episodes_table(records: Sequence[EpisodeRecord]) -> pa.Table:
    return pa.Table.from_pylist([r.row() for r in records], schema=EPISODES_SCHEMA)


def summarize(episodes: pd.DataFrame) -> dict[str, float]:
    """Mean and (population) standard deviation of the paper's reward, and the rates, of some episodes."""
    if episodes.empty:
        raise ValueError("no episodes to summarize")
    return {
        "reward": round(float(episodes.reward.mean()), 2),
        "reward_std": round(float(episodes.reward.std(ddof=0)), 2),
        "success_rate": round(float(episodes.success.mean()), 4),
        "completion": round(float((episodes.waypoints_reached / episodes.path_length).mean()), 4),
        "landing_rate": round(float(episodes.landed.mean()), 4),
        "mean_length": round(float(episodes.steps.mean()), 1),
        "episodes": int(len(episodes)),
    }


def per_path(episodes: pd.DataFrame) -> pd.DataFrame:
    """One row per (pilot, suite, path): :func:`summarize` of its episodes."""
    rows = [
        {"pilot": pilot, "suite": name, "path_number": number, "path": group.path.iloc[0], **summarize(group)}
        for (pilot, name, number), group in episodes.groupby(["pilot", "suite", "path_number"], sort=False)
    ]
    return pd.DataFrame(rows)


def suite_metrics(episodes: pd.DataFrame, paper: dict[str, float | None]) -> dict:
    """``metrics.json``: per suite, the summary of all its episodes, the paper's average reward and,
    per path, reward and success rate (for ``dvc metrics diff`` and ``python -m pipeline compare``)."""
    metrics = {}
    for name, group in episodes.groupby("suite", sort=False):
        paths = {
            str(number): {"reward": row["reward"], "success_rate": row["success_rate"]}
            for number, row in per_path(group).set_index("path_number").iterrows()
        }
        metrics[name] = {**summarize(group), "paper_reward": paper.get(name), "paths": paths}
    return metrics


def policy_of(model) -> Callable[[gym.Env], Policy]:
    """An SB3 model's deterministic policy, for :func:`fly_suites`."""
    return lambda _env: lambda observation: model.predict(observation, deterministic=True)[0]


def pilot_policy(env: gym.Env) -> Policy:
    """The scripted pilot (noise-free), for :func:`fly_suites`; it reads the env, not the observation."""
    from pipeline.pilot import ScriptedPilot

    return ScriptedPilot().policy(env)
