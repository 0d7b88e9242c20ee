"""TRPO (Schulman et al. 2015) with GAE and a fitted value network (SPEC §4 ``trpo``).

Each iteration, per seed: B fixed-horizon trajectories at θ_k; GAE (γ 0.99, λ 0.95) with the
current value network, advantages standardized; the value network refitted to the GAE
returns (L-BFGS, 25 iterations, L2 1e-3, as LOGO's TRPO); then one trust-region step
(conjugate gradient 10 iterations, damping 0.01, backtracking under max KL 0.01).

Works with every policy family and any location; the scale is learned when the policy has
``learn_scale`` (TRPO's usual state-independent log-std). Seeds are independent: each seed's
batch, value network and step are computed from its own data alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from htspg.advantages import ValueFunction, gae, standardize
from htspg.algorithms.base import Algorithm, Array, IterationStats, Sampler, State
from htspg.rollout import Batch
from htspg.trust_region import TrustRegionStep, trust_region_step


@dataclass(frozen=True)
class SeedBatch:
    """One seed's steps of a batch, with its trajectory lengths."""

    obs: Array
    action: Array
    reward: Array
    lengths: np.ndarray


def seed_batches(batch: Batch) -> list[SeedBatch]:
    """Split a batch into its seeds' steps (steps are laid out seed by seed)."""
    lengths = batch.length.reshape(batch.num_seeds, batch.batch_size)
    return [
        SeedBatch(batch.obs[s], batch.action[s], batch.reward[s], lengths[i])
        for i, s in enumerate(batch.seed_slices())
    ]


@dataclass
class TRPO(Algorithm):
    """Trust-region policy optimization on the environment reward.

    Attributes:
        gamma: discount of GAE.
        lam: GAE's λ.
        max_kl: the trust region's bound on the mean KL(π_θk ‖ π_θ).
        damping: added to the Fisher matrix in conjugate gradient.
        cg_iterations: conjugate-gradient iterations.
        backtracks: line-search halvings tried before the step is rejected.
        accept_ratio: the fraction of the predicted surrogate gain a step must achieve.
        value_hidden: hidden layers of the value network.
        value_iterations: L-BFGS iterations per value fit.
        value_l2: L2 penalty on the value network's weights.
        horizon: trajectory length (0: the task's ``max_episode_steps``).
    """

    gamma: float = 0.99
    lam: float = 0.95
    max_kl: float = 0.01
    damping: float = 0.01
    cg_iterations: int = 10
    backtracks: int = 10
    accept_ratio: float = 0.1
    value_hidden: tuple[int, ...] = (64, 64)
    value_iterations: int = 25
    value_l2: float = 1e-3
    horizon: int = 0
    name: str = "trpo"

    def initial_state(self, theta0: Array) -> State:
        """θ0 and an empty value network, initialized from each seed's training stream on the
        first iteration (its size depends on the task's observation)."""
        return {"theta": theta0.copy(), "value": np.zeros((len(theta0), 0))}

    def value_function(self, sampler: Sampler) -> ValueFunction:
        """The value network for the sampler's task."""
        return ValueFunction(sampler.task.obs_dim, self.value_hidden)

    def ensure_value(self, value: Array, sampler: Sampler, vf: ValueFunction) -> Array:
        """The value weights, drawn from each seed's generator if not yet initialized."""
        if value.shape[1]:
            return value
        return np.stack([vf.initial_params(rng) for rng in sampler.rngs])

    def draw_batch(self, theta: Array, sampler: Sampler) -> Batch:
        """B trajectories of the fixed horizon per seed, at θ."""
        horizon = self.horizon or sampler.task.max_episode_steps
        return sampler.sample(theta, sampler.draw(sampler.batch_size, horizon))

    def advantages(
        self, vf: ValueFunction, weights: Array, data: SeedBatch, reward: Array
    ) -> tuple[Array, Array]:
        """Standardized GAE advantages and the value targets (GAE returns) of ``reward``."""
        values = vf.predict(weights, data.obs)
        advantage, returns = gae(reward, values, data.lengths, self.gamma, self.lam)
        return standardize(advantage), returns

    def policy_step(
        self,
        sampler: Sampler,
        theta: Array,
        data: SeedBatch,
        advantage: Array,
        max_kl: float,
        old_log_prob: Array | None = None,
    ) -> TrustRegionStep:
        """One trust-region step of one seed."""
        return trust_region_step(
            sampler.policy,
            theta,
            data.obs,
            data.action,
            advantage,
            max_kl,
            damping=self.damping,
            cg_iterations=self.cg_iterations,
            backtracks=self.backtracks,
            accept_ratio=self.accept_ratio,
            old_log_prob=old_log_prob,
        )

    def iterate(self, state: State, sampler: Sampler) -> tuple[State, IterationStats]:
        """Sample, estimate advantages, refit the value network, take the trust-region step."""
        vf = self.value_function(sampler)
        value = self.ensure_value(state["value"], sampler, vf).copy()
        theta = state["theta"]
        batch = self.draw_batch(theta, sampler)
        new_theta = theta.copy()
        grad_norm, step_norm = np.zeros(len(theta)), np.zeros(len(theta))
        for s, data in enumerate(seed_batches(batch)):
            advantage, returns = self.advantages(vf, value[s], data, data.reward)
            value[s] = vf.fit(value[s], data.obs, returns, self.value_iterations, self.value_l2)
            step = self.policy_step(sampler, theta[s], data, advantage, self.max_kl)
            new_theta[s] = step.theta
            grad_norm[s], step_norm[s] = step.gradient_norm, step.step_norm
        stats = IterationStats(
            env_steps=batch.steps_per_seed(),
            trajectories=np.full(len(theta), sampler.batch_size),
            batch=batch,
            estimate_norm=grad_norm,
            direction_norm=step_norm,
        )
        return {"theta": new_theta, "value": value}, stats
