"""What a Sparse Hopper figure adds to the 1-D summary: the four Hopper panels and, for
``hopper-snapshots``, the steps survived per episode by each final policy and a frame strip.

Steps survived are measured on fresh episodes of each seed's final policy (stochastic, as in
every evaluation; the generator is seeded by the seed, so the numbers are reproducible); the
interval is a cluster bootstrap: seeds are resampled, and each resampled seed brings all its
episodes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from htspg.envs import make_task
from htspg.experiments.aggregate import load_metric
from htspg.experiments.figures import Figure
from htspg.experiments.store import read_json, read_progress
from htspg.plots import HOPPER_METRICS, plot_metric_curves
from htspg.rollout import draw_noise, rollout

SNAPSHOT_EPISODES = 20
BOOTSTRAP_RESAMPLES = 2000


def hopper_outputs(figure: Figure, out: Path, folders: dict[str, Path]) -> dict[str, Any]:
    """Write ``<figure>-metrics.png`` (and the snapshot outputs); return what they show."""
    end = min(_last_eval_steps(folder) for folder in folders.values())
    curves = {}
    final: dict[str, Any] = {}
    for label, folder in folders.items():
        values = {}
        for metric in HOPPER_METRICS:
            steps, values[metric] = load_metric(folder, metric, end)
        curves[label] = (steps, values)
        final[label] = {
            metric: _cluster_ci([v[-1:] for v in values[metric]]) for metric in HOPPER_METRICS
        }
    png = out / f"{figure.name}-metrics.png"
    plot_metric_curves(curves, png, HOPPER_METRICS, figure.description.split(":")[0])
    report: dict[str, Any] = {"metrics_png": str(png), "at_common_end": final, "end_steps": end}
    if figure.name == "hopper-snapshots":
        report["survival"] = {
            label: survival(folder, SNAPSHOT_EPISODES) for label, folder in folders.items()
        }
        from htspg.render import strip_in_subprocess

        runs = {label: sorted(folder.glob("seed_*"))[0] for label, folder in folders.items()}
        strip_png = out / f"{figure.name}-frames.png"
        report["strip_png"] = str(strip_png)
        report["strip_steps_survived"] = strip_in_subprocess(strip_png, runs)
        lines = [
            f"| {label} | {s['iteration']} | {s['mean']:.1f} [{s['ci95'][0]:.1f}, "
            f"{s['ci95'][1]:.1f}] | {s['seeds']} × {s['episodes_per_seed']} |"
            for label, s in report["survival"].items()
        ]
        table = (
            "\n## Steps survived per episode by the final policies\n\n"
            "| policy | iteration | steps survived, mean [95% CI] | seeds × episodes |\n"
            "|---|---|---|---|\n" + "\n".join(lines) + "\n\n"
            f"Frames: {report['strip_png']}\n"
        )
        with open(out / f"{figure.name}.md", "a") as f:
            f.write(table)
    return report


def survival(config_dir: Path, episodes: int) -> dict[str, Any]:
    """Steps survived per episode by each seed's final policy, over ``episodes`` fresh
    episodes per seed: the mean and its cluster-bootstrap 95% interval."""
    from htspg.render import load_run

    task = make_task("hopper")
    lengths, iterations = [], []
    for folder in sorted(config_dir.glob("seed_*")):
        policy, theta = load_run(folder)
        seed = int(read_json(folder / "config.json")["seed"])
        iterations.append(int(read_json(folder / "summary.json")["iterations"]))
        rng = np.random.default_rng([seed, 7])
        xi = draw_noise(task, policy.family, [rng], episodes, horizon=task.max_episode_steps)
        lengths.append(rollout(task, policy, theta[None], xi).length.astype(np.float64))
    return {
        **_cluster_ci(lengths),
        "iteration": int(min(iterations)),
        "seeds": len(lengths),
        "episodes_per_seed": episodes,
        "per_seed_mean": [float(np.mean(x)) for x in lengths],
    }


def _cluster_ci(groups: list[np.ndarray]) -> dict[str, Any]:
    """The mean over all values and a bootstrap interval resampling whole groups (seeds)."""
    groups = [np.asarray(g, dtype=np.float64) for g in groups]
    pooled = np.concatenate(groups)
    rng = np.random.default_rng(0)
    stats = []
    for _ in range(BOOTSTRAP_RESAMPLES):
        pick = rng.integers(0, len(groups), len(groups))
        stats.append(np.concatenate([groups[i] for i in pick]).mean())
    lo, hi = np.percentile(stats, [2.5, 97.5])
    return {"mean": float(pooled.mean()), "ci95": [float(lo), float(hi)]}


def _last_eval_steps(config_dir: Path) -> float:
    """The smallest, over seeds, of the step count at a seed's last evaluation."""
    ends = []
    for d in sorted(config_dir.glob("seed_*")):
        rows = read_progress(d / "progress.csv")
        rows = [r for r in rows if r.get("eval_mean_return") is not None]
        ends.append(float(rows[-1]["env_steps"]))
    return min(ends)
