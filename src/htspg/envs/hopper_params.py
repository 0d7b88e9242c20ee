"""Sparse Hopper's parameters, apart from its two faces (the batched task in ``hopper`` and
the Gymnasium class in ``hopper_env``), so that each face imports them without the other."""

from __future__ import annotations

import math
from dataclasses import dataclass

from htspg.envs.base import float_field

#: the sparse reward pays on every step whose torso x exceeds the initial x by more than this
SPARSE_THRESHOLD = 2.0


@dataclass(frozen=True)
class SparseHopperParams:
    """The parameters of :class:`SparseHopper` (and of its Gymnasium face)."""

    threshold: float = SPARSE_THRESHOLD
    """A step pays 1 when the torso x is more than this past its initial x; finite."""

    def __post_init__(self) -> None:
        threshold = float_field(self, "threshold")
        if not math.isfinite(threshold):
            raise ValueError(f"threshold {threshold} must be finite")


__all__ = ["SPARSE_THRESHOLD", "SparseHopperParams"]
