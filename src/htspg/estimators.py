"""Policy-gradient estimators over a :class:`~htspg.rollout.Batch`.

The random-horizon gradient of eq. 9,

    ĝ = Σ_{t=0..T} γ^{t/2} r_t · Σ_{τ=0..t} ∇log π_θ(a_τ|s_τ),

is computed in its reward-to-go form Σ_τ ∇log π_θ(a_τ|s_τ) · Σ_{t≥τ} γ^{t/2} r_t, by one
autograd pass over every step of the batch, and averaged over each seed's trajectories.

STORM-PG's fixed-horizon GPOMDP estimate and its importance-weighted off-policy form
(Yuan et al. 2020) reuse the same weighted-score sum with other weights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray

from htspg.policies import LinearLocation, Policy
from htspg.rollout import Batch

Array = NDArray[np.float64]


@dataclass(frozen=True)
class GradientEstimate:
    """A per-seed gradient ``grad[S, d]`` and the batch it was estimated from."""

    grad: Array
    batch: Batch


def score_weighted_sum(policy: Policy, theta: Array, batch: Batch, weight: Array) -> Array:
    """``(1/B) Σ_steps weight · ∇log π_θ(a|s)`` for each seed, as ``[S, d]``.

    One autograd pass per seed over its steps (a linear location whose family gives its
    (log f)': the closed form instead): a seed's gradient is then computed from exactly the
    same numbers, in the same order, alone or batched with other seeds. Steps of weight 0 add
    nothing and are left out: with a sparse reward (every step after a trajectory's last
    reward, and whole trajectories that earn none) that is most of them.
    """
    if isinstance(policy.location, LinearLocation) and policy.family.dlogf is not None:
        return _linear_score_weighted_sum(policy, theta, batch, weight)
    grad = np.zeros_like(theta)
    obs, action = torch.from_numpy(batch.obs), torch.from_numpy(batch.action)
    for s, steps in enumerate(batch.seed_slices()):
        rows = steps.start + np.flatnonzero(weight[steps])
        if not rows.size:
            continue
        index = torch.from_numpy(rows)
        theta_s = torch.from_numpy(np.ascontiguousarray(theta[s : s + 1])).requires_grad_(True)
        seed_rows = np.zeros(len(rows), dtype=np.int64)
        log_prob = policy.log_prob(theta_s, obs[index], action[index], seed_rows)
        surrogate = torch.dot(log_prob, torch.from_numpy(weight[rows])) / batch.batch_size
        (g,) = torch.autograd.grad(surrogate, theta_s)
        grad[s] = g[0].numpy()
    return grad


def _linear_score_weighted_sum(
    policy: Policy, theta: Array, batch: Batch, weight: Array
) -> Array:
    """:func:`score_weighted_sum` for a linear location μ = Wᵀ[s, 1] in closed form.

    With z = (a − μ)/σ and the family's (log f)'(z): ∂log π/∂μ = −(log f)'(z)/σ, so
    ∂log π/∂W = ∂log π/∂μ ⊗ [s, 1]; ∂log π/∂log σ = −z (log f)'(z) − 1. The same numbers per
    seed alone or in a batch (numpy, seed by seed), and no autograd pass.
    """
    grad = np.zeros_like(theta)
    location = policy.location
    n_loc, obs_dim = location.num_params, location.obs_dim
    scales = policy.numpy_scale(theta)
    for s, steps in enumerate(batch.seed_slices()):
        rows = steps.start + np.flatnonzero(weight[steps])
        if not rows.size:
            continue
        features = np.concatenate([batch.obs[rows], np.ones((len(rows), 1))], axis=1)
        w = theta[s, :n_loc].reshape(location.act_dim, obs_dim + 1)
        z = (batch.action[rows] - features @ w.T) / scales[s]
        dlogf = policy.family.dlogf(z)  # type: ignore[misc]
        weighted = weight[rows, None] * dlogf
        grad[s, :n_loc] = (-(weighted / scales[s]).T @ features).ravel() / batch.batch_size
        if policy.learn_scale:
            grad[s, n_loc:] = (-weighted * z - weight[rows, None]).sum(0) / batch.batch_size
    return grad


def random_horizon_gradient(
    policy: Policy, theta: Array, batch: Batch, gamma: float, baseline: Array | None = None
) -> Array:
    """The unbiased estimate of ∇J(θ) of eq. 9, per seed, from random-horizon trajectories.

    With ``baseline`` — b(s_t) at every step — the weight of ∇log π(a_t|s_t) becomes
    Σ_{t'≥t} γ^{t'/2} r_{t'} − γ^{t/2} b(s_t). That stays unbiased when b is a function of
    the state that does not depend on this batch's actions: step t is played with
    probability γ^{t/2} whatever a_t is, and E[∇log π(a_t|s_t) | s_t] = 0. γ^{t/2} b(s_t)
    is on the scale of the reward-to-go, whose mean given s_t is γ^{t/2} V(s_t).
    """
    weight = batch.reward_to_go(np.sqrt(gamma))
    if baseline is not None:
        weight = weight - np.sqrt(gamma) ** batch.t.astype(np.float64) * baseline
    return score_weighted_sum(policy, theta, batch, weight)


def gpomdp_gradient(policy: Policy, theta: Array, batch: Batch, gamma: float) -> Array:
    """GPOMDP: Σ_h (Σ_{t≤h} ∇log π_θ(a_t|s_t)) γ^h r_h over fixed-horizon trajectories."""
    return score_weighted_sum(policy, theta, batch, batch.reward_to_go(gamma))


def log_likelihoods(policy: Policy, theta: Array, batch: Batch) -> Array:
    """log π_θ(a_t|s_t) at every step of the batch, each seed under its own parameters."""
    out = np.empty(batch.env_steps)
    obs, action = torch.from_numpy(batch.obs), torch.from_numpy(batch.action)
    with torch.no_grad():
        for s, steps in enumerate(batch.seed_slices()):
            rows = np.zeros(steps.stop - steps.start, dtype=np.int64)
            theta_s = torch.from_numpy(np.ascontiguousarray(theta[s : s + 1]))
            out[steps] = policy.log_prob(theta_s, obs[steps], action[steps], rows).numpy()
    return out


def importance_weights(
    policy: Policy,
    target: Array,
    behaviour: Array,
    batch: Batch,
    clip: float | None = None,
) -> Array:
    """Per-step weights w_h = Π_{t≤h} π_target(a_t|s_t) / π_behaviour(a_t|s_t).

    ``batch`` was sampled under ``behaviour``; the product runs within each trajectory.
    With ``clip`` the weights are capped at that value (STORM-PG uses none by default).
    """
    log_ratio = log_likelihoods(policy, target, batch) - log_likelihoods(policy, behaviour, batch)
    weights = np.exp(batch.prefix_sums(log_ratio))
    if clip is not None:
        weights = np.minimum(weights, clip)
    return weights


def off_policy_gpomdp_gradient(
    policy: Policy,
    theta: Array,
    batch: Batch,
    gamma: float,
    weights: Array,
) -> Array:
    """Σ_h w_h (Σ_{t≤h} ∇log π_θ(a_t|s_t)) γ^h r_h: GPOMDP at ``theta`` from another policy's
    trajectories, through per-step importance weights ``w_h``."""
    weighted = weights * gamma ** batch.t.astype(np.float64) * batch.reward
    return score_weighted_sum(policy, theta, batch, batch.suffix_sums(weighted))
