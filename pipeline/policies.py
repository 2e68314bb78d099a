"""Policies that fly many episodes at once (:data:`~pipeline.episodes.BatchPolicy`): a trained agent,
with part of its observation taken away for an ablation, and the scripted pilot. Training uses them
for its learning curve, the evaluate stage for its suites."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pipeline.episodes import EpisodeRun
from pipeline.lexicon import Lexicon, default_lexicon
from pipeline.regions import REGIONS

ABLATIONS = ("text_zeroed", "text_shuffled", "frame_zeroed")
# text_shuffled shows each target as the region four places on in reading order (a derangement:
# no region keeps its own text; bottom center, the pad, reads "top right").
SHUFFLED_REGION = {region: REGIONS[(i + 4) % len(REGIONS)] for i, region in enumerate(REGIONS)}
# Episodes flown side by side, their frames and observations one batch through the encoders and
# the agent (2.7x the env steps/s of one at a time here: `bench evaluate`). Batching changes the
# last float bits of the networks' outputs, and so, over hundreds of steps, some flights: a
# constant, not a param.
EPISODES_AT_ONCE = 16


class AgentPolicy:
    """A trained model's deterministic actions for many episodes at once (a :data:`BatchPolicy`),
    on guided observations, with part of them taken away for an ablation.

    Each env is a ``GuidedLunarLander`` made with ``render_mode="rgb_array"``, its observations the 8
    sensors; the policy renders the frames and embeds them in one batch (what
    :class:`~pipeline.guidance.GuidedObservation` does for one env).

    :param model: an SB3 or SBX model trained on ``guidance``'s observations.
    :param guidance: the :class:`~pipeline.guidance.Guidance` the model was trained with.
    :param ablation: None (the agent), or one of :data:`ABLATIONS`.
    """

    def __init__(self, model, guidance, ablation: str | None = None, lexicon: Lexicon | None = None) -> None:
        from pipeline.guidance import SENSORS  # here: the summaries (``compare``) need no torch

        if ablation is not None and ablation not in ABLATIONS:
            raise ValueError(f"unknown ablation {ablation!r}; valid: {', '.join(ABLATIONS)}")
        self.model, self.guidance, self.ablation = model, guidance, ablation
        self.lexicon = lexicon or default_lexicon()
        d = guidance.embedding_dim
        self.frame_part, self.text_part = slice(SENSORS, SENSORS + d), slice(SENSORS + d, SENSORS + 2 * d)

    def _phrase(self, run: EpisodeRun) -> str:
        target = run.env.unwrapped.progress.target
        if self.ablation == "text_shuffled":
            return self.lexicon.phrase(SHUFFLED_REGION[target.region], target.language)
        return target.text

    def observe(self, runs: Sequence[EpisodeRun]) -> np.ndarray:
        """The guided observations ``(len(runs), 8 + 2d)`` the model sees, ablated."""
        sensors = np.stack([run.observation for run in runs])
        images = np.stack([self.guidance.image(run.env) for run in runs])
        texts = np.stack([self.guidance.text_embedding(self._phrase(run)) for run in runs])
        observations = self.guidance.observe(sensors, images, texts)
        if self.ablation == "text_zeroed":
            observations[:, self.text_part] = 0.0
        elif self.ablation == "frame_zeroed":
            observations[:, self.frame_part] = 0.0
        return observations

    def __call__(self, runs: Sequence[EpisodeRun]) -> np.ndarray:
        return self.model.predict(self.observe(runs), deterministic=True)[0]


def pilot_policy(runs: Sequence[EpisodeRun]) -> np.ndarray:
    """The scripted pilot (noise-free), a :data:`BatchPolicy`; it reads the envs, not the observations."""
    from pipeline.pilot import ScriptedPilot

    pilot = ScriptedPilot()
    return np.stack([pilot.act(run.env.unwrapped) for run in runs])
