"""Reports that play a Sparse Hopper figure's final policies again (``Figure.reports``): the
steps survived per episode by each final policy with a frame strip (:func:`snapshot_outputs`),
and the best and the worst seed of each configuration rendered (:func:`frames_of_extremes`).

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

from htspg.figures.curves import seed_folders
from htspg.figures.render import strip_in_subprocess
from htspg.rollout import draw_noise, rollout
from htspg.runs.files import atomic_write_text, read_summary
from htspg.runs.folder import load_run
from htspg.stats import cluster_interval

SNAPSHOT_EPISODES = 20


def snapshot_outputs(out: Path, name: str, folders: dict[str, Path]) -> dict[str, Any]:
    """A report (``hopper-snapshots``'): the steps survived per episode by each final policy
    (a table added to ``<name>.md``) and the frame strip ``<name>-frames.png``."""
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
        "| policy | iteration | steps survived, mean [95% percentile bootstrap over seeds] "
        "| seeds × episodes |\n"
        "|---|---|---|---|\n" + "\n".join(lines) + "\n\n"
        f"Frames: {report['strip_png']}\n"
    )
    append_section(out / f"{name}.md", table)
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


def frames_of_extremes(out: Path, name: str, folders: dict[str, Path]) -> dict[str, Any]:
    """A report (``hopper-heavy-tailed``'s): :func:`extremes_strip`, under ``frames``."""
    return {"frames": extremes_strip(out, name, folders)}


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
    runs = {
        f"{label}, {which}": folder
        for label, config in folders.items()
        for which, folder in extreme_seeds(config).items()
    }
    png, gifs = out / f"{name}-frames.png", out / f"{name}-gifs"
    survived = strip_in_subprocess(png, runs, gif_dir=gifs)
    return {"strip_png": str(png), "gif_dir": str(gifs), "steps_survived": survived}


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


def append_section(md: Path, text: str) -> None:
    """Add ``text`` to the figure's table, written before
    (:func:`~htspg.figures.reproduce.summarize_figure`), atomically: a full disk leaves the
    table as it was rather than cut in the middle of a row."""
    atomic_write_text(md, (md.read_text() if md.exists() else "") + text)
