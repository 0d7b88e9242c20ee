"""``train``: the one entry point that trains a config, whichever trainer runs its algorithm.

Trainers are plug-ins behind :class:`~htspg.experiments.runfolder.Trainer`: the native runner
for htspg's algorithms, :mod:`htspg.experiments.peers` for the Stable-Baselines3 peers. They
share the run-folder module and never import each other.
"""

from __future__ import annotations

from pathlib import Path
from typing import TextIO

from htspg.experiments import peers, runner
from htspg.experiments.config import TrainConfig
from htspg.experiments.learners import trainer_name
from htspg.experiments.runfolder import RunResult, Trainer, TrainOptions

TRAINERS: dict[str, Trainer] = {"native": runner.train, "sb3": peers.train_peer}


def train(
    config: TrainConfig,
    out: Path | str = "runs",
    *,
    restart: bool = False,
    progress: bool = True,
    stream: TextIO | None = None,
) -> RunResult:
    """Train every seed of ``config`` into run folders under ``out``; finished seeds are
    reused, interrupted ones resume (``restart``: start over)."""
    trainer = TRAINERS[trainer_name(config.validate().algo)]
    return trainer(config, Path(out), TrainOptions(restart, progress, stream))


__all__ = ["TRAINERS", "train"]
