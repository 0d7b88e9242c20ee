"""Learning curves read from run folders: every seed of a configuration on one step grid.

The statistics over these arrays are in :mod:`htspg.stats`; the figures in :mod:`htspg.plots`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from htspg.experiments.store import read_json, read_progress

Array = NDArray[np.float64]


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


def last_eval_steps(config_dir: Path) -> float:
    """The smallest, over seeds, of the step count at a seed's last evaluation."""
    ends = []
    for d in sorted(Path(config_dir).glob("seed_*")):
        rows = read_progress(d / "progress.csv")
        rows = [r for r in rows if r.get("eval_mean_return") is not None]
        ends.append(float(rows[-1]["env_steps"]))
    return min(ends)
