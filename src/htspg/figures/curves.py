"""Learning curves read from run folders: every seed of a configuration on one step grid.

The statistics over these arrays are in :mod:`htspg.stats`; the figures in
:mod:`htspg.figures.plots`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from htspg.errors import HtspgError
from htspg.figures.seed_curves import Array, SeedCurves
from htspg.runs.files import read_seed


def seed_folders(config_dir: Path) -> list[Path]:
    """The ``seed_*`` folders of a configuration that have a progress table (a seed folder
    without one has not started)."""
    return sorted(p for p in Path(config_dir).glob("seed_*") if (p / "progress.csv").exists())


def evaluation_rows(
    folder: Path, column: str = "eval_success_rate"
) -> tuple[list[dict], dict | None]:
    """A seed's progress rows that have ``column`` (its evaluations) and its summary (None
    while unfinished), checked as :func:`~htspg.runs.files.read_seed` does; a table
    without an evaluation is an error too."""
    rows, summary = read_seed(folder)
    evaluated = [r for r in rows if r.get(column) is not None]
    if not evaluated:
        raise HtspgError(f"{Path(folder) / 'progress.csv'} has no row with {column}")
    return evaluated, summary


def load_curves(
    config_dir: Path,
    label: str | None = None,
    grid_points: int = 101,
    seeds: Iterable[Path] | None = None,
    on_skip: Callable[[Path, str], None] | None = None,
) -> SeedCurves:
    """Read every ``seed_*`` of a configuration folder and put its evaluations on one grid.

    A seed's value at ``x`` steps is its latest evaluation at or before ``x`` simulated
    environment steps (all batches counted). The grid ends at the smallest final step count
    over the seeds, so every seed covers all of it.

    ``seeds`` are the seed folders to read (default: :func:`seed_folders`). A seed whose files
    cannot be read, or whose summary.json is not of the iteration its progress.csv ends at,
    raises an :class:`~htspg.errors.HtspgError`; with ``on_skip`` it is left out instead and
    ``on_skip`` gets its folder and the error's line (a sweep stays plottable).
    """
    folders = seed_folders(config_dir) if seeds is None else sorted(seeds)
    if not folders:
        raise HtspgError(f"no seed_*/progress.csv under {config_dir}")
    tables, summaries = [], []
    for d in folders:
        try:
            rows, summary = evaluation_rows(d)
        except HtspgError as exc:
            if on_skip is None:
                raise
            on_skip(d, str(exc))
            continue
        tables.append(rows)
        if summary is not None:
            summaries.append(summary)
    if not tables:
        raise HtspgError(f"no seed under {config_dir} can be read")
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
    det = _deterministic_grid(tables, steps)
    return SeedCurves(
        label or Path(config_dir).name,
        steps,
        success,
        returns,
        summaries,
        raw,
        det_success=None if det is None else det[0],
        det_returns=None if det is None else det[1],
    )


def _deterministic_grid(tables: list[list[dict]], steps: Array) -> Array | None:
    """The deterministic policy's success and return of every seed on the grid, shaped
    ``[2, n_seeds, n_grid]``; None unless every evaluation of every seed has them."""
    if not all(r.get("eval_det_success_rate") is not None for rows in tables for r in rows):
        return None
    det = np.empty((2, len(tables), len(steps)))
    for i, rows in enumerate(tables):
        x = np.array([r["env_steps"] for r in rows])
        idx = np.searchsorted(x, steps, side="right") - 1
        for k, column in enumerate(("eval_det_success_rate", "eval_det_mean_return")):
            det[k, i] = np.array([r[column] for r in rows], dtype=np.float64)[idx]
    return det


def load_metric(
    config_dir: Path, column: str, end: float, grid_points: int = 101
) -> tuple[Array, Array]:
    """One evaluation column of every ``seed_*`` of a configuration on the grid [0, ``end``]
    environment steps (as :func:`load_curves`: a seed's latest evaluation at or before each
    point). Returns the grid and ``[n_seeds, grid_points]`` values."""
    steps = np.linspace(0.0, end, grid_points)
    values = []
    for d in seed_folders(config_dir):
        rows, _ = evaluation_rows(d, column)
        x = np.array([r["env_steps"] for r in rows])
        idx = np.maximum(np.searchsorted(x, steps, side="right") - 1, 0)
        values.append(np.array([r[column] for r in rows], dtype=np.float64)[idx])
    return steps, np.stack(values)


def last_eval_steps(config_dir: Path) -> float:
    """The smallest, over seeds, of the step count at a seed's last evaluation."""
    ends = []
    for d in sorted(Path(config_dir).glob("seed_*")):
        rows, _ = evaluation_rows(d, "eval_mean_return")
        ends.append(float(rows[-1]["env_steps"]))
    if not ends:
        raise HtspgError(f"no seed_* folder under {config_dir}")
    return min(ends)
