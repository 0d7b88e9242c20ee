"""Figures and tables: learning curves with 95% bootstrap bands, markdown result tables.

Below the rest of the figures room: this module knows no task nor run folder. The caller
passes each panel's title and success-axis label (:class:`Panel`), the metrics of
:func:`plot_metric_curves` and the trap columns of :func:`results_table`; the statistics come
from :mod:`htspg.stats`.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from htspg.atomic import atomic_write_bytes, atomic_write_text  # noqa: E402
from htspg.figures.seed_curves import SeedCurves  # noqa: E402
from htspg.stats import bootstrap_ci, steps_to_threshold  # noqa: E402

Array = np.ndarray
#: a learning-curve figure's height: its two rows of panels and the title, plus one
#: :data:`LEGEND_ROW_IN` for each row of the legend below them
PANELS_HEIGHT_IN = 6.4
LEGEND_ROW_IN = 0.2


@dataclass(frozen=True)
class Panel:
    """One column of a learning-curve figure and one block of rows of a results table."""

    title: str
    curves: Sequence[SeedCurves]
    success_label: str = "success rate"


def label_colours(labels: Sequence[str]) -> dict[str, Any]:
    """One colour per distinct label, in order: matplotlib's default cycle ("C0"–"C9") for
    up to ten, or else the 20 colours of "tab20", so that no two configurations of a larger
    figure (``hopper`` has twelve) share one."""
    distinct = list(dict.fromkeys(labels))
    if len(distinct) <= 10:
        return {label: f"C{i}" for i, label in enumerate(distinct)}
    palette = plt.get_cmap("tab20").colors
    return {label: palette[i % len(palette)] for i, label in enumerate(distinct)}


def plot_learning_curves(panels: Sequence[Panel], path: Path, statistic: str = "mean") -> None:
    """One column per panel: success rate (top) and return (bottom) against environment steps.

    Lines are the ``statistic`` ("mean" or "iqm") over seeds, bands its 95% bootstrap interval;
    solid: the stochastic policy's evaluations, dashed (where the runs have them): the
    deterministic policy's, in the same colour. A configuration (label) has one colour in
    every panel, and the legend lists every configuration of the figure.
    """
    n = len(panels)
    width = 4.6 * n
    fig, axes = plt.subplots(
        2, n, figsize=(width, PANELS_HEIGHT_IN), squeeze=False, layout="constrained"
    )
    colours = label_colours([c.label for panel in panels for c in panel.curves])
    dashed = False
    for col, panel in enumerate(panels):
        for curves in panel.curves:
            pairs = ((curves.success, curves.det_success), (curves.returns, curves.det_returns))
            for row, (values, det) in enumerate(pairs):
                _plot_modes(axes[row, col], curves, values, det, statistic, colours[curves.label])
                dashed |= det is not None
        top, bottom = axes[0, col], axes[1, col]
        top.set_title(panel.title)
        top.set_ylabel(panel.success_label)
        top.set_ylim(-0.03, 1.03)
        bottom.set_ylabel("evaluation episode return")
        for ax in (top, bottom):
            ax.set_xlabel("environment steps simulated (all batches)")
            ax.grid(alpha=0.3)
            ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
    # one legend for the figure, below the panels: every configuration once
    legend: dict[str, Any] = {}
    for ax in axes[0]:
        for handle, text in zip(*ax.get_legend_handles_labels(), strict=True):
            legend.setdefault(text, handle)
    handles, labels = list(legend.values()), list(legend)
    ncol = legend_columns(labels, width, most=4)
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=9)
    # the legend's rows add to the height rather than squeeze the panels: `hopper`'s twelve
    # configurations in one column left each axis too short for its label
    fig.set_size_inches(width, PANELS_HEIGHT_IN + LEGEND_ROW_IN * -(-len(labels) // ncol))
    label = "mean" if statistic == "mean" else "interquartile mean"
    modes = "\nsolid: stochastic, dashed: deterministic policy" if dashed else ""
    band = "95% percentile-bootstrap interval (nominal)"
    fig.suptitle(f"{label} over seeds, {band}{modes}", fontsize=11)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def _plot_modes(
    ax: plt.Axes,
    curves: SeedCurves,
    values: Array,
    det: Array | None,
    statistic: str,
    colour: Any,
) -> None:
    """One configuration's curve and band in ``ax``; its deterministic curve dashed, if any."""
    point, lo, hi = bootstrap_ci(values, statistic)
    label = f"{curves.label} (n={len(values)})"
    (line,) = ax.plot(curves.steps, point, label=label, color=colour)
    ax.fill_between(curves.steps, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
    if det is not None:
        point, lo, hi = bootstrap_ci(det, statistic)
        ax.plot(curves.steps, point, color=line.get_color(), ls="--", lw=1.2)
        ax.fill_between(curves.steps, lo, hi, color=line.get_color(), alpha=0.08, lw=0)


def legend_columns(labels: list[str], width_in: float, most: int) -> int:
    """Legend columns that fit ``labels`` (9-point text) into a figure ``width_in`` inches wide.

    A column takes about 5 points per character of its longest label plus 40 points for the
    line sample and padding; at most ``most`` columns, at least one.
    """
    longest = max((len(label) for label in labels), default=1)
    fits = int(width_in * 72 // (5 * longest + 40))
    return max(1, min(most, len(labels), fits))


def deterministic_column(column: str) -> str:
    """The deterministic evaluation's column of an ``eval_*`` column (``eval_det_*``)."""
    return column.replace("eval_", "eval_det_", 1)


def plot_metric_curves(
    curves: dict[str, tuple[Array, dict[str, Array]]],
    path: Path,
    metrics: dict[str, str],
    title: str,
) -> None:
    """One panel per metric against environment steps, one line per configuration.

    ``curves`` maps a label to ``(steps, {column: values[n_seeds, n_grid]})``; lines are the
    mean over seeds, bands its 95% bootstrap interval. Where a configuration also has a
    metric's deterministic column (``eval_det_*``), it is drawn dashed in the same colour.
    """
    n = len(metrics)
    cols = 2 if n > 1 else 1
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(
        rows, cols, figsize=(5.2 * cols, 3.6 * rows), squeeze=False, layout="constrained"
    )
    dashed = False
    colours = label_colours(list(curves))
    for k, (metric, ylabel) in enumerate(metrics.items()):
        ax = axes[k // cols, k % cols]
        for label, (steps, values) in curves.items():
            point, lo, hi = bootstrap_ci(values[metric])
            n_seeds = len(values[metric])
            (line,) = ax.plot(steps, point, label=f"{label} (n={n_seeds})", color=colours[label])
            ax.fill_between(steps, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
            det = values.get(deterministic_column(metric))
            if det is not None:
                point, lo, hi = bootstrap_ci(det)
                ax.plot(steps, point, color=line.get_color(), ls="--", lw=1.2)
                ax.fill_between(steps, lo, hi, color=line.get_color(), alpha=0.08, lw=0)
                dashed = True
        ax.set_ylabel(ylabel)
        ax.set_xlabel("environment steps simulated (all batches)")
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
    for k in range(n, rows * cols):
        axes[k // cols, k % cols].set_visible(False)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    ncol = legend_columns(labels, 5.2 * cols, most=3)
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=9)
    modes = "\nsolid: stochastic, dashed: deterministic policy" if dashed else ""
    fig.suptitle(f"{title}: mean over seeds, 95% percentile-bootstrap interval (nominal){modes}")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def _fmt_ci(point: float, lo: float, hi: float, digits: int = 2) -> str:
    return f"{point:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


#: the deterministic policy's columns of :func:`results_table`, where runs have them:
#: summary key, heading, digits
DETERMINISTIC_COLUMNS = (
    ("final_det_success_rate", "final success rate, deterministic", 2),
    ("final_det_mean_return", "final return, deterministic", 1),
)


def _optional_cell(summaries: Sequence[dict], key: str, digits: int = 2) -> str:
    """A table cell of the mean of ``key`` over seeds with its 95% interval; "–" where a
    seed's summary lacks it."""
    values = [s.get(key) for s in summaries]
    if None in values:
        return "| – "
    return f"| {_fmt_ci(*(float(v) for v in bootstrap_ci(np.array(values))), digits=digits)} "


def results_table(
    panels: Sequence[Panel], threshold: float = 0.9, traps: dict[str, str] | None = None
) -> str:
    """A markdown table: final success and return with 95% CIs, steps to threshold, wall time.

    ``traps`` maps a summary key of a trap's final rate (PMC: ``final_near_goal_rate``) to its
    column heading (``final trapped rate (10 goal)``); a column is added where some curve
    has the key, with "–" in the rows of curves that lack it.
    """
    columns = [
        (key, heading)
        for key, heading in (traps or {}).items()
        if any(key in c.summaries[0] for panel in panels for c in panel.curves)
    ]
    det = [
        (key, heading, digits)
        for key, heading, digits in DETERMINISTIC_COLUMNS
        if any(key in c.summaries[0] for panel in panels for c in panel.curves)
    ]
    lines = [
        "| task | configuration | seeds | final success rate [95% CI] "
        + "".join(f"| {heading} [95% CI] " for _, heading in columns)
        + "| final return [95% CI] "
        + "".join(f"| {heading} [95% CI] " for _, heading, _ in det)
        + f"| seeds reaching {threshold:g} | median steps to "
        f"{threshold:g} | env steps / seed | wall s / run |",
        "|---|---|---|---|" + "---|" * (len(columns) + len(det)) + "---|---|---|---|---|",
    ]
    for panel in panels:
        for c in panel.curves:
            succ = np.array([s["final_success_rate"] for s in c.summaries])
            ret = np.array([s["final_mean_return"] for s in c.summaries])
            trap = "".join(_optional_cell(c.summaries, key) for key, _ in columns)
            dets = "".join(_optional_cell(c.summaries, key, digits) for key, _, digits in det)
            reach = steps_to_threshold(c.raw, threshold)
            reached = np.isfinite(reach)
            median = f"{np.median(reach[reached]):.3g}" if reached.any() else "never"
            steps = np.mean([s["env_steps"] for s in c.summaries])
            wall = max(s["wall_s"] for s in c.summaries)
            lines.append(
                f"| {panel.title} | {c.label} | {len(succ)} "
                f"| {_fmt_ci(*(float(v) for v in bootstrap_ci(succ)))} {trap}"
                f"| {_fmt_ci(*(float(v) for v in bootstrap_ci(ret)), digits=1)} {dets}"
                f"| {reached.sum()}/{len(reach)} | {median} | {steps:.3g} | {wall:.1f} |"
            )
    return "\n".join(lines) + "\n"


def write_table(path: Path, title: str, body: str, notes: str = "") -> None:
    """Write a markdown file with a title, the table and notes, atomically."""
    atomic_write_text(path, f"# {title}\n\n{body}\n{notes}")
