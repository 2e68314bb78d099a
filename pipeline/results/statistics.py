"""The statistics of the results: a mean over seeds with its bootstrap interval, and rliable's stratified
bootstrap of the mean and interquartile mean over runs and paths."""

from __future__ import annotations

import numpy as np
from scipy.stats import bootstrap, trim_mean

from pipeline.evaluation.evaluate import (
    wilson_interval,
)


def mean_interval(values: list[float], seed: int = 0) -> dict:
    """Mean over seeds, its 95% percentile-bootstrap interval (``scipy.stats.bootstrap``, 10,000
    resamples of the seeds; None for a single seed), and the values themselves."""
    values = [float(v) for v in values]
    mean = float(np.mean(values))
    ci = None
    if len(values) > 1:
        if len(set(values)) == 1:  # every resample has this mean
            ci = [values[0], values[0]]
        else:
            result = bootstrap(
                (np.asarray(values),),
                np.mean,
                confidence_level=0.95,
                n_resamples=10_000,
                method="percentile",
                rng=np.random.default_rng(seed),
            )
            ci = [float(result.confidence_interval.low), float(result.confidence_interval.high)]
    digits = 4 if all(0 <= v <= 1 for v in values) else 2
    return {
        "mean": round(mean, digits),
        "ci95": None if ci is None else [round(v, digits) for v in ci],
        "per_seed": [round(v, digits) for v in values],
    }


def _iqm(scores: np.ndarray, axis: int = -1) -> np.ndarray:
    """The interquartile mean: the mean of the middle half of the scores (rliable's ``aggregate_iqm``)."""
    return trim_mean(scores, 0.25, axis=axis)


def stratified_estimates(scores: np.ndarray, seed: int = 0, resamples: int = 10_000) -> dict:
    """The mean and the interquartile mean of a ``(seeds, paths)`` score matrix, each with its 95%
    percentile interval under the stratified bootstrap of Agarwal et al. (2021, rliable): the seeds
    resampled with replacement within each path, independently, so that the interval holds the spread
    between seeds and between paths. ``scipy.stats.bootstrap`` with one sample per path is that
    bootstrap (rliable's own needs ``arch<8``, which does not run on pandas 3). One seed: no interval."""
    scores = np.asarray(scores, dtype=float)
    seeds, paths = scores.shape
    if seeds < 1 or paths < 1:
        raise ValueError("stratified_estimates needs at least one seed and one path")
    estimates = {"mean": float(scores.mean()), "iqm": float(_iqm(scores.ravel()))}
    intervals: dict[str, list[float] | None] = {"mean": None, "iqm": None}
    if seeds > 1:
        samples = tuple(scores[:, column] for column in range(paths))

        def flat(stacked: tuple[np.ndarray, ...]) -> np.ndarray:  # (..., seeds * paths)
            joined = np.stack(stacked, axis=-1)
            return joined.reshape(*joined.shape[:-2], -1)

        statistics = {
            "mean": lambda *s, axis=-1: flat(s).mean(axis=-1),
            "iqm": lambda *s, axis=-1: _iqm(flat(s)),
        }
        for name, statistic in statistics.items():
            if np.ptp(scores) == 0:  # every resample gives the same value
                intervals[name] = [estimates[name]] * 2
                continue
            result = bootstrap(
                samples,
                statistic,
                n_resamples=resamples,
                vectorized=True,
                paired=False,
                method="percentile",
                confidence_level=0.95,
                rng=np.random.default_rng(seed),
            )
            intervals[name] = [float(result.confidence_interval.low), float(result.confidence_interval.high)]
    return {
        "mean": round(estimates["mean"], 4),
        "mean_ci95": None if intervals["mean"] is None else [round(v, 4) for v in intervals["mean"]],
        "iqm": round(estimates["iqm"], 4),
        "iqm_ci95": None if intervals["iqm"] is None else [round(v, 4) for v in intervals["iqm"]],
        "per_seed": [round(float(v), 4) for v in scores.mean(axis=1)],
    }


def two_level_estimates(scores: np.ndarray, seed: int = 0, resamples: int = 10_000) -> dict:
    """:func:`stratified_estimates`' estimates of a ``(seeds, paths)`` matrix whose paths are a random
    draw (the holdout, "any instruction"), its intervals from the two-level bootstrap: the paths
    resampled with replacement, then whole seeds (each seed keeps its own score on every path drawn),
    so that the interval holds the draw of the paths and the spread between seeds, each seed's agent
    tied to all its paths. One seed: the paths alone are resampled."""
    scores = np.asarray(scores, dtype=float)
    seeds, paths = scores.shape
    if seeds < 1 or paths < 1:
        raise ValueError("two_level_estimates needs at least one seed and one path")
    rng = np.random.default_rng(seed)
    drawn_paths = rng.integers(0, paths, size=(resamples, 1, paths))
    drawn_seeds = rng.integers(0, seeds, size=(resamples, seeds, 1))
    resampled = scores[drawn_seeds, drawn_paths].reshape(resamples, -1)  # (resamples, seeds * paths)
    out = {}
    for name, statistic in {"mean": lambda x: x.mean(axis=-1), "iqm": lambda x: _iqm(x, axis=-1)}.items():
        values = statistic(resampled)
        out[name] = round(float(statistic(scores.reshape(1, -1))[0]), 4)
        out[f"{name}_ci95"] = [round(float(v), 4) for v in np.percentile(values, [2.5, 97.5])]
    return {**out, "per_seed": [round(float(v), 4) for v in scores.mean(axis=1)], "interval": "two-level"}


def suite_estimates(scores: np.ndarray, drawn: bool) -> dict:
    """A suite's :func:`two_level_estimates` if its paths are ``drawn`` (generated), else its
    :func:`stratified_estimates` (fixed paths, the paper's: only the seeds vary)."""
    return two_level_estimates(scores) if drawn else stratified_estimates(scores)


def over_runs_and_paths(matrix: np.ndarray, episodes: np.ndarray, drawn: bool = False) -> dict:
    """A ``(runs, paths)`` matrix of per-path rates -> its mean and 95% interval: :func:`suite_estimates`
    over several runs, or over one run of ``drawn`` paths; over one run of fixed paths, the Wilson
    interval of its pooled episodes (``episodes``, the same shape), since one run's paths give no spread
    of runs."""
    if len(matrix) > 1 or drawn:
        estimates = suite_estimates(matrix, drawn)
        return {"mean": estimates["mean"], "ci95": estimates["mean_ci95"]}
    successes = int(round(float((matrix * episodes).sum())))
    trials = int(episodes.sum())
    return {"mean": round(successes / trials, 4), "ci95": [round(v, 4) for v in wilson_interval(successes, trials)]}
