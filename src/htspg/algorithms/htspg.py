"""HT-SPG, Algorithm 1: momentum-based gradient tracking over coupled trajectory pairs.

With ``guidance > 0`` (HT-SPG with demonstrations), the return of the eq. 9 estimator gets a
LOGO-style guidance term (:mod:`htspg.guidance`): each step's reward becomes
``r + w_k·(−log D(s, a))``, D a discriminator trained as LOGO's (one Adam step an iteration,
batch pairs labelled 1, demonstration pairs 0), and the weight w_k follows LOGO's δ schedule
from ``w_0 = guidance`` with LOGO's settings (or, ``guidance_schedule="constant"``, stays
w_0). Both batches of the coupled pair are scored with the same D and weight, so the pair
stays coupled.

The labelled variants beside Algorithm 1 (docs/design.md §4), each off by default:
``optimizer="adam"`` (Adam's step on g_k), ``baseline`` (a learned b(s) subtracted from
eq. 9's reward-to-go, :class:`~htspg.advantages.StateBaseline`), the constant guidance
weight, and the run-level ``obs_norm`` (a location on standardized observations, whose
statistics this rule updates from the θ_k batch after each step).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import ClassVar

import numpy as np

from htspg.advantages import StateBaseline
from htspg.algorithms.base import (
    Algorithm,
    Array,
    Baseline,
    IterationStats,
    Sampler,
    State,
    norms,
)
from htspg.errors import HtspgError
from htspg.estimators import GradientEstimate
from htspg.guidance import STATE_KEYS, Guidance, GuidanceSettings, guidance_state
from htspg.params import (
    check_choice,
    check_interval,
    check_layers,
    check_nonnegative,
    check_positive,
)
from htspg.rollout import Batch

#: the steps of eq. 14 HT-SPG can take (``optimizer``)
OPTIMIZERS = ("sgd", "adam")
#: how the guidance weight w_k moves (``guidance_schedule``)
GUIDANCE_SCHEDULES = ("logo", "constant")


def htspg_direction(g_prev: Array, grad_now: Array, grad_prev: Array, beta: float) -> Array:
    """Eq. 13: g_k = (1-β) g_{k-1} + β ĝ(θ_k) + (1-β)(ĝ(θ_k) − ĝ(θ_{k-1})).

    ``grad_now`` is ∇̂J(θ_k, ξ_k(θ_k)) and ``grad_prev`` is ∇̂J(θ_{k-1}, ξ_k(θ_{k-1})).
    """
    return (1.0 - beta) * g_prev + beta * grad_now + (1.0 - beta) * (grad_now - grad_prev)


#: Adam's constants in the ``adam`` variant (torch.optim.Adam's defaults)
ADAM_BETA1, ADAM_BETA2, ADAM_EPS = 0.9, 0.999, 1e-8


def adam_direction(state: State, g: Array) -> tuple[Array, State]:
    """Adam's step direction m̂/(√v̂ + ε) for the tracked direction ``g`` (ascent), and the
    moments ``adam_m``, ``adam_v`` and step counts ``adam_t`` after it, per seed."""
    t = state["adam_t"] + 1.0
    m = ADAM_BETA1 * state["adam_m"] + (1.0 - ADAM_BETA1) * g
    v = ADAM_BETA2 * state["adam_v"] + (1.0 - ADAM_BETA2) * g * g
    m_hat = m / (1.0 - ADAM_BETA1 ** t[:, None])
    v_hat = v / (1.0 - ADAM_BETA2 ** t[:, None])
    return m_hat / (np.sqrt(v_hat) + ADAM_EPS), {"adam_m": m, "adam_v": v, "adam_t": t}


@dataclass
class HTSPG(Algorithm):
    """Heavy-Tailed Stochastic Policy Gradient (Algorithm 1, eq. 13–14).

        Each iteration draws B trajectories at θ_k and B at θ_{k-1}. By default the two batches
        share their randomness ξ_k — horizons, reset states and standardized action noise — so
        that the difference term is small when θ_k is close to θ_{k-1} (the argument after eq.
        15); ``independent_batches`` draws the second batch's reset states and action noise afresh,
    keeping the shared horizons T_k of Algorithm 1 line 2 (an ablation).
    """

    lr: float = 1e-5
    """step size η of eq. 14 (gradients scale like 1/σ², so η does too)"""
    beta: float = 0.2
    """tracking parameter β ∈ (0, 1] of eq. 13 (the paper's example: 0.2)"""
    independent_batches: bool = False
    """draw the batch at θ_{k-1} with its own reset states and action noise, the horizons
    T_k shared (an ablation)"""
    guidance: float = 0.0
    """w_0, the initial weight of the discriminator reward −log D(s, a) added to the reward,
    decayed by LOGO's δ schedule (0: no guidance term; needs demonstrations)"""
    optimizer: str = "sgd"
    """the step of eq. 14: sgd (θ += η g_k, Algorithm 1) or adam (θ += η m̂/(√v̂ + ε), Adam's
    moments of g_k with torch's β = 0.9, 0.999 and ε = 1e-8: a labelled variant, not the
    paper's algorithm)"""
    guidance_schedule: str = "logo"
    """how the guidance weight moves: logo (LOGO's δ schedule from w_0, which decays it
    whenever the batch return beats its recent mean) or constant (w_k = w_0 throughout: a
    labelled variant)"""
    baseline: bool = False
    """subtract a learned state-value baseline γ^{t/2} V_w(s_t) from eq. 9's reward-to-go, V_w
    refitted after each step on that step's θ_k batch, so a batch never trained the baseline
    it is corrected by (unbiased; a labelled variant)"""
    baseline_hidden: tuple[int, ...] = (64, 64)
    """hidden layers of the baseline's value network V_w (tanh)"""

    name: ClassVar[str] = "htspg"
    updates_observation_stats: ClassVar[bool] = True
    _guidance: Guidance | None = field(default=None, init=False, repr=False, compare=False)
    _baseline: StateBaseline | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_positive("lr", self.lr)
        check_interval("beta", self.beta, 0.0, 1.0, "(]")
        check_nonnegative("guidance", self.guidance, "no guidance term")
        check_choice("optimizer", self.optimizer, OPTIMIZERS)
        check_choice("guidance_schedule", self.guidance_schedule, GUIDANCE_SCHEDULES)
        check_layers("baseline_hidden", self.baseline_hidden)

    def needs_demonstrations(self) -> bool:
        """With a guidance term: its discriminator learns from the demonstrations."""
        return self.guidance > 0

    def initial_state(self, theta0: Array) -> State:
        """θ0, θ_{-1} = θ0 and g = 0; with guidance also w_0 and the guidance state (D is
        drawn on the first iteration)."""
        state = {
            "theta": theta0.copy(),
            "theta_prev": theta0.copy(),
            "tracking": np.zeros_like(theta0),
        }
        if self.guidance:
            state.update(guidance_state(GuidanceSettings(), len(theta0), "weight", self.guidance))
        if self.optimizer == "adam":
            moments = {"adam_m": np.zeros_like(theta0), "adam_v": np.zeros_like(theta0)}
            state.update(moments, adam_t=np.zeros(len(theta0)))
        if self.baseline:  # V_w's weights are drawn on the first iteration, once the task is known
            state["baseline"] = np.zeros((len(theta0), 0))
        return state

    def _state_baseline(self, sampler: Sampler) -> StateBaseline:
        """The baseline's value network for this run's task, built once."""
        if self._baseline is None:
            self._baseline = StateBaseline(sampler.task.obs_dim, self.baseline_hidden)
        return self._baseline

    def _guide(self, sampler: Sampler) -> Guidance:
        """The guidance of this run's task and demonstrations, built once."""
        if self._guidance is None:
            demos = sampler.demonstrations
            if demos is None:
                raise HtspgError("HT-SPG with guidance > 0 needs demonstrations")
            self._guidance = Guidance(GuidanceSettings(), sampler.task, demos.obs, demos.action)
        return self._guidance

    def guided_batches(
        self, state: State, sampler: Sampler, now: Batch, prev: Batch
    ) -> tuple[State, Batch, Batch]:
        """Add ``w_k·(−log D)`` to both batches' rewards; step D and the weight schedule."""
        guide = self._guide(sampler)
        new = {k: v.copy() for k, v in state.items()}
        guide.ensure_discriminator(new, sampler.rngs)
        average_return = now.per_seed(now.episode_return)
        rewards = {id(b): b.reward.copy() for b in (now, prev)}
        for s in range(len(new["theta"])):
            if self.guidance_schedule == "constant":
                weight = float(new["weight"][s])  # w_0, whatever the returns do
            else:
                weight = guide.schedule(new, s, "weight", float(average_return[s]))
            for b in (now, prev):
                steps = b.seed_slices()[s]
                pairs = guide.pairs(b.obs[steps], b.action[steps])
                rewards[id(b)][steps] += weight * guide.reward(new, s, pairs)
            steps = now.seed_slices()[s]
            guide.train_discriminator(new, s, guide.pairs(now.obs[steps], now.action[steps]))
            new["iteration"][s] += 1
        return new, replace(now, reward=rewards[id(now)]), replace(prev, reward=rewards[id(prev)])

    def estimates(
        self, state: State, sampler: Sampler, baseline: Baseline | None
    ) -> tuple[GradientEstimate, GradientEstimate, Batch, State]:
        """ĝ(θ_k) and ĝ(θ_{k-1}) from one pair of batches (eq. 9 and 15), the batch at θ_k as
        the estimate used it (its rewards guided, if guidance is on) and the guidance state."""
        xi = sampler.draw()
        xi_prev = sampler.redraw(xi) if self.independent_batches else xi
        if not self.guidance:
            now = sampler.estimate(state["theta"], xi, baseline)
            prev = sampler.estimate(state["theta_prev"], xi_prev, baseline)
            return now, prev, now.batch, {}
        now_batch = sampler.sample(state["theta"], xi)
        guided, now_batch_g, prev_batch_g = self.guided_batches(
            state, sampler, now_batch, sampler.sample(state["theta_prev"], xi_prev)
        )
        extra = {k: guided[k] for k in (*STATE_KEYS, "weight")}
        now = sampler.gradient(state["theta"], now_batch_g, baseline)
        prev = sampler.gradient(state["theta_prev"], prev_batch_g, baseline)
        now = GradientEstimate(now.grad, now_batch)  # curves report the task's reward
        return now, prev, now_batch_g, extra

    def iterate(self, state: State, sampler: Sampler) -> tuple[State, IterationStats]:
        """Two batches, the tracked direction of eq. 13, the step of eq. 14."""
        baseline, extra = None, {}
        if self.baseline:  # this iteration's b: fitted on earlier batches only
            network = self._state_baseline(sampler)
            weights = network.ensure(state["baseline"], sampler.rngs)
            baseline = network.bind(weights)
        now, prev, used, guided = self.estimates(state, sampler, baseline)
        extra.update(guided)
        g = htspg_direction(state["tracking"], now.grad, prev.grad, self.beta)
        stats = IterationStats(
            env_steps=now.batch.steps_per_seed() + prev.batch.steps_per_seed(),
            trajectories=np.full(len(g), 2 * sampler.batch_size),
            batch=now.batch,
            estimate_norm=norms(now.grad),
            direction_norm=norms(g),
        )
        step = g
        if self.optimizer == "adam":
            step, moments = adam_direction(state, g)
            extra.update(moments)
        if self.baseline:  # refitted after the gradient: the next iteration's b
            extra["baseline"] = network.fit(weights, used, sampler.gamma)
        # obs_norm: the θ_k batch joins the statistics, which both batches of the next pair
        # then share (no update moves them: their entries of g are 0); else θ as it is
        theta = sampler.observe(state["theta"] + self.lr * step, now.batch)
        theta_prev = sampler.observe(state["theta"], now.batch)
        return {"theta": theta, "theta_prev": theta_prev, "tracking": g, **extra}, stats
