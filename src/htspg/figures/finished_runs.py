"""Looking at finished runs: evaluating their policies afresh and plotting their curves.

A seed folder that cannot be read (a damaged config.json, summary.json, progress.csv or
checkpoint, or a summary that disagrees with its progress table) is skipped with one warning
line naming the file and the way out, and the others go on: a sweep of hundreds of runs stays
usable because of one bad file. Only when nothing is left is it an error.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from htspg.errors import HtspgError
from htspg.figures.curves import load_curves
from htspg.figures.plots import plot_learning_curves
from htspg.figures.reproduce import task_panel
from htspg.figures.seed_curves import SeedCurves
from htspg.runs.evaluation import MODES
from htspg.runs.folder import load_run, read_config, seed_dirs

Warn = Callable[[str], None]


def warn_stderr(message: str) -> None:
    """Print ``htspg: warning: message`` as one line on stderr."""
    print(f"htspg: warning: {message}", file=sys.stderr)


def evaluate_run_dir(
    path: Path, episodes: int, seed: int, warn: Warn = warn_stderr
) -> list[dict[str, Any]]:
    """Evaluate the final policy of every seed folder under ``path`` on fresh episodes, the
    stochastic policy and the deterministic one (its location; keys ``det_*``), each mode on
    episodes drawn from ``seed`` (the same initial states); a seed folder that cannot be read
    is skipped with a ``warn`` line."""
    results, skipped = [], []
    for folder in seed_dirs(path):
        try:
            run = load_run(folder)
        except HtspgError as exc:
            skipped.append((folder, str(exc)))
            continue
        result: dict[str, Any] = {"run_dir": str(folder)}
        for mode, evaluate in MODES.items():
            rng = [np.random.default_rng(seed)]
            ev = evaluate(run.task, run.policy, run.theta[None], rng, episodes)
            result.update(
                {
                    f"{mode}success_rate": float(ev.success_rate[0]),
                    f"{mode}mean_return": float(ev.mean_return[0]),
                    f"{mode}episode_length": float(ev.episode_length[0]),
                    **{f"{mode}{k}_rate": float(v[0]) for k, v in ev.events.items()},
                }
            )
        results.append(result)
    _report_skipped(path, skipped, bool(results), "evaluate", warn)
    return results


def plot_dir(path: Path, out: Path | None, statistic: str, warn: Warn = warn_stderr) -> Path:
    """Plot every configuration (folder of seed folders) under ``path``, one panel per task;
    a seed folder that cannot be read is left out with a ``warn`` line."""

    skipped: list[tuple[Path, str]] = []
    configs: dict[Path, tuple[str, list[Path]]] = {}
    for folder in seed_dirs(path):
        try:
            env = read_config(folder).env
        except HtspgError as exc:
            skipped.append((folder, str(exc)))
            continue
        if (folder / "progress.csv").exists():  # without one the seed has not started
            configs.setdefault(folder.parent, (env, []))[1].append(folder)
    panels: dict[str, list[SeedCurves]] = {}
    for d, (env, seeds) in sorted(configs.items()):
        try:
            curves = load_curves(
                d, d.name, seeds=seeds, on_skip=lambda f, why: skipped.append((f, why))
            )
        except HtspgError:  # every seed of this configuration was left out (and reported)
            continue
        panels.setdefault(env, []).append(curves)
    if not panels and not skipped:
        raise HtspgError(f"nothing to plot under {path}: no seed folder has a progress.csv yet")
    _report_skipped(path, skipped, bool(panels), "plot", warn)
    target = out or path / "curves.png"
    plot_learning_curves(
        [task_panel(env, env, curves) for env, curves in panels.items()], target, statistic
    )
    return target


def _report_skipped(
    path: Path, skipped: list[tuple[Path, str]], anything_left: bool, what: str, warn: Warn
) -> None:
    """Warn of each skipped seed folder; with nothing left, raise one error instead (just
    the reason when a single seed folder was asked for)."""
    if not anything_left and len(skipped) == 1:
        raise HtspgError(skipped[0][1])
    for folder, reason in skipped:
        warn(f"skipping {folder}: {reason}")
    if not anything_left:
        raise HtspgError(
            f"nothing to {what} under {path}: all {len(skipped)} seed folders were skipped "
            "(see the warnings above)"
        )
