"""STORM-PG (Yuan, Lian, Liu, Zhou 2020): recursive momentum with importance-weighted reuse."""

from __future__ import annotations

from dataclasses import dataclass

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
    per-step importance weights w_h = Π_{t≤h} π_{θ_{k−1}}(a_t|s_t) / π_{θ_k}(a_t|s_t).

    Attributes:
        lr: step size η.
        alpha: the momentum parameter α.
        initial_batch_size: S0.
        horizon: H, the fixed trajectory length.
        weight_clip: cap on the importance weights (None: no clipping, as in the paper).
        gamma: discount of the GPOMDP estimate.
    """

    lr: float
    alpha: float = 0.9
    initial_batch_size: int = 64
    horizon: int = 198
    weight_clip: float | None = None
    gamma: float = 0.99
    name: str = "storm-pg"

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
        size = self.initial_batch_size if first else sampler.batch_size
        batch = sampler.sample(theta, sampler.draw(size, self.horizon))
        grad_now = gpomdp_gradient(sampler.policy, theta, batch, self.gamma)
        check_finite("GPOMDP estimate", grad_now)
        if first:
            g = grad_now
        else:
            weights = importance_weights(
                sampler.policy, state["theta_prev"], theta, batch, self.weight_clip
            )
            grad_prev_is = off_policy_gpomdp_gradient(
                sampler.policy, state["theta_prev"], batch, self.gamma, weights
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
