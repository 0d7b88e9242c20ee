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
"""

from htspg.runs.config import TrainConfig, make_config
from htspg.runs.folder import load_run
from htspg.runs.train import train

__all__ = ["TrainConfig", "load_run", "make_config", "train"]
