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

from htspg.experiments.curves import last_eval_steps, load_metric
from htspg.experiments.runfolder import load_run
from htspg.experiments.store import atomic_write_text, read_summary
from htspg.plots import plot_metric_curves
from htspg.rollout import draw_noise, rollout
from htspg.stats import cluster_interval

SNAPSHOT_EPISODES = 20


def hopper_outputs(
    name: str, description: str, out: Path, folders: dict[str, Path], metrics: dict[str, str]
) -> dict[str, Any]:
    """Write ``<name>-metrics.png``, one panel per evaluation column of ``metrics`` (column →
    axis label), and for ``hopper-snapshots`` the snapshot outputs; return what they show.

    ``name`` and ``description`` are the figure's; ``folders`` maps a label to its
    configuration folder.
    """
    end = min(last_eval_steps(folder) for folder in folders.values())
    curves = {}
    final: dict[str, Any] = {}
    for label, folder in folders.items():
        values = {}
        for metric in metrics:
            steps, values[metric] = load_metric(folder, metric, end)
        curves[label] = (steps, values)
        final[label] = {
            metric: cluster_interval([v[-1:] for v in values[metric]]) for metric in metrics
        }
    png = out / f"{name}-metrics.png"
    plot_metric_curves(curves, png, metrics, description.split(":")[0])
    report: dict[str, Any] = {"metrics_png": str(png), "at_common_end": final, "end_steps": end}
    if name == "hopper-snapshots":
        report["survival"] = {
            label: survival(folder, SNAPSHOT_EPISODES) for label, folder in folders.items()
        }
        from htspg.render import strip_in_subprocess

        runs = {label: sorted(folder.glob("seed_*"))[0] for label, folder in folders.items()}
        strip_png = out / f"{name}-frames.png"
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
        # the table is written before (figures.run_figure): append to it, atomically, so a
        # full disk leaves the table as it was rather than cut in the middle of a row
        md = out / f"{name}.md"
        atomic_write_text(md, (md.read_text() if md.exists() else "") + table)
    return report


def survival(config_dir: Path, episodes: int) -> dict[str, Any]:
    """Steps survived per episode by each seed's final policy, over ``episodes`` fresh
    episodes per seed: the mean and its cluster-bootstrap 95% interval."""
    lengths, iterations = [], []
    for folder in sorted(config_dir.glob("seed_*")):
        run = load_run(folder)
        task, policy = run.task, run.policy
        iterations.append(read_summary(folder / "summary.json")["iterations"])
        rng = np.random.default_rng([run.config.seeds[0], 7])
        xi = draw_noise(task, policy.family, [rng], episodes, horizon=task.max_episode_steps)
        lengths.append(rollout(task, policy, run.theta[None], xi).length.astype(np.float64))
    return {
        **cluster_interval(lengths),
        "iteration": int(min(iterations)),
        "seeds": len(lengths),
        "episodes_per_seed": episodes,
        "per_seed_mean": [float(np.mean(x)) for x in lengths],
    }
