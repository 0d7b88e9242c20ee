"""``train``: the one entry point that trains a config, whichever trainer runs its algorithm.

Trainers are plug-ins behind :class:`~htspg.runs.folder.Trainer`: the native runner
for htspg's algorithms, :mod:`htspg.runs.sb3_trainer` for the Stable-Baselines3 peers. They
share the run-folder module and never import each other.
"""

from __future__ import annotations

from pathlib import Path
from typing import TextIO

from htspg.runs import native, sb3_trainer
from htspg.runs.config import TrainConfig
from htspg.runs.folder import RunResult, Trainer, TrainOptions
from htspg.runs.learners import trainer_name

TRAINERS: dict[str, Trainer] = {"native": native.train, "sb3": sb3_trainer.train_peer}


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
