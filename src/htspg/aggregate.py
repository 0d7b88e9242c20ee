"""Aggregates over several tasks in rliable's manner (Agarwal et al., NeurIPS 2021): scores
min-max normalized per task, an aggregate (the interquartile mean) over every run of every
task, its stratified-bootstrap interval, and performance profiles.

rliable itself is not a dependency (its 1.2.0 does not import beside pandas 3); these are
the same estimators written with numpy and scipy. A score matrix is ``[runs, tasks]``: row
``i`` holds seed ``i`` of every task, so that each task keeps its own runs when resampled.
Nothing here reads files or knows a task.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from htspg.stats import BOOTSTRAP_RESAMPLES, iqm

Array = NDArray[np.float64]


def min_max_normalize(scores: ArrayLike, low: ArrayLike, high: ArrayLike) -> Array:
    """``(scores − low) / (high − low)`` per task (the last axis): 0 at a task's reference
    low (e.g. a random policy's score or the metric's floor), 1 at its high (the metric's
    ceiling). A task whose ``high`` equals its ``low`` is an error, not a division by zero."""
    scores = np.asarray(scores, dtype=np.float64)
    low = np.broadcast_to(np.asarray(low, dtype=np.float64), scores.shape[-1:])
    high = np.broadcast_to(np.asarray(high, dtype=np.float64), scores.shape[-1:])
    if np.any(high == low):
        raise ValueError(f"min-max normalization needs high != low for every task: {low}, {high}")
    return (scores - low) / (high - low)


def _flat_aggregate(aggregate: Callable[..., Any]) -> Callable[[Array], float]:
    """``aggregate`` of a ``[runs, tasks]`` matrix taken over all of its runs at once."""
    return lambda matrix: float(aggregate(matrix.reshape(-1), axis=0))


def stratified_bootstrap(
    scores: ArrayLike,
    statistic: Callable[[Array], Any],
    confidence: float = 0.95,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = 0,
) -> tuple[Array, Array, Array]:
    """``statistic`` of a ``[runs, tasks]`` score matrix and its stratified percentile-
    bootstrap interval: each resample draws, for every task independently, as many runs as
    it has, with replacement (rliable's ``StratifiedBootstrap``). Returns (point, low, high)
    shaped like ``statistic``'s value."""
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim != 2 or len(scores) < 1:
        raise ValueError(f"a score matrix is [runs, tasks]; got shape {scores.shape}")
    point = np.asarray(statistic(scores), dtype=np.float64)
    runs, tasks = scores.shape
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, runs, size=(resamples, runs, tasks))
    columns = np.arange(tasks)
    samples = np.stack([np.asarray(statistic(scores[d, columns])) for d in draws])
    alpha = (1 - confidence) / 2
    low, high = np.quantile(samples, [alpha, 1 - alpha], axis=0)
    return point, low, high


def aggregate_interval(
    scores: ArrayLike,
    aggregate: Callable[..., Any] = iqm,
    confidence: float = 0.95,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = 0,
) -> dict[str, Any]:
    """The aggregate (default the IQM) over every run of every task of a ``[runs, tasks]``
    normalized score matrix, with its stratified-bootstrap interval, as
    ``{"mean": ..., "ci95": [low, high], "method": ...}``."""
    point, low, high = stratified_bootstrap(
        scores, _flat_aggregate(aggregate), confidence, resamples, seed
    )
    return {
        "mean": float(point),
        "ci95": [float(low), float(high)],
        "method": "stratified percentile bootstrap over runs within tasks",
    }


def performance_profile(
    scores: ArrayLike,
    taus: Sequence[float] | ArrayLike,
    confidence: float = 0.95,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = 0,
) -> dict[str, Any]:
    """The run-score distribution: for each threshold τ, the fraction of all runs (of every
    task) whose normalized score exceeds τ, with its stratified-bootstrap interval."""
    taus = np.asarray(taus, dtype=np.float64)

    def profile(matrix: Array) -> Array:
        return (matrix.reshape(-1)[:, None] > taus[None, :]).mean(axis=0)

    point, low, high = stratified_bootstrap(scores, profile, confidence, resamples, seed)
    return {
        "tau": taus.tolist(),
        "fraction": point.tolist(),
        "low": low.tolist(),
        "high": high.tolist(),
    }


__all__ = [
    "aggregate_interval",
    "min_max_normalize",
    "performance_profile",
    "stratified_bootstrap",
]
