"""Running a figure: its entries trained into run folders through the engine (resuming what
is there), then aggregated into a PNG, a markdown table and ``results.json``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from htspg.engine.executors import Executor, InProcessExecutor
from htspg.engine.grid import Job, split_jobs
from htspg.envs import TASKS
from htspg.errors import HtspgError
from htspg.figures.comparisons import Compared, comparison_tables
from htspg.figures.curves import load_curves
from htspg.figures.figure import Entry, Figure
from htspg.figures.hopper_report import hopper_outputs
from htspg.figures.plots import Panel, plot_learning_curves, results_table, write_table
from htspg.figures.schedule import fits_first
from htspg.figures.seed_curves import SeedCurves
from htspg.runs.config import TrainConfig, make_config
from htspg.runs.files import write_json
from htspg.runs.folder import config_dir, recorded_versions
from htspg.stats import (
    MEAN_INTERVAL_NOTE,
    late_fluctuation,
    mean_interval,
    seed_fraction,
    steps_to_threshold,
)


def figure_jobs(
    figure: Figure,
    out: Path | str,
    seeds: tuple[int, ...] | None = None,
    seeds_per_job: int | None = None,
) -> list[Job]:
    """The jobs that train every entry of ``figure`` into ``out/runs``, in entry order but
    for the first job to need each behaviour-cloning fit, which go first (``fits_first``)."""
    seeds = seeds or figure.seeds
    jobs: list[Job] = []
    for entry in figure.entries:
        config = make_config(entry.env, entry.algo, entry.policy, seeds=seeds, **entry.overrides)
        jobs.extend(split_jobs(config, Path(out) / "runs", seeds_per_job))
    return fits_first(jobs)


def run_figure(
    figure: Figure,
    out: Path | str,
    *,
    seeds: tuple[int, ...] | None = None,
    progress: bool = True,
    executor: Executor | None = None,
    seeds_per_job: int | None = None,
) -> dict[str, Any]:
    """Train every entry (resuming finished or interrupted runs), then plot and tabulate.

    ``executor`` runs the jobs (default: in this process). A job trains ``seeds_per_job``
    seeds together (default: all of them in process, one per job for a parallel executor).
    """
    out = Path(out)
    seeds = seeds or figure.seeds
    executor = executor or InProcessExecutor()
    per_job = seeds_per_job or (None if isinstance(executor, InProcessExecutor) else 1)
    results = executor.run(figure_jobs(figure, out, seeds, per_job), progress=progress)
    failed = [r for r in results if r.status == "failed"]
    if failed:
        raise HtspgError(
            f"{len(failed)} of {len(results)} jobs of figure {figure.name!r} failed; first: "
            f"{failed[0].job.label}: {(failed[0].error or '').strip()}"
        )
    return summarize_figure(figure, out, seeds)


def _entry_results(
    entry: Entry,
    config: TrainConfig,
    panel: str,
    curves: SeedCurves,
    threshold: float,
    trap: str | None,
) -> dict[str, Any]:
    """One entry's part of ``results.json``: its finals with intervals, the seeds reaching
    the threshold, the seed fractions, the budget and every seed's summary."""
    reach = steps_to_threshold(curves.raw, threshold)
    summaries = curves.summaries
    finals = {
        key: mean_interval([s[key] for s in summaries])
        for key in summaries[0]
        if key.startswith("final_") and key.endswith(("_rate", "_return"))
    }
    return {
        "env": config.env,
        "panel": panel,
        "label": entry.display(),
        "config": config.to_json(),
        **finals,
        "seeds_reaching_threshold": int(np.isfinite(reach).sum()),
        "steps_to_threshold": [None if np.isnan(x) else float(x) for x in reach],
        "late_fluctuation": mean_interval(late_fluctuation(curves.raw)),
        # the fraction of seeds whose final policy mostly succeeds (PMC: mostly reaches the
        # 500 goal) and, where the task has a trap, mostly falls into it
        "seeds_mostly_successful": seed_fraction([s["final_success_rate"] for s in summaries]),
        **(
            {"seeds_mostly_trapped": seed_fraction([s[trap] for s in summaries])}
            if trap and trap in summaries[0]
            else {}
        ),
        "threshold": threshold,
        "env_steps_per_seed": mean_interval([s["env_steps"] for s in summaries]),
        "wall_s_max": max(s["wall_s"] for s in summaries),
        "seeds": [{k: v for k, v in summary.items() if k != "theta"} for summary in summaries],
    }


def task_panel(panel: str, env: str, curves: list[SeedCurves]) -> Panel:
    """A panel of ``env``'s curves: titled by the task where the panel is the task's own
    (``panel`` is its name), else by ``panel``; the success axis labelled by the task."""
    title = TASKS[panel].title if panel in TASKS else panel
    return Panel(title, curves, TASKS[env].success_label)


def trap_key(env: str) -> str | None:
    """The summary key of the final rate of ``env``'s trap (PMC: ``final_near_goal_rate``),
    or None when the task declares no trap."""
    event = TASKS[env].trap_event
    return f"final_{event}_rate" if event else None


def summarize_figure(figure: Figure, out: Path, seeds: tuple[int, ...]) -> dict[str, Any]:
    """Aggregate the run folders of a figure into its PNG, table and ``results.json``."""
    panels: dict[str, list[SeedCurves]] = {}
    panel_envs: dict[str, str] = {}
    # per task declaring evaluation metrics (Sparse Hopper): label → configuration folder
    metric_folders: dict[str, dict[str, Path]] = {}
    traps: dict[str, str] = {}  # summary key → table heading, of the tasks' traps
    compared: list[Compared] = []
    config_folders: list[Path] = []
    results: dict[str, Any] = {
        "figure": figure.name,
        "description": figure.description,
        "entries": [],
    }
    for entry in figure.entries:
        config = make_config(entry.env, entry.algo, entry.policy, seeds=seeds, **entry.overrides)
        folder = config_dir(out / "runs", config)
        config_folders.append(folder)
        curves = load_curves(folder, entry.display())
        panel = entry.panel or config.env
        panels.setdefault(panel, []).append(curves)
        key = folder.relative_to(out / "runs").as_posix()
        compared.append(Compared(key, TASKS[panel].title if panel in TASKS else panel, curves))
        panel_envs[panel] = config.env
        task = TASKS[config.env]
        if task.metrics:
            metric_folders.setdefault(config.env, {})[entry.display()] = folder
        trap = trap_key(config.env)
        if trap:
            traps[trap] = f"final {task.trap_label}"
        results["entries"].append(
            _entry_results(entry, config, panel, curves, figure.threshold, trap)
        )
    # which package versions made the figure's seeds (htspg.versions)
    results["versions"] = recorded_versions(config_folders)
    figure_panels = [task_panel(p, panel_envs[p], curves) for p, curves in panels.items()]
    plot_learning_curves(figure_panels, out / f"{figure.name}.png")
    body = results_table(figure_panels, figure.threshold, traps)
    if figure.comparisons:
        text, results["comparisons"] = comparison_tables(
            compared, figure.comparisons, figure.threshold
        )
        body += "\n" + text
    write_table(
        out / f"{figure.name}.md",
        figure.description,
        body,
        "Final success rate: fresh fixed-length evaluation episodes of the final stochastic "
        "policy (the deterministic columns: of its location, the noise set to zero; SB3: "
        f"predict(deterministic=True)); means over seeds with {MEAN_INTERVAL_NOTE}; Wilson "
        "intervals for fractions of seeds.\n",
    )
    for env, folders in metric_folders.items():
        results[env] = hopper_outputs(
            figure.name, figure.description, out, folders, TASKS[env].metrics, figure.reports
        )
    write_json(out / "results.json", results)
    return results
