"""The numbers of a run, for the tests that stop, kill or starve a run and resume it, and
an interruption to make such a run with."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import pytest

from htspg.runs import native
from htspg.runs.config import TrainConfig
from htspg.runs.train import train


def train_interrupted(
    monkeypatch: pytest.MonkeyPatch, config: TrainConfig, out: Path, call: int = 8
) -> None:
    """Train ``config`` into ``out``, a KeyboardInterrupt raised instead of the ``call``-th
    iteration (Ctrl-C in the middle of a run); the real ``native.build`` is put back after."""
    real_build = native.build

    def interrupting_build(cfg: TrainConfig) -> native.Components:
        comp = real_build(cfg)
        iterate, calls = comp.algorithm.iterate, [0]

        def iterate_until_interrupted(state: Any, sampler: Any) -> Any:
            calls[0] += 1
            if calls[0] == call:
                raise KeyboardInterrupt
            return iterate(state, sampler)

        comp.algorithm.iterate = iterate_until_interrupted  # type: ignore[method-assign]
        return comp

    monkeypatch.setattr(native, "build", interrupting_build)
    with pytest.raises(KeyboardInterrupt):
        train(config, out, progress=False)
    monkeypatch.setattr(native, "build", real_build)


def numbers_of_run(folder: Path) -> tuple[list[list[str]], dict[str, Any]]:
    """progress.csv (as written) and summary.json of a seed folder, wall_s dropped: what a
    stopped-and-resumed run must reproduce exactly."""
    with open(folder / "progress.csv", newline="") as f:
        rows = list(csv.reader(f))
    wall = rows[0].index("wall_s")
    summary = json.loads((folder / "summary.json").read_text())
    summary.pop("wall_s")
    return [r[:wall] + r[wall + 1 :] for r in rows], summary
