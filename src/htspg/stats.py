"""Statistics over seeds as pure functions of arrays: interquartile means, percentile-bootstrap
intervals of any aggregate (and their simulated coverage), Wilson intervals of proportions, a
cluster bootstrap, the probability of improvement with its rank test and the Holm–Bonferroni
correction over a family of them, and the per-seed summaries of learning curves (rliable's
recommendations: report intervals, never best-of runs).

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
#: the family-wise error rate at which a Holm-corrected comparison counts as established
FAMILY_ALPHA = 0.05
#: the simulated coverage of :func:`interval_estimate`'s nominal 95% interval of a mean over 10
#: seeds, by the distribution of the seeds' values (:func:`interval_coverage`, 1000 samples
#: each; tests/test_stats.py measures it again): a percentile bootstrap of 10 values is
#: narrower than its name, and scipy's BCa is no better here (0.90 and 0.88;
#: benchmarks/interval_coverage.py prints both for five populations)
MEAN_INTERVAL_COVERAGE = {"normal": 0.90, "exponential": 0.86}
#: how the intervals of means are made and what they cover, for every page that shows them
MEAN_INTERVAL_NOTE = (
    "95% percentile-bootstrap intervals (nominal: over 10 seeds they cover about "
    f"{MEAN_INTERVAL_COVERAGE['normal']:.0%} of a normal mean and "
    f"{MEAN_INTERVAL_COVERAGE['exponential']:.0%} of an exponential one, simulated)"
)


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


def interval_coverage(
    draw: Callable[[np.random.Generator, tuple[int, int]], Array],
    truth: float,
    seeds: int = 10,
    simulations: int = 1000,
    aggregate: Aggregate = np.mean,
    seed: int = 0,
    resamples: int = BOOTSTRAP_RESAMPLES,
) -> float:
    """The fraction of ``simulations`` samples of ``seeds`` values whose
    :func:`interval_estimate` of ``aggregate`` holds ``truth``, the population's value:
    ``draw(rng, shape)`` returns ``shape`` independent values. All samples are bootstrapped in
    one vectorized call (each is a column of a ``[seeds, simulations]`` array)."""
    rng = np.random.default_rng(seed)
    values = draw(rng, (seeds, simulations))
    _, lo, hi = interval_estimate(values, aggregate, seed=seed, resamples=resamples)
    return float(np.mean((lo <= truth) & (truth <= hi)))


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
    percentile-bootstrap interval that resamples the seeds of each sample independently, and
    ``p``, the :func:`rank_test` of P = ½.

    0.5: neither is better; 1: every seed of ``x`` beats every seed of ``y``. Where every value
    of both samples is the same the interval collapses to the point.
    """
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if len(x) < 1 or len(y) < 1:
        raise ValueError("probability_of_improvement needs at least one value in each sample")

    def score(a: Array, b: Array, axis: int = -1) -> Array:
        u = scipy.stats.mannwhitneyu(a, b, axis=axis, method="asymptotic").statistic
        return u / (a.shape[axis] * b.shape[axis])

    point, p = float(score(x, y)), rank_test(x, y)
    if np.all(np.concatenate([x, y]) == x[0]) or min(len(x), len(y)) < 2:
        return {"probability": point, "ci95": [point, point], "n": len(x), "m": len(y), "p": p}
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
    return {"probability": point, "ci95": interval, "n": len(x), "m": len(y), "p": p}


def rank_test(x: ArrayLike, y: ArrayLike) -> float:
    """The two-sided p-value of the Mann–Whitney U test of P(X > Y) + ½P(X = Y) = ½, the
    rank test whose statistic is the probability of improvement (scipy's default: the exact
    distribution when a sample has at most 8 values and there are no ties, else the normal
    approximation with tie and continuity corrections, as for 10 seeds against 10). Two
    samples of one and the same constant give 1."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if np.all(np.concatenate([x, y]) == x[0]):
        return 1.0
    return float(scipy.stats.mannwhitneyu(x, y, alternative="two-sided").pvalue)


def holm(pvalues: ArrayLike) -> Array:
    """Holm–Bonferroni adjusted p-values of a family of tests (Holm 1979): the i-th smallest
    of m becomes max over j ≤ i of (m − j + 1)·p₍ⱼ₎, capped at 1. Rejecting where the
    adjusted value is below α keeps the family-wise error rate at α under any dependence."""
    p = np.asarray(pvalues, dtype=np.float64)
    order = np.argsort(p, kind="stable")
    m = len(p)
    stepped = np.maximum.accumulate((m - np.arange(m)) * p[order])
    adjusted = np.empty(m)
    adjusted[order] = np.minimum(stepped, 1.0)
    return adjusted


def holm_family(
    comparisons: Sequence[dict[str, Any]], alpha: float = FAMILY_ALPHA
) -> list[dict[str, Any]]:
    """A family of :func:`probability_of_improvement` results, each copied with its
    Holm-adjusted ``p_holm`` over the family, the ``family`` size and its
    :func:`holm_verdict`."""
    adjusted = holm([c["p"] for c in comparisons]) if comparisons else np.empty(0)
    return [
        {
            **c,
            "p_holm": float(a),
            "family": len(comparisons),
            "verdict": holm_verdict(c["probability"], float(a), alpha),
        }
        for c, a in zip(comparisons, adjusted, strict=True)
    ]


def holm_verdict(probability: float, adjusted_p: float, alpha: float = FAMILY_ALPHA) -> str:
    """What a comparison X vs Y says once its family is corrected: "X better" or "Y better"
    where the Holm-adjusted p is below ``alpha`` (the side from P(X > Y)), else
    "not established"."""
    if adjusted_p >= alpha or probability == 0.5:
        return "not established"
    return "X better" if probability > 0.5 else "Y better"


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
