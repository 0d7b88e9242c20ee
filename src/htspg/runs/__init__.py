"""One run: a configuration trained into its seed folders, and read back.

The library face of htspg::

    from htspg.runs import make_config, train, load_run

    config = make_config("mario", "htspg", "cauchy", seeds=(0, 1))
    result = train(config, "runs")
    run = load_run(result.out / "mario" / "htspg-cauchy" / "seed_0")

:func:`make_config` builds a validated :class:`TrainConfig` (field defaults, the task's, the
figure-tuned values, then what is given); :func:`train` trains its seeds with the trainer its
learner names, one folder a seed; :func:`load_run` reopens a finished seed folder as its task
and trained policy.

The four are imported when first asked for, so that a module of the room (a process-pool
worker's ``htspg.runs.stopping``, say) does not load the trainers and torch with it.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from htspg.runs.config import TrainConfig, make_config
    from htspg.runs.folder import load_run
    from htspg.runs.train import train

#: each name of the face → the module that defines it
FACE = {
    "TrainConfig": "htspg.runs.config",
    "make_config": "htspg.runs.config",
    "load_run": "htspg.runs.folder",
    "train": "htspg.runs.train",
}


def __getattr__(name: str) -> Any:
    if name in FACE:
        return getattr(importlib.import_module(FACE[name]), name)
    raise AttributeError(f"module 'htspg.runs' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *FACE])


__all__ = ["TrainConfig", "load_run", "make_config", "train"]
