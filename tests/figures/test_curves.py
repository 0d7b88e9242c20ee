"""Curves read from run folders: every seed on one step grid, a seed's latest evaluation at
or before each point, the grid ending where the shortest seed does."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from htspg.errors import HtspgError
from htspg.figures.curves import last_eval_steps, load_curves, load_metric
from htspg.runs.files import write_json, write_progress

COLUMNS = ["iteration", "env_steps", "eval_success_rate", "eval_mean_return", "eval_length"]


def _seed(folder: Path, evals: list[tuple[float, float]], summary: bool = True) -> None:
    """A seed folder with an evaluation at each (env_steps, success) and a training row (no
    evaluation) between evaluations."""
    rows = []
    for k, (steps, success) in enumerate(evals):
        rows.append(
            {"iteration": 2 * k, "env_steps": steps, "eval_success_rate": success,
             "eval_mean_return": 10 * success, "eval_length": 100.0 + k}
        )  # fmt: skip
        rows.append({"iteration": 2 * k + 1, "env_steps": steps + 5.0})
    write_progress(folder / "progress.csv", rows, COLUMNS)
    if summary:  # of the iteration the table ends at, as the trainers write it
        last = rows[-1]
        write_json(
            folder / "summary.json",
            {
                "final_success_rate": evals[-1][1],
                "iterations": last["iteration"],
                "env_steps": int(last["env_steps"]),
            },
        )


@pytest.fixture
def config_dir(tmp_path: Path) -> Path:
    d = tmp_path / "mario" / "htspg-cauchy"
    _seed(d / "seed_0", [(0.0, 0.0), (50.0, 0.5), (100.0, 1.0)])
    _seed(d / "seed_1", [(0.0, 0.0), (40.0, 0.25), (80.0, 0.75)], summary=False)
    (d / "seed_2").mkdir()  # no progress.csv yet: not a seed of the curves
    return d


def test_load_curves_puts_every_seed_on_one_grid(config_dir: Path) -> None:
    curves = load_curves(config_dir, grid_points=5)
    assert curves.label == "htspg-cauchy"
    np.testing.assert_array_equal(curves.steps, [0.0, 20.0, 40.0, 60.0, 80.0])  # ends at 80
    np.testing.assert_array_equal(curves.success, [[0, 0, 0, 0.5, 0.5], [0, 0, 0.25, 0.25, 0.75]])
    np.testing.assert_array_equal(curves.returns, 10 * curves.success)
    assert [s["final_success_rate"] for s in curves.summaries] == [1.0]  # seed 1 unfinished
    (x0, y0), (x1, y1) = curves.raw  # every evaluation, past the grid's end
    assert x0.tolist() == [0.0, 50.0, 100.0] and y0.tolist() == [0.0, 0.5, 1.0]
    assert x1.tolist() == [0.0, 40.0, 80.0] and y1.tolist() == [0.0, 0.25, 0.75]
    assert load_curves(config_dir, "HT-SPG (Cauchy)").label == "HT-SPG (Cauchy)"
    with pytest.raises(HtspgError, match="no seed_"):
        load_curves(config_dir / "seed_2")


def test_load_metric_and_last_eval_steps(config_dir: Path) -> None:
    (config_dir / "seed_2").rmdir()
    end = last_eval_steps(config_dir)
    assert end == 80.0
    steps, values = load_metric(config_dir, "eval_length", end, grid_points=3)
    np.testing.assert_array_equal(steps, [0.0, 40.0, 80.0])
    np.testing.assert_array_equal(values, [[100.0, 100.0, 101.0], [100.0, 101.0, 102.0]])


def test_a_damaged_seed_is_an_error_or_left_out_when_asked(config_dir: Path) -> None:
    """Strict by default (a figure's seeds are all or nothing); with on_skip the damaged
    seed is left out, its folder and the error's line handed to on_skip."""
    progress = config_dir / "seed_1" / "progress.csv"
    progress.write_bytes(b"\x00\xffgarbage")
    with pytest.raises(HtspgError, match=rf"cannot read {progress}: it is not text"):
        load_curves(config_dir)
    skipped: list[tuple[Path, str]] = []
    curves = load_curves(config_dir, grid_points=3, on_skip=lambda f, why: skipped.append((f, why)))
    assert curves.success.shape == (1, 3) and len(curves.summaries) == 1  # seed 0 alone
    assert [(f.name, why.split(":")[0]) for f, why in skipped] == [
        ("seed_1", f"cannot read {progress}")
    ]


def test_a_summary_that_disagrees_with_its_table_is_left_out(config_dir: Path) -> None:
    """seed_0's summary says a later iteration than its table ends at: not mixed in."""
    summary = config_dir / "seed_0" / "summary.json"
    write_json(summary, {"final_success_rate": 1.0, "iterations": 9, "env_steps": 900})
    with pytest.raises(HtspgError, match="disagree"):
        load_curves(config_dir)
    skipped: list[Path] = []
    curves = load_curves(config_dir, on_skip=lambda f, why: skipped.append(f))
    assert skipped == [config_dir / "seed_0"] and curves.summaries == []
    (config_dir / "seed_1" / "progress.csv").write_text("")
    with pytest.raises(HtspgError, match="no seed under .* can be read"):
        load_curves(config_dir, on_skip=lambda f, why: None)


def test_a_table_without_evaluations_is_an_error(config_dir: Path) -> None:
    write_progress(
        config_dir / "seed_1" / "progress.csv", [{"iteration": 1, "env_steps": 5}], COLUMNS
    )
    with pytest.raises(HtspgError, match="has no row with eval_success_rate"):
        load_curves(config_dir)


def test_deterministic_evaluations_are_put_on_the_grid_where_every_seed_has_them(
    tmp_path: Path,
) -> None:
    columns = ["iteration", "env_steps", "eval_success_rate", "eval_mean_return",
               "eval_det_success_rate", "eval_det_mean_return"]  # fmt: skip
    d = tmp_path / "mcc" / "rpg-cauchy"
    for seed in range(2):
        rows = [
            {"iteration": k, "env_steps": 10.0 * k, "eval_success_rate": 0.1 * k,
             "eval_mean_return": k, "eval_det_success_rate": 0.2 * k,
             "eval_det_mean_return": 2.0 * k}
            for k in range(3)
        ]  # fmt: skip
        write_progress(d / f"seed_{seed}" / "progress.csv", rows, columns)
    curves = load_curves(d, grid_points=3)
    np.testing.assert_allclose(curves.det_success, [[0.0, 0.2, 0.4]] * 2)
    np.testing.assert_allclose(curves.det_returns, [[0.0, 2.0, 4.0]] * 2)
    write_progress(d / "seed_1" / "progress.csv", rows, columns[:4])  # an older seed: none
    assert load_curves(d, grid_points=3).det_success is None
