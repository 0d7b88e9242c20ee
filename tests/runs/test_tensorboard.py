"""``htspg train --tensorboard DIR``: progress.csv's scalars as TensorBoard events, per seed.

The events are read back with TensorBoard's own ``EventAccumulator`` and compared with
progress.csv cell by cell (as float32, what TensorBoard keeps); the run's results must be the
same with and without the flag; a resumed, extended or restarted run must leave exactly one
point per iteration.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from run_numbers import train_interrupted

from htspg.cli import main
from htspg.errors import HtspgError
from htspg.runs.config import TrainConfig, make_config
from htspg.runs.files import load_checkpoint
from htspg.runs.tensorboard import read_scalars, scalar_tag
from htspg.runs.train import train


@pytest.fixture
def tensorboard() -> Any:
    """TensorBoard's event reader (the test is skipped without ``htspg[tensorboard]``)."""
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    return EventAccumulator


def _config(tb: Path | str = "", **overrides: Any) -> TrainConfig:
    values: dict[str, Any] = {
        "iterations": 12,
        "batch_size": 4,
        "eval_every": 4,
        "eval_episodes": 2,
        "final_eval_episodes": 5,
        "sigma": 0.05,
        "lr": 1e-4,
        "seeds": (0, 1),
        "tensorboard": str(tb),
    }
    values.update(overrides)
    return make_config("mario", "htspg", "cauchy", **values)


def _rows(folder: Path) -> list[dict[str, str]]:
    with open(folder / "progress.csv", newline="") as f:
        return list(csv.DictReader(f))


def _numbers(folder: Path) -> tuple[list[dict[str, str]], dict[str, Any]]:
    """progress.csv (exact strings) and summary.json, wall time left out."""
    rows = [{k: v for k, v in r.items() if k != "wall_s"} for r in _rows(folder)]
    summary = json.loads((folder / "summary.json").read_text())
    summary.pop("wall_s")
    return rows, summary


def _events(accumulator: Any, folder: Path) -> dict[str, list[tuple[int, float]]]:
    acc = accumulator(str(folder), size_guidance={"scalars": 0})
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def assert_events_match_progress(accumulator: Any, events: Path, run: Path) -> None:
    """Every filled cell of progress.csv is one point of its tag at step env_steps (float32;
    wall_s: the step only), and there is nothing else: no second point for any iteration."""
    rows = _rows(run)
    expected: dict[str, list[tuple[int, float]]] = {}
    for row in rows:
        for column, cell in row.items():
            if column != "env_steps" and cell != "":
                point = (int(row["env_steps"]), float(np.float32(float(cell))))
                expected.setdefault(scalar_tag(column), []).append(point)
    got = _events(accumulator, events)
    assert sorted(got) == sorted(expected)
    for tag, points in expected.items():
        if tag == "train/wall_s":  # an iteration re-computed after a resume took its own time
            assert [s for s, _ in got[tag]] == [s for s, _ in points]
        else:
            assert got[tag] == points, tag
    assert read_scalars(events) == got  # the module's own reader agrees
    assert "train/wall_s" in got and "eval/success_rate" in got and "train/env_steps" not in got


def test_events_hold_the_progress_rows_and_change_no_result(
    tmp_path: Path, tensorboard: Any
) -> None:
    """One event folder per seed, named like the run folder; its points are progress.csv's;
    the run's numbers are those of the same run without the flag."""
    tb = tmp_path / "tb"
    train(_config(tb, tag="v1"), tmp_path / "with", progress=False)
    train(_config(tag="v1"), tmp_path / "without", progress=False)
    for seed in (0, 1):
        events = tb / "mario" / "htspg-cauchy-v1" / f"seed_{seed}"
        run = tmp_path / "with" / "mario" / "htspg-cauchy-v1" / f"seed_{seed}"
        assert_events_match_progress(tensorboard, events, run)
        assert _numbers(run) == _numbers(tmp_path / "without" / run.relative_to(tmp_path / "with"))
    assert sorted(p.name for p in (tb / "mario").iterdir()) == ["htspg-cauchy-v1"]


def test_a_resumed_run_writes_no_point_twice(
    tmp_path: Path, tensorboard: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Interrupted after iteration 7 (checkpoint at 6, events up to 7), then resumed: the
    iterations 7 re-computes are not written again; then extended to 16 iterations."""
    tb, out = tmp_path / "tb", tmp_path / "runs"
    config = _config(tb, checkpoint_every=3)
    train_interrupted(monkeypatch, config, out)
    run0 = out / "mario" / "htspg-cauchy" / "seed_0"
    assert load_checkpoint(run0 / "checkpoint.npz")[1]["iteration"] == 6
    written = _events(tensorboard, tb / "mario" / "htspg-cauchy" / "seed_0")
    assert [it for _, it in written["train/iteration"]] == list(range(8))  # 0..7
    train(config, out, progress=False)
    train(_config(tb, checkpoint_every=3, iterations=16), out, progress=False)
    train(_config(checkpoint_every=3, iterations=16), tmp_path / "plain", progress=False)
    for seed in (0, 1):
        run = out / "mario" / "htspg-cauchy" / f"seed_{seed}"
        events = tb / "mario" / "htspg-cauchy" / f"seed_{seed}"
        assert_events_match_progress(tensorboard, events, run)
        assert len(_rows(run)) == 17
        assert _numbers(run) == _numbers(tmp_path / "plain" / run.relative_to(out))


def test_a_resume_in_the_same_second_sorts_after_the_first_file(
    tmp_path: Path, tensorboard: Any
) -> None:
    """Event files are read in name order and a name ends in a counter that is not padded:
    with the counter at 9 (or 99), a resume within the same second would name its file "…10"
    (or "…100") and be read first — what running tests/test_sb3.py before this file did.
    The second file opens in a later second, so the points stay in step order."""
    from tensorboard.summary.writer import event_file_writer

    tb, out = tmp_path / "tb", tmp_path / "runs"
    while str(event_file_writer._global_uid.get() + 1).strip("9"):
        pass  # the next file takes 9 (or 99, ...), the one after 10 (or 100, ...)
    train(_config(tb, seeds=(0,), iterations=4), out, progress=False)
    train(_config(tb, seeds=(0,), iterations=8), out, progress=False)
    events = tb / "mario" / "htspg-cauchy" / "seed_0"
    counters = [p.name.rsplit(".", 1)[1] for p in sorted(events.glob("events.out.tfevents.*"))]
    assert len(counters) == 2 and not counters[0].strip("9") and counters[1].startswith("10")
    steps = [step for step, _ in read_scalars(events)["train/iteration"]]
    assert steps == sorted(steps) and len(steps) == 9
    assert_events_match_progress(tensorboard, events, out / "mario" / "htspg-cauchy" / "seed_0")


def test_restart_and_a_late_flag(tmp_path: Path, tensorboard: Any) -> None:
    """A run trained without the flag gets its events when run again with it (its rows are
    written from the folder); --restart replaces the old events; another run folder writing
    to the same event folder replaces them too."""
    tb, out = tmp_path / "tb", tmp_path / "runs"
    train(_config(seeds=(0,)), out, progress=False)
    events = tb / "mario" / "htspg-cauchy" / "seed_0"
    run = out / "mario" / "htspg-cauchy" / "seed_0"
    train(_config(tb, seeds=(0,)), out, progress=False)  # finished: reused, events written
    assert_events_match_progress(tensorboard, events, run)
    train(_config(tb, seeds=(0,)), out, progress=False)  # again: nothing new
    assert_events_match_progress(tensorboard, events, run)
    train(_config(tb, seeds=(0,), iterations=8), out, restart=True, progress=False)
    assert_events_match_progress(tensorboard, events, run)
    assert len(_rows(run)) == 9
    other = tmp_path / "other"
    train(_config(tb, seeds=(0,), iterations=5), other, progress=False)
    assert_events_match_progress(tensorboard, events, other / run.relative_to(out))


def test_without_tensorboard_the_flag_names_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without TensorBoard installed, one HtspgError naming the extra, before any training."""
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # import fails
    with pytest.raises(HtspgError, match=r'pip install "htspg\[tensorboard\]"'):
        train(_config(tmp_path / "tb"), tmp_path / "runs", progress=False)
    assert not (tmp_path / "runs" / "mario" / "htspg-cauchy" / "seed_0" / "progress.csv").exists()
    assert not (tmp_path / "tb").exists()
    train(_config(), tmp_path / "runs", progress=False)  # without the flag: trains


def test_the_field_is_bookkeeping(tmp_path: Path) -> None:
    """Not in the checkpoint fingerprint, but in config.json; refused for SB3 peers."""
    assert "tensorboard" not in _config("somewhere").fingerprint()
    assert _config("somewhere").fingerprint() == _config().fingerprint()
    assert _config("somewhere").to_json()["tensorboard"] == "somewhere"
    with pytest.raises(HtspgError, match="Stable-Baselines3 peer"):
        make_config("mario", "sb3-ppo", "gaussian", tensorboard="tb", max_env_steps=1000)


def test_cli_flag(tmp_path: Path, tensorboard: Any, capsys: pytest.CaptureFixture[str]) -> None:
    """``htspg train --tensorboard DIR`` writes the events."""
    args = ["train", "--env", "mario", "--iterations", "3", "--batch-size", "2"]
    args += ["--eval-episodes", "2", "--final-eval-episodes", "2", "--out", str(tmp_path / "r")]
    assert main([*args, "--tensorboard", str(tmp_path / "tb")]) == 0
    assert "--tensorboard TENSORBOARD" in _help(capsys)
    seed_0 = Path("mario", "htspg-cauchy", "seed_0")
    assert_events_match_progress(tensorboard, tmp_path / "tb" / seed_0, tmp_path / "r" / seed_0)


def _help(capsys: pytest.CaptureFixture[str]) -> str:
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    return capsys.readouterr().out


def test_an_unwritable_event_folder_is_one_error(tmp_path: Path, tensorboard: Any) -> None:
    """An event folder that cannot be made is an HtspgError naming it, before training."""
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(HtspgError, match="cannot write TensorBoard events to .*file/mario"):
        train(_config(blocker), tmp_path / "runs", progress=False)
    assert not (tmp_path / "runs" / "mario" / "htspg-cauchy" / "seed_0" / "progress.csv").exists()
