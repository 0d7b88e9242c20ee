"""The final-policy table of a Hopper figure: both modes, and the seeds that ever earned a
sparse reward (first record, Wilson interval)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from htspg.figures.hopper_finals import (
    FINAL_MEASURES,
    configuration_finals,
    configuration_start,
    finals_table,
    start_table,
)
from htspg.runs.files import write_json, write_progress
from htspg.stats import proportion_ci

COLUMNS = ["iteration", "env_steps", "success_rate", "eval_success_rate", "eval_det_success_rate"]


def _seed(
    folder: Path,
    rows: list[tuple[int, float, float | None, float | None]],
    final: float,
    final_success: float = 0.0,
) -> None:
    """A finished seed: progress rows (env steps, training success, eval success both modes)
    and a summary whose every final measure is ``final`` but its success (both modes),
    ``final_success``."""
    folder.mkdir(parents=True)
    table = [
        {"iteration": i, "env_steps": steps, "success_rate": train, "eval_success_rate": ev,
         "eval_det_success_rate": ev}
        for i, (steps, train, ev, _) in enumerate(rows)
    ]  # fmt: skip
    write_progress(folder / "progress.csv", table, COLUMNS)
    summary = {"seed": 0, "env_steps": rows[-1][0], "iterations": len(rows)}
    for key, _, _ in FINAL_MEASURES:
        summary[f"final_{key}"] = final
        summary[f"final_det_{key}"] = final + 1.0
    summary["final_success_rate"] = summary["final_det_success_rate"] = final_success
    write_json(folder / "summary.json", summary)


def test_seeds_that_ever_earned_and_both_modes(tmp_path: Path) -> None:
    """Seed 0 first earns in a training batch at 200 steps, seed 1 in an evaluation at 300,
    seed 2 never: 2/3 with the Wilson interval; each mode's measures are their own."""
    config = tmp_path / "logo-cauchy"
    _seed(
        config / "seed_0",
        [(100, 0.0, 0.0, None), (200, 0.2, None, None), (300, 0.0, 0.0, None)],
        1.0,
    )
    _seed(config / "seed_1", [(100, 0.0, 0.0, None), (300, 0.0, 0.4, None)], 2.0)
    _seed(config / "seed_2", [(100, 0.0, 0.0, None), (300, 0.0, 0.0, None)], 3.0)
    numbers = configuration_finals(config)
    ever = numbers["ever_earned"]
    assert (ever["seeds"], ever["of"]) == (2, 3)
    assert ever["first_steps"] == [200.0, 300.0, None]
    assert ever["ci95"] == pytest.approx(list(proportion_ci(2, 3)))
    assert numbers["stochastic"]["episode_length"]["mean"] == pytest.approx(2.0)
    assert numbers["deterministic"]["episode_length"]["mean"] == pytest.approx(3.0)
    table, by_label = finals_table({"LOGO (Cauchy)": config})
    assert "| LOGO (Cauchy) | stochastic | 3 |" in table
    assert "| LOGO (Cauchy) | deterministic | 3 |" in table
    assert "2/3 [" in table and "| 250 |" in table  # the median of the first steps
    assert by_label["LOGO (Cauchy)"] == numbers


@pytest.mark.parametrize("mode", ["final_success_rate", "final_det_success_rate"])
def test_a_seed_earning_only_in_its_final_evaluation_counts_at_its_end(
    tmp_path: Path, mode: str
) -> None:
    """No training batch or periodic evaluation earned, but the final evaluation in one mode
    did: the seed counts, first at its last environment step (as ever_succeeded counts it)."""
    folder = tmp_path / "logo-student-t" / "seed_0"
    _seed(folder, [(100, 0.0, 0.0, None), (400, 0.0, 0.0, None)], 1.0)
    summary = json.loads((folder / "summary.json").read_text())
    write_json(folder / "summary.json", {**summary, mode: 0.05})
    ever = configuration_finals(folder.parent)["ever_earned"]
    assert (ever["seeds"], ever["first_steps"]) == (1, [400.0])


def test_unfinished_seeds_are_left_out(tmp_path: Path) -> None:
    """A seed without a summary (still running) counts in neither the measures nor the seeds
    that earned."""
    config = tmp_path / "trpo-gaussian"
    _seed(config / "seed_0", [(100, 0.0, 0.0, None)], 1.0)
    running = config / "seed_1"
    running.mkdir(parents=True)
    write_progress(
        running / "progress.csv", [{"iteration": 0, "env_steps": 0, "success_rate": 1.0}], COLUMNS
    )
    numbers = configuration_finals(config)
    assert numbers["seeds"] == 1
    assert numbers["ever_earned"]["of"] == 1 and numbers["ever_earned"]["seeds"] == 0
    assert "never" in finals_table({"TRPO (Gaussian)": config})[0]


def _started(folder: Path, first: dict[str, float | None]) -> None:
    """A finished seed whose first progress row (iteration 0) holds ``first``."""
    folder.mkdir(parents=True)
    columns = ["iteration", "env_steps", *first]
    rows = [{"iteration": 0, "env_steps": 0, **first}, {"iteration": 1, "env_steps": 50}]
    write_progress(folder / "progress.csv", rows, columns)
    write_json(folder / "summary.json", {"seed": 0, "env_steps": 50, "iterations": 1})


def test_iteration_0_is_each_seeds_first_evaluation_in_both_modes(tmp_path: Path) -> None:
    """The start table reads the first progress row of every finished seed: each measure of
    each mode is the mean over seeds of that row's eval_ (stochastic) and eval_det_ columns;
    a seed still running is left out."""
    config = tmp_path / "htspg-cauchy-alg1"
    for seed, value in enumerate((1.0, 3.0)):
        first = {f"eval_{key}": value for key, _, _ in FINAL_MEASURES}
        first |= {f"eval_det_{key}": 10 * value for key, _, _ in FINAL_MEASURES}
        _started(config / f"seed_{seed}", first)
    (config / "seed_2").mkdir()
    numbers = configuration_start(config)
    assert numbers["seeds"] == 2
    for key, _, _ in FINAL_MEASURES:
        assert numbers["stochastic"][key]["mean"] == pytest.approx(2.0)
        assert numbers["deterministic"][key]["mean"] == pytest.approx(20.0)
    table, by_label = start_table({"HT-SPG (Cauchy), Algorithm 1": config})
    assert "| HT-SPG (Cauchy), Algorithm 1 | stochastic | 2 | 2.00 [" in table
    assert "| HT-SPG (Cauchy), Algorithm 1 | deterministic | 2 | 20.00 [" in table
    assert by_label["HT-SPG (Cauchy), Algorithm 1"] == numbers


def test_iteration_0_without_a_deterministic_evaluation_has_one_row(tmp_path: Path) -> None:
    """A run folder from before the deterministic columns: the stochastic row only."""
    config = tmp_path / "htspg-gaussian"
    first: dict[str, float | None] = {f"eval_{key}": 1.0 for key, _, _ in FINAL_MEASURES}
    first |= {f"eval_det_{key}": None for key, _, _ in FINAL_MEASURES}
    _started(config / "seed_0", first)
    table, numbers = start_table({"HT-SPG (Gaussian)": config})
    assert set(numbers["HT-SPG (Gaussian)"]) == {"seeds", "stochastic"}
    assert "| stochastic |" in table and "| deterministic |" not in table
