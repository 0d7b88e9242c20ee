"""The exploration map's own outputs, read from the ``results.json`` of its per-task figures:
per task and learner, the final success of every family × colour β cell as a heatmap in both
evaluation modes (the competitors beside it), the best cell per task, and an aggregate over
tasks in rliable's manner (:mod:`htspg.aggregate`: the IQM of every run's score with a
stratified-bootstrap interval, and performance profiles).

A *method* is one row of a figure without its task: the same learner, family, β and
exploration option on every task, named by its legend label. Its score on a task is a
seed's final success rate — already a number in [0, 1] on every task of the map (a fraction
of episodes or of steps, as the task defines it), so the min-max normalization maps 0 to 0
and 1 to 1.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from htspg.aggregate import aggregate_interval, min_max_normalize, performance_profile  # noqa: E402
from htspg.atomic import atomic_write_bytes  # noqa: E402
from htspg.errors import HtspgError  # noqa: E402
from htspg.stats import mean_interval  # noqa: E402

#: the evaluation modes of a run's final policy: summary key → its name in the outputs
MODES = {"final_success_rate": "stochastic", "final_det_success_rate": "deterministic"}
#: the thresholds of the performance profiles
PROFILE_TAUS = tuple(np.linspace(0.0, 1.0, 21))


@dataclass(frozen=True)
class Cell:
    """One entry of a per-task map figure: a grid cell (``family`` and ``beta`` set) or a
    competitor (both None), with every seed's final success in each mode."""

    task: str
    learner: str
    label: str
    family: str | None
    beta: float | None
    finals: Mapping[str, np.ndarray]

    def interval(self, mode: str) -> dict[str, Any]:
        """The mean over seeds of ``mode``'s final success, with its interval."""
        return mean_interval(self.finals[mode])


def learner_name(algo: str) -> str:
    """``SAC`` or ``PPO`` (of any library) — the map's panels are per learner."""
    return algo.rsplit("-", 1)[-1].upper()


def read_cells(results: Mapping[str, Any], grid_algos: Sequence[str]) -> list[Cell]:
    """The cells of one per-task figure's ``results.json``: an entry whose learner is among
    ``grid_algos`` and that uses no exploration option of a competitor is a grid cell."""
    cells = []
    for entry in results["entries"]:
        config = entry["config"]
        params = config.get("algo_params", {})
        competitor = params.get("use_sde") or params.get("pink_noise") or params.get("zoo")
        in_grid = config["algo"] in grid_algos and not competitor
        finals = {
            mode: np.array([seed[mode] for seed in entry["seeds"]], dtype=np.float64)
            for mode in MODES
        }
        cells.append(
            Cell(
                task=config["env"],
                learner=learner_name(config["algo"]),
                label=entry["label"],
                family=config["policy"] if in_grid else None,
                beta=float(params.get("noise_color", 0.0)) if in_grid else None,
                finals=finals,
            )
        )
    return cells


def _grid(cells: Sequence[Cell]) -> tuple[list[str], list[float]]:
    families = list(dict.fromkeys(c.family for c in cells if c.family is not None))
    betas = sorted({c.beta for c in cells if c.beta is not None})
    return families, betas


def plot_heatmaps(
    cells: Sequence[Cell], path: Path, titles: Mapping[str, str], family_labels: Mapping[str, str]
) -> None:
    """One row per (task, learner), one column per evaluation mode: the grid's mean final
    success over seeds (family × β) with its 95% interval in each square, and the
    competitors' as text beside the row."""
    rows = list(dict.fromkeys((c.task, c.learner) for c in cells))
    if not rows:
        raise HtspgError(f"no cells to draw into {path}")
    columns = len(MODES) + 1  # the last column lists the competitors of the row
    fig, axes = plt.subplots(
        len(rows),
        columns,
        figsize=(4.4 * len(MODES) + 3.4, 3.3 * len(rows)),
        squeeze=False,
        gridspec_kw={"width_ratios": [1.0] * len(MODES) + [0.75]},
        layout="constrained",
    )
    image = None
    for r, (task, learner) in enumerate(rows):
        here = [c for c in cells if c.task == task and c.learner == learner]
        families, betas = _grid(here)
        by_cell = {(c.family, c.beta): c for c in here if c.family is not None}
        for m, mode in enumerate(MODES):
            ax = axes[r][m]
            values = np.full((len(families), len(betas)), np.nan)
            for i, family in enumerate(families):
                for j, beta in enumerate(betas):
                    cell = by_cell.get((family, beta))
                    if cell is None:
                        continue
                    stats = cell.interval(mode)
                    values[i, j] = stats["mean"]
                    low, high = stats["ci95"]
                    colour = "white" if stats["mean"] < 0.6 else "black"
                    ax.text(j, i, f"{stats['mean']:.2f}\n[{low:.2f}, {high:.2f}]",
                            ha="center", va="center", fontsize=8, color=colour)  # fmt: skip
            image = ax.imshow(values, vmin=0.0, vmax=1.0, cmap="viridis", aspect="auto")
            ax.set_xticks(range(len(betas)), [f"β = {b:g}" for b in betas])
            ax.set_yticks(range(len(families)), [family_labels.get(f, f) for f in families])
            ax.set_title(f"{titles.get(task, task)}: {learner}, {MODES[mode]}", fontsize=9)
        side = axes[r][-1]
        side.axis("off")
        lines = [f"{learner}: the competitors (stochastic; deterministic)"]
        for c in (c for c in here if c.family is None):
            sto, det = (c.interval(mode) for mode in MODES)
            lines.append(f"{c.label}:")
            lines.append(
                f"  {sto['mean']:.2f} [{sto['ci95'][0]:.2f}, {sto['ci95'][1]:.2f}]; "
                f"{det['mean']:.2f} [{det['ci95'][0]:.2f}, {det['ci95'][1]:.2f}]"
            )
        if len(lines) == 1:
            lines.append("(none)")
        side.text(0.0, 0.5, "\n".join(lines), fontsize=7, va="center", transform=side.transAxes)
    if image is not None:
        fig.colorbar(image, ax=axes[:, : len(MODES)], shrink=0.6, label="final success (mean)")
    fig.suptitle("Exploration map: final success by family × colour β (95% percentile-bootstrap "
                 "intervals over seeds)", fontsize=10)  # fmt: skip
    _save(fig, path)


def best_cells(cells: Sequence[Cell], mode: str = "final_success_rate") -> dict[str, Cell]:
    """Per ``task/learner``, the cell or competitor with the highest mean final success in
    ``mode`` (the first in figure order on a tie)."""
    best: dict[str, Cell] = {}
    for cell in cells:
        key = f"{cell.task}/{cell.learner}"
        if key not in best or cell.finals[mode].mean() > best[key].finals[mode].mean():
            best[key] = cell
    return best


def score_matrices(
    cells: Sequence[Cell], tasks: Sequence[str], mode: str = "final_success_rate"
) -> dict[str, np.ndarray]:
    """Per method that ran on every task of ``tasks``: its ``[seeds, tasks]`` matrix of
    min-max normalized final success (``mode``), seeds in the same order on every task."""
    by_method: dict[str, dict[str, np.ndarray]] = {}
    for cell in cells:
        by_method.setdefault(f"{cell.learner}: {cell.label}", {})[cell.task] = cell.finals[mode]
    matrices = {}
    for method, runs in by_method.items():
        if not all(t in runs for t in tasks):
            continue
        counts = {len(runs[t]) for t in tasks}
        if len(counts) != 1:
            raise HtspgError(f"{method} has different numbers of seeds across {list(tasks)}")
        scores = np.column_stack([runs[t] for t in tasks])
        matrices[method] = min_max_normalize(scores, low=0.0, high=1.0)
    return matrices


def aggregate_table(matrices: Mapping[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    """Per method: the IQM over all its runs of all tasks with its stratified-bootstrap
    interval, and its performance profile."""
    return {
        method: {
            "iqm": aggregate_interval(scores),
            "profile": performance_profile(scores, PROFILE_TAUS),
        }
        for method, scores in matrices.items()
    }


def plot_profiles(aggregates: Mapping[str, dict[str, Any]], path: Path, title: str) -> None:
    """The performance profiles of :func:`aggregate_table` (fraction of runs with a score
    above τ, and its interval as a band), one line per method."""
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for i, (method, agg) in enumerate(aggregates.items()):
        profile = agg["profile"]
        colour = plt.get_cmap("tab20").colors[i % 20]
        ax.plot(profile["tau"], profile["fraction"], label=method, color=colour)
        ax.fill_between(profile["tau"], profile["low"], profile["high"], color=colour, alpha=0.15)
    ax.set_xlabel("normalized score τ (final success)")
    ax.set_ylabel("fraction of runs with score > τ")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=6, ncol=2, loc="upper right")
    _save(fig, path)


def _save(fig: Any, path: Path) -> None:
    import io

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())


__all__ = [
    "MODES",
    "Cell",
    "aggregate_table",
    "best_cells",
    "plot_heatmaps",
    "plot_profiles",
    "read_cells",
    "score_matrices",
]
