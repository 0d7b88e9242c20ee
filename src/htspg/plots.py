"""Figures and tables: learning curves with 95% bootstrap bands, markdown result tables."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from htspg.experiments.aggregate import SeedCurves, bootstrap_ci, steps_to_threshold  # noqa: E402
from htspg.experiments.store import atomic_write_bytes, atomic_write_text  # noqa: E402

TASK_TITLES = {
    "mario": "1D Mario",
    "pmc": "Pathological Mountain Car",
    "pendulum": "Sparse Pendulum",
    "hopper": "Sparse Hopper",
}
SUCCESS_LABELS = {
    "mario": "success rate (coin collected)",
    "pmc": "success rate (far goal, 500)",
    "pendulum": "fraction of steps upright (±2°)",
}


def plot_learning_curves(
    panels: dict[str, list[SeedCurves]], path: Path, statistic: str = "mean"
) -> None:
    """One column per task: success rate (top) and return (bottom) against environment steps.

    Lines are the ``statistic`` ("mean" or "iqm") over seeds, bands its 95% bootstrap interval.
    """
    n = len(panels)
    fig, axes = plt.subplots(2, n, figsize=(4.6 * n, 6.4), squeeze=False, constrained_layout=True)
    for col, (task, curves_list) in enumerate(panels.items()):
        for curves in curves_list:
            for row, values in enumerate((curves.success, curves.returns)):
                ax = axes[row, col]
                point, lo, hi = bootstrap_ci(values, statistic)
                (line,) = ax.plot(curves.steps, point, label=f"{curves.label} (n={len(values)})")
                ax.fill_between(curves.steps, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
        top, bottom = axes[0, col], axes[1, col]
        top.set_title(TASK_TITLES.get(task, task))
        top.set_ylabel(SUCCESS_LABELS.get(task, "success rate"))
        top.set_ylim(-0.03, 1.03)
        bottom.set_ylabel("evaluation episode return")
        for ax in (top, bottom):
            ax.set_xlabel("environment steps simulated (all batches)")
            ax.grid(alpha=0.3)
            ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
        top.legend(fontsize=8, loc="best")
    label = "mean" if statistic == "mean" else "interquartile mean"
    fig.suptitle(f"{label} over seeds, 95% bootstrap interval")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def _fmt_ci(point: float, lo: float, hi: float, digits: int = 2) -> str:
    return f"{point:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def results_table(panels: dict[str, list[SeedCurves]], threshold: float = 0.9) -> str:
    """A markdown table: final success and return with 95% CIs, steps to threshold, wall time."""
    lines = [
        "| task | configuration | seeds | final success rate [95% CI] | final return [95% CI] "
        f"| seeds reaching {threshold:g} | median steps to {threshold:g} "
        "| env steps / seed | wall s / run |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for task, curves_list in panels.items():
        for c in curves_list:
            succ = np.array([s["final_success_rate"] for s in c.summaries])
            ret = np.array([s["final_mean_return"] for s in c.summaries])
            reach = steps_to_threshold(c, threshold)
            reached = np.isfinite(reach)
            median = f"{np.median(reach[reached]):.3g}" if reached.any() else "never"
            steps = np.mean([s["env_steps"] for s in c.summaries])
            wall = max(s["wall_s"] for s in c.summaries)
            lines.append(
                f"| {TASK_TITLES.get(task, task)} | {c.label} | {len(succ)} "
                f"| {_fmt_ci(*(float(v) for v in bootstrap_ci(succ)))} "
                f"| {_fmt_ci(*(float(v) for v in bootstrap_ci(ret)), digits=1)} "
                f"| {reached.sum()}/{len(reach)} | {median} | {steps:.3g} | {wall:.1f} |"
            )
    return "\n".join(lines) + "\n"


def write_table(path: Path, title: str, body: str, notes: str = "") -> None:
    """Write a markdown file with a title, the table and notes, atomically."""
    atomic_write_text(path, f"# {title}\n\n{body}\n{notes}")
