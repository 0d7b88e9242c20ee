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
    """``(1/B) Σ_steps weight · ∇log π_θ(a|s)`` for each seed, as ``[S, d]``.

    One autograd pass per seed over its contiguous steps: a seed's gradient is then computed
    from exactly the same numbers, in the same order, alone or batched with other seeds.
    """
    grad = np.zeros_like(theta)
    obs, action, weight_t = (torch.from_numpy(x) for x in (batch.obs, batch.action, weight))
    for s, steps in enumerate(batch.seed_slices()):
        if steps.stop == steps.start:
            continue
        theta_s = torch.from_numpy(np.ascontiguousarray(theta[s : s + 1])).requires_grad_(True)
        rows = np.zeros(steps.stop - steps.start, dtype=np.int64)
        log_prob = policy.log_prob(theta_s, obs[steps], action[steps], rows)
        surrogate = torch.dot(log_prob, weight_t[steps]) / batch.batch_size
        (g,) = torch.autograd.grad(surrogate, theta_s)
        grad[s] = g[0].numpy()
    return grad


def random_horizon_gradient(policy: Policy, theta: Array, batch: Batch, gamma: float) -> Array:
    """The unbiased estimate of ∇J(θ) of eq. 9, per seed, from random-horizon trajectories."""
    return score_weighted_sum(policy, theta, batch, batch.reward_to_go(np.sqrt(gamma)))
