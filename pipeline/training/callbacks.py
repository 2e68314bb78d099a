"""What runs beside a training: the evaluations on the curriculum's paths (the learning curve) and
SB3's own diagnostics, both to dvclive.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import KVWriter

import pipeline  # noqa: F401  (registers GuidedLunarLander-v0)
from pipeline.embedding.guidance import Guidance
from pipeline.evaluation.policies import EPISODES_AT_ONCE, AgentPolicy
from pipeline.lander.episodes import run_episodes
from pipeline.lander.monitor import monitored_env

EVAL_SEED_OFFSET = 10_000_000  # evaluation episodes use seeds from here: disjoint from training's


def next_multiple(steps: int, every: int) -> int:
    """The first multiple of ``every`` after ``steps``: when a periodic callback fires next."""
    return (steps // every + 1) * every


class GuidedEvalCallback(BaseCallback):
    """Every ``eval_every`` env steps: deterministic episodes on the curriculum's paths, logged.

    Logs, against env steps, the evaluation's mean reward (the paper's reward), success rate and
    mean episode length, and the training episodes' mean reward and length (SB3's Monitor), to a
    dvclive ``Live`` (DVC plots) and to ``self.history``.
    """

    def __init__(self, languages: Sequence[str], guidance: Guidance, eval_every: int, episodes: int, live=None) -> None:
        super().__init__()
        # As the evaluate stage flies: up to EPISODES_AT_ONCE episodes side by side, one batch
        # through the encoders and the policy (the curve only: training never reads it).
        self.envs = [monitored_env(languages) for _ in range(min(episodes, EPISODES_AT_ONCE))]
        self.guidance = guidance
        self.eval_every = eval_every
        self.episodes = episodes
        self.live = live
        self.history: list[dict] = []
        self._next = eval_every
        self._last = 0  # the run's final step, known when training starts

    def _on_training_start(self) -> None:
        self._next = next_multiple(self.num_timesteps, self.eval_every)  # also when resuming
        self._last = self.locals["total_timesteps"]

    def _on_step(self) -> bool:
        # Not at the very last step: it comes before that step's update; evaluate the final model
        # after learn() instead (train_agent does).
        if self._next <= self.num_timesteps < self._last:
            self._next = next_multiple(self.num_timesteps, self.eval_every)
            self.evaluate()
        return True

    def evaluate(self) -> dict:
        paths = self.envs[0].unwrapped.paths
        starts = [
            {"seed": EVAL_SEED_OFFSET + self.num_timesteps + k, "instruction": paths[k % len(paths)]}
            for k in range(self.episodes)
        ]
        results = [run.result() for run in run_episodes(self.envs, AgentPolicy(self.model, self.guidance), starts)]
        row = {
            "step": self.num_timesteps,
            "eval/mean_reward": float(np.mean([r.reward for r in results])),
            "eval/success_rate": float(np.mean([r.success for r in results])),
            "eval/completion": float(np.mean([r.completion for r in results])),
            "eval/mean_length": float(np.mean([r.steps for r in results])),
        }
        buffer = self.model.ep_info_buffer
        if buffer:
            row["train/mean_reward"] = float(np.mean([e["r"] for e in buffer]))
            row["train/mean_length"] = float(np.mean([e["l"] for e in buffer]))
        self._record(row)
        return row

    def restore(self, history: list[dict]) -> None:
        """Take up the curve of a resumed run: its rows, logged again, before the new ones."""
        for row in history:
            self._record(row)

    def _record(self, row: dict) -> None:
        self.history.append(row)
        log_row(self.live, row)


def log_row(live, row: dict) -> None:
    """Log ``row`` (``step`` and metrics) to a dvclive ``Live`` at its step; nothing if ``live`` is None."""
    if live is None:
        return
    live.step = row["step"]
    for key, value in row.items():
        if key != "step":
            live.log_metric(key, value)
    live.next_step()


class TrainingDiagnostics(KVWriter):
    """SB3's own training diagnostics, each time its logger dumps them (every 4 episodes for the
    off-policy algorithms, every rollout for PPO): the losses, the entropy coefficient, the learning
    rate, updates, episodes and fps, as rows to a dvclive ``Live`` and to :attr:`rows`, which a
    :class:`Checkpoint` keeps, so that a resumed run's diagnostics go on from where they were.

    Attach it with :meth:`attach`; the model's logger then writes to it as to SB3's own outputs.
    """

    def __init__(self, live=None, rows: list[dict] | None = None) -> None:
        self.live = live
        self.rows: list[dict] = []
        for row in rows or []:
            self._record(row)

    def attach(self, model: BaseAlgorithm) -> None:
        model.logger.output_formats.append(self)

    def write(self, key_values: dict, key_excluded: dict, step: int = 0) -> None:
        numbers = {
            key: float(value)
            for key, value in sorted(key_values.items())
            if isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)
        }
        self._record({"step": int(step), **numbers})

    def _record(self, row: dict) -> None:
        self.rows.append(row)
        log_row(self.live, row)

    def close(self) -> None:
        pass
