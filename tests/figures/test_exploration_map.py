"""The exploration map's outputs from per-task results: cells, heatmaps, the best cell, the
aggregate over tasks and its performance profiles."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from htspg.errors import HtspgError
from htspg.figures.exploration_map import (
    aggregate_table,
    best_cells,
    plot_heatmaps,
    plot_profiles,
    read_cells,
    score_matrices,
)

FAMILIES = ("gaussian", "student-t", "cauchy")
BETAS = (0.0, 1.0, 2.0)


def _entry(
    env: str, algo: str, policy: str, label: str, finals: list[float], **params: Any
) -> dict[str, Any]:
    seeds = [
        {"final_success_rate": f, "final_det_success_rate": f / 2, "seed": i}
        for i, f in enumerate(finals)
    ]
    config = {"env": env, "algo": algo, "policy": policy, "algo_params": params}
    return {"config": config, "label": label, "seeds": seeds}


def _results(env: str, level: float) -> dict[str, Any]:
    """A task where success grows with β and the Cauchy is best; SB3's gSDE a competitor."""
    rng = np.random.default_rng(len(env))
    entries = []
    for i, family in enumerate(FAMILIES):
        for beta in BETAS:
            mean = min(1.0, level * (1 + beta) * (1 + i) / 9)
            finals = np.clip(mean + rng.normal(0, 0.05, 10), 0, 1).tolist()
            label = f"SAC ({family}, β={beta:g})"
            entries.append(_entry(env, "sbx-sac", family, label, finals, noise_color=beta))
    entries.append(_entry(env, "sb3-sac", "gaussian", "SAC (SB3, gSDE)", [0.5] * 10, use_sde=True))
    return {"figure": f"exploration-map-{env}", "entries": entries}


def _cells() -> list[Any]:
    return [c for env in ("mcc", "pmc") for c in read_cells(_results(env, 1.0), ["sbx-sac"])]


def test_grid_cells_and_competitors_are_told_apart() -> None:
    cells = _cells()
    grid = [c for c in cells if c.family is not None]
    assert len(grid) == 18 and {c.beta for c in grid} == set(BETAS)
    competitors = [c for c in cells if c.family is None]
    assert [c.label for c in competitors] == ["SAC (SB3, gSDE)"] * 2
    assert all(c.learner == "SAC" for c in cells)
    assert competitors[0].finals["final_det_success_rate"].tolist() == [0.25] * 10


def test_the_best_cell_is_the_highest_mean_per_task_and_learner() -> None:
    best = best_cells(_cells())
    assert set(best) == {"mcc/SAC", "pmc/SAC"}
    assert best["mcc/SAC"].family == "cauchy" and best["mcc/SAC"].beta == 2.0


def test_the_aggregate_takes_the_methods_that_ran_on_every_task(tmp_path: Path) -> None:
    cells = _cells()
    pink = _entry("mcc", "sb3-sac", "gaussian", "SAC (SB3, pink)", [1.0] * 10, pink_noise=True)
    extra = read_cells({"entries": [pink]}, ["sbx-sac"])
    matrices = score_matrices([*cells, *extra], ["mcc", "pmc"])
    assert "SAC: SAC (SB3, pink)" not in matrices  # it ran on one task only
    assert matrices["SAC: SAC (SB3, gSDE)"].shape == (10, 2)
    table = aggregate_table(matrices)
    gsde = table["SAC: SAC (SB3, gSDE)"]
    assert gsde["iqm"]["mean"] == 0.5 and gsde["iqm"]["ci95"] == [0.5, 0.5]
    assert gsde["profile"]["fraction"][0] == 1.0 and gsde["profile"]["fraction"][-1] == 0.0
    plot_profiles(table, tmp_path / "profiles.png", "test")
    assert (tmp_path / "profiles.png").stat().st_size > 10_000
    with pytest.raises(HtspgError, match="different numbers of seeds"):
        gsde = _entry("pmc", "sb3-sac", "gaussian", "SAC (SB3, gSDE)", [0.5] * 3, use_sde=True)
        short = read_cells({"entries": [gsde]}, ["sbx-sac"])
        score_matrices([*cells[:-1], *short], ["mcc", "pmc"])


def test_the_heatmaps_draw_one_row_per_task_and_learner(tmp_path: Path) -> None:
    path = tmp_path / "map.png"
    plot_heatmaps(_cells(), path, {"mcc": "MountainCarContinuous-v0"}, {"cauchy": "Cauchy"})
    assert path.stat().st_size > 20_000
    with pytest.raises(HtspgError, match="no cells"):
        plot_heatmaps([], tmp_path / "empty.png", {}, {})
