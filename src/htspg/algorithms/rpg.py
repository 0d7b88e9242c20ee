"""RPG: stochastic gradient ascent with the random-horizon gradient (eq. 10).

``baseline`` (a labelled variant, off by default) subtracts a learned b(s) from eq. 9's
reward-to-go, refitted after each step (:class:`~htspg.advantages.StateBaseline`); with the
run-level ``obs_norm`` the batch joins the location's observation statistics after the step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from htspg.advantages import StateBaseline
from htspg.algorithms.base import Algorithm, Array, IterationStats, Sampler, State, norms
from htspg.params import check_layers, check_positive


def rpg_update(theta: Array, grad: Array, lr: float) -> Array:
    """θ_{k+1} = θ_k + η ∇̂J(θ_k, ξ_k(θ_k)) (eq. 10)."""
    return theta + lr * grad


@dataclass
class RPG(Algorithm):
    """Random-horizon policy gradient (Zhang et al. 2020) with a constant step size."""

    lr: float = 1e-5
    """step size η of eq. 10 (gradients scale like 1/σ², so η does too)"""
    baseline: bool = False
    """subtract a learned state-value baseline γ^{t/2} V_w(s_t) from eq. 9's reward-to-go, V_w
    refitted after each step on that step's θ_k batch, so a batch never trained the baseline
    it is corrected by (unbiased; a labelled variant)"""
    baseline_hidden: tuple[int, ...] = (64, 64)
    """hidden layers of the baseline's value network V_w (tanh)"""

    name: ClassVar[str] = "rpg"
    updates_observation_stats: ClassVar[bool] = True
    _baseline: StateBaseline | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_positive("lr", self.lr)
        check_layers("baseline_hidden", self.baseline_hidden)

    def initial_state(self, theta0: Array) -> State:
        """θ; with the baseline also its weights (drawn on the first iteration)."""
        state = {"theta": theta0.copy()}
        if self.baseline:
            state["baseline"] = np.zeros((len(theta0), 0))
        return state

    def iterate(self, state: State, sampler: Sampler) -> tuple[State, IterationStats]:
        """One batch at θ_k, one step along its gradient."""
        new: State = {}
        if not self.baseline:
            est = sampler.estimate(state["theta"], sampler.draw())
        else:  # this iteration's b was fitted on earlier batches; refitted after the gradient
            if self._baseline is None:
                self._baseline = StateBaseline(sampler.task.obs_dim, self.baseline_hidden)
            weights = self._baseline.ensure(state["baseline"], sampler.rngs)
            baseline = self._baseline.bind(weights)
            est = sampler.estimate(state["theta"], sampler.draw(), baseline)
            new["baseline"] = self._baseline.fit(weights, est.batch, sampler.gamma)
        stats = IterationStats(
            env_steps=est.batch.steps_per_seed(),
            trajectories=np.full(len(est.grad), sampler.batch_size),
            batch=est.batch,
            estimate_norm=norms(est.grad),
            direction_norm=norms(est.grad),
        )
        theta = sampler.observe(rpg_update(state["theta"], est.grad, self.lr), est.batch)
        return {"theta": theta, **new}, stats
