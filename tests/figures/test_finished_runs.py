"""Evaluating and plotting finished runs: a seed folder that cannot be read is left out with
one warning and the others go on; with nothing left it is one error."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from htspg.engine.grid import Job
from htspg.errors import HtspgError
from htspg.figures.finished_runs import evaluate_run_dir, plot_dir
from htspg.runs import folder
from htspg.runs.config import make_config
from htspg.runs.files import read_progress, write_progress
from htspg.runs.train import train

TINY = dict(iterations=3, batch_size=2, eval_every=3, eval_episodes=2, final_eval_episodes=2)


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three finished seeds of one configuration."""
    out = tmp_path_factory.mktemp("runs")
    train(make_config("mario", "rpg", "gaussian", seeds=(0, 1, 2), **TINY), out, progress=False)
    return out


@pytest.fixture
def out(tmp_path: Path, finished: Path) -> Path:
    shutil.copytree(finished, tmp_path / "runs")
    return tmp_path / "runs"


def _seed(out: Path, k: int) -> Path:
    return folder.run_dir(out, "mario", "rpg", "gaussian", k)


def test_evaluate_leaves_out_each_damaged_seed_with_a_warning(out: Path) -> None:
    (_seed(out, 0) / "config.json").write_text('{"env": "mario"')
    (_seed(out, 2) / "summary.json").write_bytes(b"\xff\x00")
    warnings: list[str] = []
    results = evaluate_run_dir(out, episodes=2, seed=0, warn=warnings.append)
    assert [r["run_dir"] for r in results] == [str(_seed(out, 1))]
    assert [w.split(": cannot read ")[0] for w in warnings] == [
        f"skipping {_seed(out, 0)}",
        f"skipping {_seed(out, 2)}",
    ]
    assert "config.json: it is not valid JSON" in warnings[0]
    assert "summary.json: it is not text" in warnings[1]


def test_with_nothing_left_it_is_one_error(out: Path) -> None:
    for k in range(3):
        (_seed(out, k) / "summary.json").write_text("")
    warnings: list[str] = []
    with pytest.raises(HtspgError, match=r"nothing to plot under .*: all 3 seed folders"):
        plot_dir(out, out / "c.png", "mean", warn=warnings.append)
    assert len(warnings) == 3
    with pytest.raises(HtspgError) as info:  # one seed folder asked for: just its reason
        evaluate_run_dir(_seed(out, 0), episodes=2, seed=0, warn=warnings.append)
    assert str(info.value).startswith(f"cannot read {_seed(out, 0) / 'summary.json'}: it is empty")
    assert len(warnings) == 3


def test_plot_leaves_out_a_seed_whose_summary_disagrees_with_its_table(out: Path) -> None:
    """A table cut after a whole row reads as a table: its summary, of a later iteration,
    gives it away, and the seed counts as unfinished for the executors too."""
    progress = _seed(out, 1) / "progress.csv"
    with open(progress) as f:
        columns = f.readline().strip().split(",")
    write_progress(progress, read_progress(progress)[:-1], columns)
    warnings: list[str] = []
    plot_dir(out, out / "c.png", "mean", warn=warnings.append)
    (warning,) = warnings
    assert warning.startswith(f"skipping {_seed(out, 1)}: {_seed(out, 1) / 'summary.json'} and ")
    assert "disagree" in warning and (out / "c.png").stat().st_size > 0
    config = make_config("mario", "rpg", "gaussian", seeds=(0, 1, 2), **TINY)
    assert folder.finished_summary(config, _seed(out, 1)) is None
    assert folder.finished_summary(config, _seed(out, 0)) is not None
    assert not Job(config, out).finished()
    assert Job(make_config("mario", "rpg", "gaussian", seeds=(0, 2), **TINY), out).finished()
