"""What a Sparse Hopper figure adds to the 1-D summary: the four Hopper panels (both
evaluation modes), the tables of the final policies and of the policies at iteration 0 of
:mod:`~htspg.figures.hopper_finals`, and the reports a figure asks for (``Figure.reports``,
those of :mod:`~htspg.figures.replays`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from htspg.figures.curves import last_eval_steps, load_metric, seed_folders
from htspg.figures.figure import Report
from htspg.figures.hopper_finals import finals_table, start_table
from htspg.figures.plots import deterministic_column, plot_metric_curves
from htspg.figures.replays import append_section
from htspg.runs.files import read_progress
from htspg.stats import cluster_interval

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
    name: str,
    description: str,
    out: Path,
    folders: dict[str, Path],
    metrics: dict[str, str],
    reports: tuple[Report, ...] = (),
) -> dict[str, Any]:
    """Write ``<name>-metrics.png``, one panel per evaluation column of ``metrics`` (column →
    axis label), the tables of the final and the initial policies, and each of ``reports``;
    return what they show.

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
    append_section(out / f"{name}.md", FINALS_HEADING + table + FINALS_NOTE)
    table, report["start"] = start_table(folders)
    append_section(out / f"{name}.md", START_HEADING + table + START_NOTE)
    for extra in reports:
        report.update(extra(out, name, folders))
    return report


def recorded_columns(config_dir: Path) -> set[str]:
    """The progress.csv columns that every seed of a configuration records a value in (each
    table read once)."""
    recorded: set[str] | None = None
    for d in seed_folders(config_dir):
        rows = read_progress(d / "progress.csv")
        here = {c for r in rows for c, v in r.items() if v is not None}
        recorded = here if recorded is None else recorded & here
    return recorded or set()
