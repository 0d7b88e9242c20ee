"""One configuration's learning curves as arrays: what the plots draw and the comparisons
compare, knowing nothing of the run folders they were read from (:mod:`htspg.figures.curves`
reads them)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class SeedCurves:
    """One configuration's evaluation curves, every seed on the same environment-step grid."""

    label: str
    steps: Array
    success: Array  # [n_seeds, n_grid]
    returns: Array  # [n_seeds, n_grid]
    summaries: list[dict]
    raw: list[tuple[Array, Array]]  # per seed: (env_steps, eval success) of every evaluation
    # the deterministic policy's (eval_det_*), where every seed's evaluations have them
    det_success: Array | None = None
    det_returns: Array | None = None
