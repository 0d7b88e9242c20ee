"""Figures as data — which tasks × algorithms × policies × seeds make one — and running them
into run folders, a PNG, a markdown table and ``results.json``. The paper's figures are
defined in :mod:`htspg.experiments.catalog`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from htspg.errors import HtspgError
from htspg.experiments.aggregate import (
    bootstrap_ci,
    late_fluctuation,
    load_curves,
    proportion_ci,
    steps_to_threshold,
)
from htspg.experiments.config import make_config
from htspg.experiments.executors import Executor, InProcessExecutor
from htspg.experiments.grid import Job, split_jobs
from htspg.experiments.store import run_dir, write_json
from htspg.plots import plot_learning_curves, results_table, write_table

ALGO_LABELS = {"htspg": "HT-SPG", "rpg": "RPG", "momentum": "Momentum", "storm-pg": "STORM-PG"}


@dataclass(frozen=True)
class Entry:
    """One curve of a figure: a configuration trained on every seed of the figure."""

    env: str
    algo: str
    policy: str
    overrides: dict[str, Any] = field(default_factory=dict)
    label: str = ""
    panel: str = ""  # the panel the curve goes into; default the task's

    def display(self) -> str:
        """The legend label, e.g. ``HT-SPG (Cauchy)``."""
        return self.label or f"{ALGO_LABELS.get(self.algo, self.algo)} ({self.policy.capitalize()})"


@dataclass(frozen=True)
class Figure:
    """A figure: its entries, default seeds and a one-line description."""

    name: str
    description: str
    entries: tuple[Entry, ...]
    seeds: tuple[int, ...] = tuple(range(10))
    threshold: float = 0.9


def figure_jobs(
    figure: Figure,
    out: Path | str,
    seeds: tuple[int, ...] | None = None,
    seeds_per_job: int | None = None,
) -> list[Job]:
    """The jobs that train every entry of ``figure`` into ``out/runs``, in entry order."""
    seeds = seeds or figure.seeds
    jobs: list[Job] = []
    for entry in figure.entries:
        config = make_config(entry.env, entry.algo, entry.policy, seeds=seeds, **entry.overrides)
        jobs.extend(split_jobs(config, Path(out) / "runs", seeds_per_job))
    return jobs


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


def summarize_figure(figure: Figure, out: Path, seeds: tuple[int, ...]) -> dict[str, Any]:
    """Aggregate the run folders of a figure into its PNG, table and ``results.json``."""
    panels: dict[str, list] = {}
    panel_envs: dict[str, str] = {}
    hopper: dict[str, Path] = {}  # label → configuration folder, for the Hopper panels
    results: dict[str, Any] = {
        "figure": figure.name,
        "description": figure.description,
        "entries": [],
    }
    for entry in figure.entries:
        config = make_config(entry.env, entry.algo, entry.policy, seeds=seeds, **entry.overrides)
        folder = run_dir(
            out / "runs", config.env, config.algo, config.policy, seeds[0], config.tag
        ).parent
        curves = load_curves(folder, entry.display())
        panel = entry.panel or config.env
        panels.setdefault(panel, []).append(curves)
        panel_envs[panel] = config.env
        if config.env == "hopper":
            hopper[entry.display()] = folder
        reach = steps_to_threshold(curves, figure.threshold)
        finals = {
            key: _mean_ci([s[key] for s in curves.summaries])
            for key in curves.summaries[0]
            if key.startswith("final_") and key.endswith(("_rate", "_return"))
        }
        results["entries"].append(
            {
                "env": config.env,
                "panel": panel,
                "label": entry.display(),
                "config": config.to_json(),
                **finals,
                "seeds_reaching_threshold": int(np.isfinite(reach).sum()),
                "steps_to_threshold": [None if np.isnan(x) else float(x) for x in reach],
                "late_fluctuation": _mean_ci(late_fluctuation(curves).tolist()),
                # the fraction of seeds whose final policy mostly succeeds (PMC: mostly
                # reaches the 500 goal) and, where the task has a trap, mostly falls into it
                "seeds_mostly_successful": _seed_fraction(curves.summaries, "final_success_rate"),
                **(
                    {
                        "seeds_mostly_trapped": _seed_fraction(
                            curves.summaries, "final_near_goal_rate"
                        )
                    }
                    if "final_near_goal_rate" in curves.summaries[0]
                    else {}
                ),
                "threshold": figure.threshold,
                "env_steps_per_seed": _mean_ci([s["env_steps"] for s in curves.summaries]),
                "wall_s_max": max(s["wall_s"] for s in curves.summaries),
                "seeds": [
                    {k: v for k, v in summary.items() if k != "theta"}
                    for summary in curves.summaries
                ],
            }
        )
    plot_learning_curves(panels, out / f"{figure.name}.png", envs=panel_envs)
    write_table(
        out / f"{figure.name}.md",
        figure.description,
        results_table(panels, figure.threshold, envs=panel_envs),
        "Final success rate: fresh fixed-length evaluation episodes of the final stochastic "
        "policy; means over seeds with 95% percentile-bootstrap intervals.\n",
    )
    if hopper:
        from htspg.experiments.hopper_report import hopper_outputs

        results["hopper"] = hopper_outputs(figure, out, hopper)
    write_json(out / "results.json", results)
    return results


def _mean_ci(values: list[float]) -> dict[str, Any]:
    point, lo, hi = bootstrap_ci(np.asarray(values, dtype=np.float64))
    return {"mean": float(point), "ci95": [float(lo), float(hi)]}


def _seed_fraction(summaries: list[dict[str, Any]], key: str) -> dict[str, Any]:
    """The fraction of seeds whose ``key`` is at least 0.5, with its Wilson interval."""
    hits = sum(s[key] >= 0.5 for s in summaries)
    return {
        "fraction": hits / len(summaries),
        "seeds": hits,
        "of": len(summaries),
        "ci95": list(proportion_ci(hits, len(summaries))),
    }
