"""Statistics over seeds: learning curves on a common step grid, means and IQMs with 95%
bootstrap intervals (rliable's recommendations: report intervals, never best-of runs)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.stats
from numpy.typing import NDArray

from htspg.experiments.store import read_json, read_progress

Array = NDArray[np.float64]
BOOTSTRAP_RESAMPLES = 2000


def iqm(values: Array, axis: int = 0) -> Array:
    """Interquartile mean: the mean of the middle 50% (scipy's 25%-trimmed mean)."""
    return scipy.stats.trim_mean(values, 0.25, axis=axis)


def bootstrap_ci(
    values: Array, statistic: str = "mean", confidence: float = 0.95, seed: int = 0
) -> tuple[Array, Array, Array]:
    """The statistic over axis 0 (seeds) and its percentile-bootstrap interval.

    ``values`` is ``[n_seeds, ...]``; returns (point, low, high), each shaped
    ``values.shape[1:]``.
    With a single seed the interval collapses to the point.
    """
    values = np.asarray(values, dtype=np.float64)
    fn = np.mean if statistic == "mean" else iqm
    point = fn(values, axis=0)
    if len(values) < 2 or np.all(values == values[:1]):
        return point, point.copy(), point.copy()
    res = scipy.stats.bootstrap(
        (values,),
        lambda x, axis: fn(x, axis=axis),
        axis=0,
        vectorized=True,
        confidence_level=confidence,
        n_resamples=BOOTSTRAP_RESAMPLES,
        method="percentile",
        random_state=np.random.default_rng(seed),
    )
    return point, res.confidence_interval.low, res.confidence_interval.high


@dataclass(frozen=True)
class SeedCurves:
    """One configuration's evaluation curves, every seed on the same environment-step grid."""

    label: str
    steps: Array
    success: Array  # [n_seeds, n_grid]
    returns: Array  # [n_seeds, n_grid]
    summaries: list[dict]
    raw: list[tuple[Array, Array]]  # per seed: (env_steps, eval success) of every evaluation


def load_curves(config_dir: Path, label: str | None = None, grid_points: int = 101) -> SeedCurves:
    """Read every ``seed_*`` of a configuration folder and put its evaluations on one grid.

    A seed's value at ``x`` steps is its latest evaluation at or before ``x`` simulated
    environment steps (all batches counted). The grid ends at the smallest final step count
    over the seeds, so every seed covers all of it.
    """
    seed_dirs = sorted(p for p in Path(config_dir).glob("seed_*") if (p / "progress.csv").exists())
    if not seed_dirs:
        raise FileNotFoundError(f"no seed_*/progress.csv under {config_dir}")
    tables = []
    for d in seed_dirs:
        rows = [
            r for r in read_progress(d / "progress.csv") if r.get("eval_success_rate") is not None
        ]
        tables.append(rows)
    end = min(rows[-1]["env_steps"] for rows in tables)
    steps = np.linspace(0.0, end, grid_points)
    success = np.empty((len(tables), grid_points))
    returns = np.empty_like(success)
    raw = []
    for i, rows in enumerate(tables):
        x = np.array([r["env_steps"] for r in rows])
        y = np.array([r["eval_success_rate"] for r in rows])
        idx = np.searchsorted(x, steps, side="right") - 1
        success[i] = y[idx]
        returns[i] = np.array([r["eval_mean_return"] for r in rows])[idx]
        raw.append((x, y))
    summaries = [read_json(d / "summary.json") for d in seed_dirs if (d / "summary.json").exists()]
    return SeedCurves(label or Path(config_dir).name, steps, success, returns, summaries, raw)


def load_metric(
    config_dir: Path, column: str, end: float, grid_points: int = 101
) -> tuple[Array, Array]:
    """One evaluation column of every ``seed_*`` of a configuration on the grid [0, ``end``]
    environment steps (as :func:`load_curves`: a seed's latest evaluation at or before each
    point). Returns the grid and ``[n_seeds, grid_points]`` values."""
    steps = np.linspace(0.0, end, grid_points)
    values = []
    for d in sorted(p for p in Path(config_dir).glob("seed_*") if (p / "progress.csv").exists()):
        rows = [r for r in read_progress(d / "progress.csv") if r.get(column) is not None]
        x = np.array([r["env_steps"] for r in rows])
        idx = np.maximum(np.searchsorted(x, steps, side="right") - 1, 0)
        values.append(np.array([r[column] for r in rows], dtype=np.float64)[idx])
    return steps, np.stack(values)


def steps_to_threshold(curves: SeedCurves, threshold: float) -> Array:
    """Per seed, the environment steps simulated when an evaluation first reached
    ``threshold`` success (NaN where none did), over the seed's whole run."""
    out = np.full(len(curves.raw), np.nan)
    for i, (x, y) in enumerate(curves.raw):
        hit = np.flatnonzero(y >= threshold)
        if hit.size:
            out[i] = x[hit[0]]
    return out


def late_fluctuation(curves: SeedCurves, fraction: float = 0.5) -> Array:
    """Per seed, the standard deviation of its evaluation success rates over the last
    ``fraction`` of its evaluations: how much a run still swings once it has trained."""
    out = np.empty(len(curves.raw))
    for i, (_, y) in enumerate(curves.raw):
        tail = y[int(len(y) * (1.0 - fraction)) :]
        out[i] = float(np.std(tail)) if len(tail) else np.nan
    return out


def proportion_ci(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a proportion (sensible at 0/n and n/n, unlike a bootstrap)."""
    ci = scipy.stats.binomtest(successes, trials).proportion_ci(confidence, method="wilson")
    return float(ci.low), float(ci.high)
