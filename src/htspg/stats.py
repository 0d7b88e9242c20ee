"""Statistics over seeds as pure functions of arrays: interquartile means, percentile-bootstrap
intervals of any aggregate, Wilson intervals of proportions, a cluster bootstrap, and the
per-seed summaries of learning curves (rliable's recommendations: report intervals, never
best-of runs).

The aggregate is passed in, as in rliable's ``get_interval_estimates(score_dict, func)``:
any ``aggregate(x, axis=k)`` that reduces an axis (``np.mean``, :func:`iqm`, ``np.median``).
Nothing here reads files or knows a task; it imports only numpy and scipy.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy.stats
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]
Aggregate = Callable[..., Any]
#: bootstrap resamples of every interval
BOOTSTRAP_RESAMPLES = 2000


def iqm(values: ArrayLike, axis: int = 0) -> Array:
    """Interquartile mean: the mean of the middle 50% (scipy's 25%-trimmed mean)."""
    return scipy.stats.trim_mean(values, 0.25, axis=axis)


#: the aggregates :func:`bootstrap_ci` knows by name
AGGREGATES: dict[str, Aggregate] = {"mean": np.mean, "iqm": iqm}


def interval_estimate(
    values: ArrayLike,
    aggregate: Aggregate = np.mean,
    confidence: float = 0.95,
    seed: int = 0,
    resamples: int = BOOTSTRAP_RESAMPLES,
) -> tuple[Array, Array, Array]:
    """``aggregate`` over axis 0 (seeds) and its percentile-bootstrap interval.

    ``values`` is ``[n_seeds, ...]``; returns (point, low, high), each shaped
    ``values.shape[1:]``. ``aggregate`` is called as ``aggregate(x, axis=k)``. With a single
    seed, or when every seed has the same values, the interval collapses to the point.
    """
    values = np.asarray(values, dtype=np.float64)
    point = aggregate(values, axis=0)
    if len(values) < 2 or np.all(values == values[:1]):
        return point, point.copy(), point.copy()
    res = scipy.stats.bootstrap(
        (values,),
        lambda x, axis: aggregate(x, axis=axis),
        axis=0,
        vectorized=True,
        confidence_level=confidence,
        n_resamples=resamples,
        method="percentile",
        random_state=np.random.default_rng(seed),
    )
    return point, res.confidence_interval.low, res.confidence_interval.high


def bootstrap_ci(
    values: ArrayLike, statistic: str = "mean", confidence: float = 0.95, seed: int = 0
) -> tuple[Array, Array, Array]:
    """:func:`interval_estimate` of an aggregate named in :data:`AGGREGATES` ("mean", "iqm")."""
    if statistic not in AGGREGATES:
        raise ValueError(f"unknown statistic {statistic!r}; one of {sorted(AGGREGATES)}")
    return interval_estimate(values, AGGREGATES[statistic], confidence, seed)


def mean_interval(values: ArrayLike) -> dict[str, Any]:
    """The mean over seeds of scalar ``values`` and its 95% bootstrap interval, as JSON."""
    point, lo, hi = bootstrap_ci(np.asarray(values, dtype=np.float64))
    return {"mean": float(point), "ci95": [float(lo), float(hi)]}


def proportion_ci(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a proportion (sensible at 0/n and n/n, unlike a bootstrap)."""
    ci = scipy.stats.binomtest(successes, trials).proportion_ci(confidence, method="wilson")
    return float(ci.low), float(ci.high)


def seed_fraction(values: ArrayLike, at_least: float = 0.5) -> dict[str, Any]:
    """The fraction of seeds whose value is at least ``at_least``, with its Wilson interval."""
    values = np.asarray(values, dtype=np.float64)
    hits = int(np.sum(values >= at_least))
    return {
        "fraction": hits / len(values),
        "seeds": hits,
        "of": len(values),
        "ci95": list(proportion_ci(hits, len(values))),
    }


def probability_of_improvement(
    x: ArrayLike,
    y: ArrayLike,
    confidence: float = 0.95,
    seed: int = 0,
    resamples: int = BOOTSTRAP_RESAMPLES,
) -> dict[str, Any]:
    """P(X > Y) + ½ P(X = Y) for a run X of one configuration and a run Y of another (rliable's
    probability of improvement): the Mann–Whitney U of ``x`` over ``n·m``, with a
    percentile-bootstrap interval that resamples the seeds of each sample independently.

    0.5: neither is better; 1: every seed of ``x`` beats every seed of ``y``. Where every value
    of both samples is the same the interval collapses to the point.
    """
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if len(x) < 1 or len(y) < 1:
        raise ValueError("probability_of_improvement needs at least one value in each sample")

    def score(a: Array, b: Array, axis: int = -1) -> Array:
        u = scipy.stats.mannwhitneyu(a, b, axis=axis, method="asymptotic").statistic
        return u / (a.shape[axis] * b.shape[axis])

    point = float(score(x, y))
    if np.all(np.concatenate([x, y]) == x[0]) or min(len(x), len(y)) < 2:
        return {"probability": point, "ci95": [point, point], "n": len(x), "m": len(y)}
    res = scipy.stats.bootstrap(
        (x, y),
        score,
        paired=False,
        vectorized=True,
        confidence_level=confidence,
        n_resamples=resamples,
        method="percentile",
        random_state=np.random.default_rng(seed),
    )
    interval = [float(res.confidence_interval.low), float(res.confidence_interval.high)]
    return {"probability": point, "ci95": interval, "n": len(x), "m": len(y)}


def cluster_interval(
    groups: Sequence[ArrayLike], seed: int = 0, resamples: int = BOOTSTRAP_RESAMPLES
) -> dict[str, Any]:
    """The mean over all values and a 95% bootstrap interval that resamples whole groups
    (seeds): each resampled group brings all its values (e.g. a seed's episodes)."""
    arrays = [np.asarray(g, dtype=np.float64) for g in groups]
    pooled = np.concatenate(arrays)
    rng = np.random.default_rng(seed)
    stats = []
    for _ in range(resamples):
        pick = rng.integers(0, len(arrays), len(arrays))
        stats.append(np.concatenate([arrays[i] for i in pick]).mean())
    lo, hi = np.percentile(stats, [2.5, 97.5])
    return {"mean": float(pooled.mean()), "ci95": [float(lo), float(hi)]}


def steps_to_threshold(runs: Sequence[tuple[ArrayLike, ArrayLike]], threshold: float) -> Array:
    """Per seed, given its ``(steps, values)`` at every evaluation, the steps at which a value
    first reached ``threshold`` (NaN where none did)."""
    out = np.full(len(runs), np.nan)
    for i, (x, y) in enumerate(runs):
        hit = np.flatnonzero(np.asarray(y) >= threshold)
        if hit.size:
            out[i] = np.asarray(x)[hit[0]]
    return out


def late_fluctuation(runs: Sequence[tuple[ArrayLike, ArrayLike]], fraction: float = 0.5) -> Array:
    """Per seed, given its ``(steps, values)`` at every evaluation, the standard deviation of
    its values over the last ``fraction`` of its evaluations: how much a run still swings once
    it has trained."""
    out = np.empty(len(runs))
    for i, (_, y) in enumerate(runs):
        y = np.asarray(y)
        tail = y[int(len(y) * (1.0 - fraction)) :]
        out[i] = float(np.std(tail)) if len(tail) else np.nan
    return out
