"""Looking at finished runs: evaluating their policies afresh and plotting their curves."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from htspg.errors import HtspgError
from htspg.experiments.aggregate import load_curves
from htspg.experiments.config import make_config
from htspg.experiments.evaluation import evaluate
from htspg.experiments.runner import build
from htspg.experiments.store import read_json


def seed_dirs(path: Path) -> list[Path]:
    """The seed folders at or under ``path`` (those holding a ``config.json``)."""
    if (path / "config.json").exists():
        return [path]
    found = sorted(p.parent for p in path.rglob("config.json"))
    if not found:
        raise HtspgError(f"no run folders (with config.json) at or under {path}")
    return found


def config_of(folder: Path) -> Any:
    """The :class:`TrainConfig` a seed folder was trained with."""
    raw = read_json(folder / "config.json")
    keys = {
        k: v for k, v in raw.items() if k not in ("seed", "task", "num_params", "htspg_version")
    }
    env, algo, policy = keys.pop("env"), keys.pop("algo"), keys.pop("policy")
    return make_config(env, algo, policy, seeds=(raw["seed"],), **keys)


def final_theta(folder: Path) -> np.ndarray:
    """The parameters a run ended with (from summary.json)."""
    summary = folder / "summary.json"
    if not summary.exists():
        raise HtspgError(f"{folder} has no summary.json: the run has not finished")
    return np.asarray(read_json(summary)["theta"], dtype=np.float64)


def evaluate_run_dir(path: Path, episodes: int, seed: int) -> list[dict[str, Any]]:
    """Evaluate the final policy of every seed folder under ``path`` on fresh episodes."""
    results = []
    for folder in seed_dirs(path):
        comp = build(config_of(folder))
        theta = final_theta(folder)[None]
        ev = evaluate(comp.task, comp.policy, theta, [np.random.default_rng(seed)], episodes)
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
    from htspg.plots import plot_learning_curves

    config_dirs = sorted({folder.parent for folder in seed_dirs(path)})
    panels: dict[str, list] = {}
    for d in config_dirs:
        env = read_json(next(d.glob("seed_*/config.json")))["env"]
        panels.setdefault(env, []).append(load_curves(d, d.name))
    target = out or path / "curves.png"
    plot_learning_curves(panels, target, statistic)
    return target
