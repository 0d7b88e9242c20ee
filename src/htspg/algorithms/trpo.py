"""TRPO (Schulman et al. 2015) with GAE and a fitted value network (docs/design.md §4 ``trpo``).

Each iteration, per seed: B fixed-horizon trajectories at θ_k — or, with ``min_batch_steps``,
successive chunks of B until the seed has simulated at least that many steps (LOGO's ≥ 20 000
steps an iteration); each seed draws its chunks from its own generator, so seeds may end an
iteration with different numbers of trajectories; GAE (γ 0.99, λ 0.95) with the
current value network, advantages standardized; the value network refitted to the GAE
returns (L-BFGS, 25 iterations, L2 1e-3, as LOGO's TRPO); then one trust-region step
(conjugate gradient 10 iterations, damping 0.01, backtracking under max KL 0.01).

Works with every policy family and any location; the scale is learned when the policy has
``learn_scale`` (TRPO's usual state-independent log-std). Seeds are independent: each seed's
batch, value network and step are computed from its own data alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from htspg.advantages import ValueFunction, gae, standardize
from htspg.algorithms.base import Algorithm, Array, IterationStats, Sampler, State
from htspg.params import (
    check_integer,
    check_interval,
    check_layers,
    check_nonnegative,
    check_positive,
)
from htspg.rollout import Batch, draw_noise
from htspg.trust_region import TrustRegionStep, trust_region_step


@dataclass(frozen=True)
class SeedBatch:
    """One seed's steps of a batch, with its trajectory lengths and returns."""

    obs: Array
    action: Array
    reward: Array
    lengths: np.ndarray
    episode_return: Array

    @property
    def steps(self) -> int:
        """Environment steps of this seed's trajectories."""
        return len(self.reward)

    def concat(self, other: SeedBatch) -> SeedBatch:
        """This seed's trajectories followed by ``other``'s."""
        return SeedBatch(
            *(
                np.concatenate([getattr(self, name), getattr(other, name)])
                for name in ("obs", "action", "reward", "lengths", "episode_return")
            )
        )


def seed_batches(batch: Batch) -> list[SeedBatch]:
    """Split a batch into its seeds' steps (steps are laid out seed by seed)."""
    shape = (batch.num_seeds, batch.batch_size)
    lengths, returns = batch.length.reshape(shape), batch.episode_return.reshape(shape)
    return [
        SeedBatch(batch.obs[s], batch.action[s], batch.reward[s], lengths[i], returns[i])
        for i, s in enumerate(batch.seed_slices())
    ]


def collect(
    sampler: Sampler, theta: Array, horizon: int, min_steps: int
) -> tuple[Batch, list[SeedBatch]]:
    """Chunks of B trajectories per seed, until each seed has at least ``min_steps`` steps.

    Returns the first chunk (every seed's first B trajectories, for training curves) and
    each seed's trajectories of all its chunks. A further chunk is drawn only for the seeds
    still short of ``min_steps``, each from its own generator, so a seed's data never
    depends on the other seeds.
    """
    first = sampler.sample(theta, sampler.draw(sampler.batch_size, horizon))
    data = seed_batches(first)
    need = [s for s, d in enumerate(data) if d.steps < min_steps]
    while need:
        rngs = [sampler.rngs[s] for s in need]
        xi = draw_noise(
            sampler.task, sampler.policy.family, rngs, sampler.batch_size, horizon=horizon
        )
        chunk = seed_batches(sampler.sample(theta[need], xi))
        for s, more in zip(need, chunk, strict=True):
            data[s] = data[s].concat(more)
        need = [s for s in need if data[s].steps < min_steps]
    return first, data


@dataclass
class TRPO(Algorithm):
    """Trust-region policy optimization on the environment reward (GAE with the run's γ)."""

    lam: float = 0.95
    """GAE's λ"""
    max_kl: float = 0.01
    """the trust region's bound on the mean KL(π_θk ‖ π_θ) of a step"""
    damping: float = 0.01
    """added to the Fisher matrix in conjugate gradient"""
    cg_iterations: int = 10
    """conjugate-gradient iterations"""
    backtracks: int = 10
    """line-search halvings tried before the step is rejected"""
    accept_ratio: float = 0.1
    """the fraction of the predicted surrogate gain a step must achieve"""
    value_hidden: tuple[int, ...] = (64, 64)
    """hidden layers of the value network"""
    value_iterations: int = 25
    """L-BFGS iterations per value fit"""
    value_l2: float = 1e-3
    """L2 penalty on the value network's weights"""
    horizon: int = 0
    """trajectory length (0: the task's episode length)"""
    min_batch_steps: int = 0
    """draw chunks of B trajectories an iteration until a seed has this many steps
    (0: one chunk; LOGO's code draws at least 20 000)"""

    name: ClassVar[str] = "trpo"

    def __post_init__(self) -> None:
        check_interval("lam", self.lam, 0.0, 1.0)
        check_positive("max_kl", self.max_kl)
        check_nonnegative("damping", self.damping)
        check_integer("cg_iterations", self.cg_iterations, 1)
        check_integer("backtracks", self.backtracks, 0)
        check_interval("accept_ratio", self.accept_ratio, 0.0, 1.0)
        check_layers("value_hidden", self.value_hidden)
        check_integer("value_iterations", self.value_iterations, 1)
        check_nonnegative("value_l2", self.value_l2)
        check_integer("horizon", self.horizon, 0)
        check_integer("min_batch_steps", self.min_batch_steps, 0)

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

    def draw_batch(self, theta: Array, sampler: Sampler) -> tuple[Batch, list[SeedBatch]]:
        """Trajectories of the fixed horizon at θ: B per seed, or chunks of B until a seed
        has ``min_batch_steps`` steps. Returns the first chunk and every seed's data."""
        horizon = self.horizon or sampler.task.max_episode_steps
        return collect(sampler, theta, horizon, self.min_batch_steps)

    def advantages(
        self, vf: ValueFunction, weights: Array, data: SeedBatch, reward: Array, gamma: float
    ) -> tuple[Array, Array]:
        """Standardized GAE advantages and the value targets (GAE returns) of ``reward``."""
        values = vf.predict(weights, data.obs)
        advantage, returns = gae(reward, values, data.lengths, gamma, self.lam)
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
        batch, seeds_data = self.draw_batch(theta, sampler)
        new_theta = theta.copy()
        grad_norm, step_norm = np.zeros(len(theta)), np.zeros(len(theta))
        for s, data in enumerate(seeds_data):
            advantage, returns = self.advantages(vf, value[s], data, data.reward, sampler.gamma)
            value[s] = vf.fit(value[s], data.obs, returns, self.value_iterations, self.value_l2)
            step = self.policy_step(sampler, theta[s], data, advantage, self.max_kl)
            new_theta[s] = step.theta
            grad_norm[s], step_norm[s] = step.gradient_norm, step.step_norm
        stats = IterationStats(
            env_steps=np.array([d.steps for d in seeds_data], dtype=np.int64),
            trajectories=np.array([len(d.lengths) for d in seeds_data], dtype=np.int64),
            batch=batch,
            estimate_norm=grad_norm,
            direction_norm=step_norm,
        )
        return {"theta": new_theta, "value": value}, stats
