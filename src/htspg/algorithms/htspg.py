"""HT-SPG, Algorithm 1: momentum-based gradient tracking over coupled trajectory pairs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from htspg.algorithms.base import Algorithm, Array, IterationStats, Sampler, State, norms


def htspg_direction(g_prev: Array, grad_now: Array, grad_prev: Array, beta: float) -> Array:
    """Eq. 13: g_k = (1-β) g_{k-1} + β ĝ(θ_k) + (1-β)(ĝ(θ_k) − ĝ(θ_{k-1})).

    ``grad_now`` is ∇̂J(θ_k, ξ_k(θ_k)) and ``grad_prev`` is ∇̂J(θ_{k-1}, ξ_k(θ_{k-1})).
    """
    return (1.0 - beta) * g_prev + beta * grad_now + (1.0 - beta) * (grad_now - grad_prev)


@dataclass
class HTSPG(Algorithm):
    """Heavy-Tailed Stochastic Policy Gradient (Algorithm 1, eq. 13–14).

    Each iteration draws B trajectories at θ_k and B at θ_{k-1}. By default the two batches
    share their randomness ξ_k — horizons, reset states and standardized action noise — so
    that the difference term is small when θ_k is close to θ_{k-1} (the argument after eq.
    15); ``independent_batches`` draws the second batch afresh instead (an ablation).

    Attributes:
        lr: step size η.
        beta: tracking parameter β (the paper's example: 0.2).
        independent_batches: draw ξ for θ_{k-1} independently of ξ for θ_k.
    """

    lr: float
    beta: float = 0.2
    independent_batches: bool = False
    name: str = "htspg"

    def initial_state(self, theta0: Array) -> State:
        """θ0, θ_{-1} = θ0 and g = 0."""
        return {
            "theta": theta0.copy(),
            "theta_prev": theta0.copy(),
            "tracking": np.zeros_like(theta0),
        }

    def iterate(self, state: State, sampler: Sampler) -> tuple[State, IterationStats]:
        """Two batches, the tracked direction of eq. 13, the step of eq. 14."""
        xi = sampler.draw()
        now = sampler.estimate(state["theta"], xi)
        prev = sampler.estimate(
            state["theta_prev"], sampler.draw() if self.independent_batches else xi
        )
        g = htspg_direction(state["tracking"], now.grad, prev.grad, self.beta)
        stats = IterationStats(
            env_steps=now.batch.steps_per_seed() + prev.batch.steps_per_seed(),
            trajectories=np.full(len(g), 2 * sampler.batch_size),
            batch=now.batch,
            estimate_norm=norms(now.grad),
            direction_norm=norms(g),
        )
        new_state = {
            "theta": state["theta"] + self.lr * g,
            "theta_prev": state["theta"],
            "tracking": g,
        }
        return new_state, stats
