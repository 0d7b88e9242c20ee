"""STORM-PG (Yuan, Lian, Liu, Zhou 2020): recursive momentum with importance-weighted reuse."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from htspg.algorithms.base import (
    Algorithm,
    Array,
    IterationStats,
    Sampler,
    State,
    check_finite,
    norms,
)
from htspg.estimators import gpomdp_gradient, importance_weights, off_policy_gpomdp_gradient
from htspg.params import check_integer, check_interval, check_nonnegative, check_positive


def storm_direction(g_prev: Array, grad_now: Array, grad_prev_is: Array, alpha: float) -> Array:
    """g_{k+1} = mean d(θ_{k+1}) + (1 − α)(g_k − mean w·d(θ_k)) (STORM-PG, Algorithm 1).

    ``grad_now`` is the GPOMDP mean at θ_{k+1}; ``grad_prev_is`` is the importance-weighted
    GPOMDP mean at θ_k over the same trajectories. α = 1 is plain SGD, α = 0 SARAH.
    """
    return grad_now + (1.0 - alpha) * (g_prev - grad_prev_is)


def default_horizon(gamma: float) -> int:
    """round(E[T]) for T ~ Geom(1 − γ^½) on {0, 1, …}: the fixed horizon matching eq. 9's."""
    root = np.sqrt(gamma)
    return max(1, round(root / (1.0 - root)))


@dataclass
class StormPG(Algorithm):
    """STORM-PG with fixed-horizon GPOMDP estimates (constant baseline 0).

    The first iteration samples S0 trajectories at θ0 and sets g0 to their mean estimate;
    every later iteration samples B trajectories at θ_k and reuses them at θ_{k−1} through
    per-step importance weights w_h = Π_{t≤h} π_{θ_{k−1}}(a_t|s_t) / π_{θ_k}(a_t|s_t). The
    GPOMDP discount is the run's γ.
    """

    lr: float = 1e-5
    """step size η"""
    alpha: float = 0.9
    """STORM-PG's momentum parameter α ∈ [0, 1] (1: plain SGD, 0: SARAH)"""
    initial_batch_size: int = 0
    """the initial batch S0 of trajectories (0: 4 × the batch size B)"""
    horizon: int = 0
    """the fixed GPOMDP horizon H (0: round(E[T]) of the random horizon, 198 at γ = 0.99)"""
    weight_clip: float = 0.0
    """cap on the importance weights (0: no clipping, as in the paper)"""

    name: ClassVar[str] = "storm-pg"

    def __post_init__(self) -> None:
        check_positive("lr", self.lr)
        check_interval("alpha", self.alpha, 0.0, 1.0)
        check_integer("initial_batch_size", self.initial_batch_size, 0)
        check_integer("horizon", self.horizon, 0)
        check_nonnegative("weight_clip", self.weight_clip, "no clipping")

    def initial_state(self, theta0: Array) -> State:
        """θ0, θ_{-1} = θ0, g = 0 and a flag for the initial batch."""
        return {
            "theta": theta0.copy(),
            "theta_prev": theta0.copy(),
            "tracking": np.zeros_like(theta0),
            "started": np.zeros(len(theta0)),
        }

    def iterate(self, state: State, sampler: Sampler) -> tuple[State, IterationStats]:
        """First iteration: g0 from S0 trajectories. Later: the STORM recursion. Then a step."""
        theta = state["theta"]
        first = not bool(state["started"][0])
        size = (self.initial_batch_size or 4 * sampler.batch_size) if first else sampler.batch_size
        horizon = self.horizon or default_horizon(sampler.gamma)
        batch = sampler.sample(theta, sampler.draw(size, horizon))
        grad_now = gpomdp_gradient(sampler.policy, theta, batch, sampler.gamma)
        check_finite("GPOMDP estimate", grad_now)
        if first:
            g = grad_now
        else:
            weights = importance_weights(
                sampler.policy, state["theta_prev"], theta, batch, self.weight_clip or None
            )
            grad_prev_is = off_policy_gpomdp_gradient(
                sampler.policy, state["theta_prev"], batch, sampler.gamma, weights
            )
            check_finite("importance-weighted GPOMDP estimate", grad_prev_is)
            g = storm_direction(state["tracking"], grad_now, grad_prev_is, self.alpha)
        stats = IterationStats(
            env_steps=batch.steps_per_seed(),
            trajectories=np.full(len(g), size),
            batch=batch,
            estimate_norm=norms(grad_now),
            direction_norm=norms(g),
        )
        new_state = {
            "theta": theta + self.lr * g,
            "theta_prev": theta,
            "tracking": g,
            "started": np.ones(len(theta)),
        }
        return new_state, stats
