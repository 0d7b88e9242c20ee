"""Policy-gradient estimators over a :class:`~htspg.rollout.Batch`.

The random-horizon gradient of eq. 9,

    ĝ = Σ_{t=0..T} γ^{t/2} r_t · Σ_{τ=0..t} ∇log π_θ(a_τ|s_τ),

is computed in its reward-to-go form Σ_τ ∇log π_θ(a_τ|s_τ) · Σ_{t≥τ} γ^{t/2} r_t, by one
autograd pass over every step of the batch, and averaged over each seed's trajectories.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray

from htspg.policies import Policy
from htspg.rollout import Batch

Array = NDArray[np.float64]


@dataclass(frozen=True)
class GradientEstimate:
    """A per-seed gradient ``grad[S, d]`` and the batch it was estimated from."""

    grad: Array
    batch: Batch


def score_weighted_sum(policy: Policy, theta: Array, batch: Batch, weight: Array) -> Array:
    """``(1/B) Σ_steps weight · ∇log π_θ(a|s)`` for each seed, as ``[S, d]``."""
    theta_t = torch.from_numpy(np.ascontiguousarray(theta)).requires_grad_(True)
    if batch.env_steps == 0:
        return np.zeros_like(theta)
    log_prob = policy.log_prob(
        theta_t, torch.from_numpy(batch.obs), torch.from_numpy(batch.action), batch.seed
    )
    surrogate = torch.dot(log_prob, torch.from_numpy(weight)) / batch.batch_size
    (grad,) = torch.autograd.grad(surrogate, theta_t)
    return grad.numpy()


def random_horizon_gradient(policy: Policy, theta: Array, batch: Batch, gamma: float) -> Array:
    """The unbiased estimate of ∇J(θ) of eq. 9, per seed, from random-horizon trajectories."""
    return score_weighted_sum(policy, theta, batch, batch.reward_to_go(np.sqrt(gamma)))
