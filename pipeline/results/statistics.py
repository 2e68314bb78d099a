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


def over_runs_and_paths(matrix: np.ndarray, episodes: np.ndarray) -> dict:
    """A ``(runs, paths)`` matrix of per-path rates -> its mean and 95% interval: the stratified
    bootstrap (:func:`stratified_estimates`) over several runs; over one run, the Wilson interval of
    its pooled episodes (``episodes``, the same shape), since one run's paths give no spread of runs."""
    if len(matrix) > 1:
        estimates = stratified_estimates(matrix)
        return {"mean": estimates["mean"], "ci95": estimates["mean_ci95"]}
    successes = int(round(float((matrix * episodes).sum())))
    trials = int(episodes.sum())
    return {"mean": round(successes / trials, 4), "ci95": [round(v, 4) for v in wilson_interval(successes, trials)]}
