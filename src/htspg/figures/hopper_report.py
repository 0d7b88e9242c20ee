"""What a Sparse Hopper figure adds to the 1-D summary: the four Hopper panels (both
evaluation modes), the tables of the final policies and of the policies at iteration 0 of
:mod:`~htspg.figures.hopper_finals` and,
for ``hopper-snapshots``, the steps survived per episode by each final policy and a frame
strip.

Steps survived are measured on fresh episodes of each seed's final policy (stochastic, as in
every evaluation; the generator is seeded by the seed, so the numbers are reproducible); the
interval is a cluster bootstrap: seeds are resampled, and each resampled seed brings all its
episodes.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from htspg.figures.curves import last_eval_steps, load_metric, seed_folders
from htspg.figures.hopper_finals import finals_table, start_table
from htspg.figures.plots import deterministic_column, plot_metric_curves
from htspg.rollout import draw_noise, rollout
from htspg.runs.files import atomic_write_text, read_progress, read_summary
from htspg.runs.folder import load_run
from htspg.stats import cluster_interval

SNAPSHOT_EPISODES = 20
FINALS_HEADING = "\n## The final policies, both evaluation modes\n\n"
FINALS_NOTE = (
    "\nEach seed's final policy on its fresh evaluation episodes; a seed ever earned a sparse "
    "reward when a recorded training batch or any evaluation (the final one included) had an "
    "episode 2.0 past the start — so this count can exceed the table above's seeds ever "
    "succeeding, which counts evaluations only.\n"
)
START_HEADING = "\n## Iteration 0: each policy before its first update, both evaluation modes\n\n"
START_NOTE = (
    "\nEach seed's first evaluation (its eval_episodes fresh episodes per mode): the "
    "behaviour-cloned warm start where the configuration has one, the initial policy "
    "otherwise.\n"
)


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
        recorded = recorded_columns(folder)
        for metric in metrics:
            steps, values[metric] = load_metric(folder, metric, end)
            det = deterministic_column(metric)
            if det in recorded:
                _, values[det] = load_metric(folder, det, end)
        curves[label] = (steps, values)
        final[label] = {
            metric: cluster_interval([v[-1:] for v in values[metric]]) for metric in metrics
        }
    png = out / f"{name}-metrics.png"
    plot_metric_curves(curves, png, metrics, description.split(":")[0])
    report: dict[str, Any] = {"metrics_png": str(png), "at_common_end": final, "end_steps": end}
    table, report["finals"] = finals_table(folders)
    _append(out / f"{name}.md", FINALS_HEADING + table + FINALS_NOTE)
    table, report["start"] = start_table(folders)
    _append(out / f"{name}.md", START_HEADING + table + START_NOTE)
    if name == "hopper-heavy-tailed":
        report["frames"] = extremes_strip(out, name, folders)
    if name == "hopper-snapshots":
        report.update(snapshot_outputs(out, name, folders))
    return report


def snapshot_outputs(out: Path, name: str, folders: dict[str, Path]) -> dict[str, Any]:
    """``hopper-snapshots``' own outputs: the steps survived per episode by each final policy
    (a table added to ``<name>.md``) and the frame strip ``<name>-frames.png``."""
    from htspg.figures.render import strip_in_subprocess

    report: dict[str, Any] = {
        "survival": {
            label: survival(folder, SNAPSHOT_EPISODES) for label, folder in folders.items()
        }
    }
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
    _append(out / f"{name}.md", table)
    return report


def extreme_seeds(config_dir: Path) -> dict[str, Path]:
    """The best and the worst finished seed of a configuration by its final policy's sparse
    return (ties: steps survived), as ``{"best (seed k)": folder, "worst (seed j)": folder}``."""
    done = [d for d in seed_folders(config_dir) if (d / "summary.json").exists()]
    if not done:
        return {}
    scored = []
    for d in done:
        s = read_summary(d / "summary.json")
        scored.append(((s["final_mean_return"], s["final_episode_length"]), s["seed"], d))
    scored.sort(key=lambda x: x[0])
    (_, worst_seed, worst), (_, best_seed, best) = scored[0], scored[-1]
    return {f"best (seed {best_seed})": best, f"worst (seed {worst_seed})": worst}


def extremes_strip(out: Path, name: str, folders: dict[str, Path]) -> dict[str, Any]:
    """One episode of the best and the worst final policy of each configuration: a frame
    strip ``<name>-frames.png`` and a GIF each under ``<name>-gifs/``; the steps survived. A
    machine without OSMesa gets a note instead (``make render-deps``)."""
    import ctypes.util

    if (
        ctypes.util.find_library("OSMesa") is None
        and os.environ.get("MUJOCO_GL", "osmesa") == "osmesa"
    ):
        return {"skipped": "rendering needs libosmesa6 (make render-deps)"}
    from htspg.figures.render import strip_in_subprocess

    runs = {
        f"{label}, {which}": folder
        for label, config in folders.items()
        for which, folder in extreme_seeds(config).items()
    }
    png, gifs = out / f"{name}-frames.png", out / f"{name}-gifs"
    survived = strip_in_subprocess(png, runs, gif_dir=gifs)
    return {"strip_png": str(png), "gif_dir": str(gifs), "steps_survived": survived}


def _append(md: Path, text: str) -> None:
    """Add ``text`` to the figure's table, written before (figures.run_figure), atomically:
    a full disk leaves the table as it was rather than cut in the middle of a row."""
    atomic_write_text(md, (md.read_text() if md.exists() else "") + text)


def recorded_columns(config_dir: Path) -> set[str]:
    """The progress.csv columns that every seed of a configuration records a value in (each
    table read once)."""
    recorded: set[str] | None = None
    for d in seed_folders(config_dir):
        rows = read_progress(d / "progress.csv")
        here = {c for r in rows for c, v in r.items() if v is not None}
        recorded = here if recorded is None else recorded & here
    return recorded or set()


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
