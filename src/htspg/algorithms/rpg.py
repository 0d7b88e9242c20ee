"""RPG: stochastic gradient ascent with the random-horizon gradient (eq. 10)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from htspg.algorithms.base import Algorithm, Array, IterationStats, Sampler, State, norms
from htspg.params import check_positive


def rpg_update(theta: Array, grad: Array, lr: float) -> Array:
    """θ_{k+1} = θ_k + η ∇̂J(θ_k, ξ_k(θ_k)) (eq. 10)."""
    return theta + lr * grad


@dataclass
class RPG(Algorithm):
    """Random-horizon policy gradient (Zhang et al. 2020) with a constant step size."""

    lr: float = 1e-5
    """step size η of eq. 10 (gradients scale like 1/σ², so η does too)"""

    name: ClassVar[str] = "rpg"

    def __post_init__(self) -> None:
        check_positive("lr", self.lr)

    def initial_state(self, theta0: Array) -> State:
        """Only θ."""
        return {"theta": theta0.copy()}

    def iterate(self, state: State, sampler: Sampler) -> tuple[State, IterationStats]:
        """One batch at θ_k, one step along its gradient."""
        est = sampler.estimate(state["theta"], sampler.draw())
        stats = IterationStats(
            env_steps=est.batch.steps_per_seed(),
            trajectories=np.full(len(est.grad), sampler.batch_size),
            batch=est.batch,
            estimate_norm=norms(est.grad),
            direction_norm=norms(est.grad),
        )
        return {"theta": rpg_update(state["theta"], est.grad, self.lr)}, stats
