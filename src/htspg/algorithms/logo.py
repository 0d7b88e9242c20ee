"""LOGO (Rengarajan et al., ICLR 2022): TRPO on the reward, then a step toward demonstrations.

Each iteration, per seed, following LOGO's code (``update_params`` and ``main_loop`` of
``logo/run_logo.py``; notes/baselines.md §3):

1. B fixed-horizon trajectories at θ_k (or chunks of B up to ``min_batch_steps``); δ_k from
   the schedule (:func:`~htspg.guidance.delta_schedule`).
2. The guidance reward ``−log D(s, a)`` of every step under the current discriminator; GAE
   advantages (standardized) of the environment reward with the value network and of the
   guidance reward with a second value network.
3. One Adam step of the discriminator: labels 1 for the batch's pairs, 0 for the
   demonstrations' (all of them).
4. Improvement: a TRPO step on the environment advantages, max KL 0.01 (value network fitted
   first, as in TRPO).
5. Guidance, while δ_k > 6e-7: a TRPO step of size δ_k on the guidance advantages from the
   improved parameters, its importance ratio against π_k (from before step 4), its Fisher
   matrix at the improved parameters (guidance value network fitted first).

The discriminator, its demonstration pairs and the schedule are :mod:`htspg.guidance`'s,
shared with HT-SPG; the demonstrations come in as arrays through the sampler.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import torch

from htspg.advantages import ValueFunction
from htspg.algorithms.base import Array, IterationStats, Sampler, State
from htspg.algorithms.trpo import TRPO, SeedBatch
from htspg.errors import HtspgError
from htspg.guidance import Guidance, GuidanceSettings, guidance_state
from htspg.params import check_positive


@dataclass
class LOGO(TRPO, GuidanceSettings):
    """Learning Online with Guidance Offline: TRPO plus a discriminator-reward guidance step
    (TRPO's settings, the guidance settings of :class:`~htspg.guidance.GuidanceSettings`, and
    the guidance step's own)."""

    delta0: float = 0.01
    """δ_0, the guidance step's initial KL bound"""
    delta_off: float = 6e-7
    """the guidance step is taken only while δ exceeds this"""

    name: ClassVar[str] = "logo"
    _guidance: Guidance | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        TRPO.__post_init__(self)
        GuidanceSettings.__post_init__(self)
        check_positive("delta0", self.delta0)
        check_positive("delta_off", self.delta_off)

    def needs_demonstrations(self) -> bool:
        """LOGO always learns from demonstrations."""
        return True

    def initial_state(self, theta0: Array) -> State:
        """θ0, δ0 and the return history; the networks are drawn on the first iteration."""
        seeds = len(theta0)
        empty = np.zeros((seeds, 0))
        return {
            "theta": theta0.copy(),
            "value": empty,
            "guide_value": empty,
            **guidance_state(self, seeds, "delta", self.delta0),
        }

    def guide(self, sampler: Sampler) -> Guidance:
        """The guidance of this run's task and demonstrations, built once."""
        if self._guidance is None:
            demos = sampler.demonstrations
            if demos is None:
                raise HtspgError("LOGO needs demonstrations")
            self._guidance = Guidance(
                self.guidance_settings(), sampler.task, demos.obs, demos.action
            )
        return self._guidance

    def _initialize(self, state: State, sampler: Sampler, vf: ValueFunction) -> State:
        """A copy of the state with its networks drawn from each seed's generator (value,
        guidance value, then discriminator), if not yet there."""
        new = {k: v.copy() for k, v in state.items()}
        if new["value"].shape[1]:
            return new
        value, guide_value = [], []
        for rng in sampler.rngs:
            value.append(vf.initial_params(rng))
            guide_value.append(vf.initial_params(rng))
        new.update(value=np.stack(value), guide_value=np.stack(guide_value))
        self.guide(sampler).ensure_discriminator(new, sampler.rngs)
        return new

    def iterate(self, state: State, sampler: Sampler) -> tuple[State, IterationStats]:
        """Sample; then per seed: δ schedule, discriminator step, improvement, guidance."""
        vf = self.value_function(sampler)
        new = self._initialize(state, sampler, vf)
        theta = state["theta"]
        batch, seeds_data = self.draw_batch(theta, sampler)
        grad_norm = np.zeros(len(theta))
        for s, data in enumerate(seeds_data):
            grad_norm[s] = self._seed_step(new, s, sampler, vf, theta[s], data)
        stats = IterationStats(
            env_steps=np.array([d.steps for d in seeds_data], dtype=np.int64),
            trajectories=np.array([len(d.lengths) for d in seeds_data], dtype=np.int64),
            batch=batch,
            estimate_norm=grad_norm,
            direction_norm=np.linalg.norm(new["theta"] - theta, axis=1),
        )
        return new, stats

    def _seed_step(
        self, new: State, s: int, sampler: Sampler, vf: ValueFunction, theta: Array, data: SeedBatch
    ) -> float:
        """One seed's iteration on its data, updating ``new`` in place; the gradient norm of
        the improvement step."""
        guide, gamma = self.guide(sampler), sampler.gamma
        delta = guide.schedule(new, s, "delta", float(np.mean(data.episode_return)))
        pairs = guide.pairs(data.obs, data.action)
        guidance = guide.reward(new, s, pairs)
        advantage, returns = self.advantages(vf, new["value"][s], data, data.reward, gamma)
        guide_advantage, guide_returns = self.advantages(
            vf, new["guide_value"][s], data, guidance, gamma
        )
        old_log_prob = self._log_prob(sampler, theta, data)
        guide.train_discriminator(new, s, pairs)
        new["value"][s] = vf.fit(
            new["value"][s], data.obs, returns, self.value_iterations, self.value_l2
        )
        improved = self.policy_step(sampler, theta, data, advantage, self.max_kl)
        new["theta"][s] = improved.theta
        if delta > self.delta_off:
            new["guide_value"][s] = vf.fit(
                new["guide_value"][s], data.obs, guide_returns, self.value_iterations, self.value_l2
            )
            guided = self.policy_step(
                sampler, improved.theta, data, guide_advantage, delta, old_log_prob
            )
            new["theta"][s] = guided.theta
        new["iteration"][s] += 1
        return improved.gradient_norm

    @staticmethod
    def _log_prob(sampler: Sampler, theta: Array, data: SeedBatch) -> Array:
        """log π_θk(a|s) of the batch's steps, before any step of this iteration."""
        rows = np.zeros(len(data.obs), dtype=np.int64)
        with torch.no_grad():
            return sampler.policy.log_prob(
                torch.from_numpy(theta)[None],
                torch.from_numpy(data.obs),
                torch.from_numpy(data.action),
                rows,
            ).numpy()
