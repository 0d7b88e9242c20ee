"""Plain momentum on the random-horizon gradient (eq. 11–12), an ablation of HT-SPG."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from htspg.algorithms.base import Algorithm, Array, IterationStats, Sampler, State, norms
from htspg.params import check_interval, check_positive


def momentum_direction(g_prev: Array, grad: Array, beta: float) -> Array:
    """g_k = (1 - β) g_{k-1} + β ∇̂J(θ_k, ξ_k(θ_k)) (eq. 11)."""
    return (1.0 - beta) * g_prev + beta * grad


@dataclass
class Momentum(Algorithm):
    """Exponential averaging of the gradient estimates, started at g = 0."""

    lr: float = 1e-5
    """step size η of eq. 12"""
    beta: float = 0.2
    """momentum parameter β ∈ (0, 1] of eq. 11, the weight of the fresh estimate"""

    name: ClassVar[str] = "momentum"

    def __post_init__(self) -> None:
        check_positive("lr", self.lr)
        check_interval("beta", self.beta, 0.0, 1.0, "(]")

    def initial_state(self, theta0: Array) -> State:
        """θ0 and g = 0."""
        return {"theta": theta0.copy(), "momentum": np.zeros_like(theta0)}

    def iterate(self, state: State, sampler: Sampler) -> tuple[State, IterationStats]:
        """One batch at θ_k; θ_{k+1} = θ_k + η g_k (eq. 12)."""
        est = sampler.estimate(state["theta"], sampler.draw())
        g = momentum_direction(state["momentum"], est.grad, self.beta)
        stats = IterationStats(
            env_steps=est.batch.steps_per_seed(),
            trajectories=np.full(len(g), sampler.batch_size),
            batch=est.batch,
            estimate_norm=norms(est.grad),
            direction_norm=norms(g),
        )
        return {"theta": state["theta"] + self.lr * g, "momentum": g}, stats
