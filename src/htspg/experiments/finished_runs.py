"""Looking at finished runs: evaluating their policies afresh and plotting their curves."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from htspg.experiments.curves import SeedCurves, load_curves
from htspg.experiments.evaluation import evaluate
from htspg.experiments.runfolder import load_run, read_config, seed_dirs


def evaluate_run_dir(path: Path, episodes: int, seed: int) -> list[dict[str, Any]]:
    """Evaluate the final policy of every seed folder under ``path`` on fresh episodes."""
    results = []
    for folder in seed_dirs(path):
        run = load_run(folder)
        rng = [np.random.default_rng(seed)]
        ev = evaluate(run.task, run.policy, run.theta[None], rng, episodes)
        results.append(
            {
                "run_dir": str(folder),
                "success_rate": float(ev.success_rate[0]),
                "mean_return": float(ev.mean_return[0]),
                "episode_length": float(ev.episode_length[0]),
                **{f"{k}_rate": float(v[0]) for k, v in ev.events.items()},
            }
        )
    return results


def plot_dir(path: Path, out: Path | None, statistic: str) -> Path:
    """Plot every configuration (folder of seed folders) under ``path``, one panel per task."""
    from htspg.experiments.figures import task_panel
    from htspg.plots import plot_learning_curves

    config_dirs = sorted({folder.parent for folder in seed_dirs(path)})
    panels: dict[str, list[SeedCurves]] = {}
    for d in config_dirs:
        env = read_config(next(iter(sorted(d.glob("seed_*"))))).env
        panels.setdefault(env, []).append(load_curves(d, d.name))
    target = out or path / "curves.png"
    plot_learning_curves(
        [task_panel(env, env, curves) for env, curves in panels.items()], target, statistic
    )
    return target
