"""HT-SPG, Algorithm 1: momentum-based gradient tracking over coupled trajectory pairs.

With ``guidance > 0`` (HT-SPG with demonstrations), the return of the eq. 9 estimator gets a
LOGO-style guidance term: each step's reward becomes ``r + w_k·(−log D(s, a))``, D a
discriminator trained as LOGO's (one Adam step an iteration, batch pairs labelled 1,
demonstration pairs 0), and the weight w_k follows LOGO's δ schedule from ``w_0 = guidance``
(:func:`~htspg.algorithms.logo.delta_schedule`). Both batches of the coupled pair are scored
with the same D and weight, so the pair stays coupled.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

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
from htspg.algorithms.logo import LOGO, delta_schedule, initial_history
from htspg.discriminator import AdamState, adam_step
from htspg.estimators import GradientEstimate, random_horizon_gradient
from htspg.rollout import Batch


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
        guidance: w_0, the initial weight of the discriminator reward (0: no guidance).
        demos: the demonstrations file of the guidance term (empty: the packaged ones).
    """

    lr: float
    beta: float = 0.2
    independent_batches: bool = False
    guidance: float = 0.0
    demos: str = ""
    name: str = "htspg"
    _logo: LOGO | None = field(default=None, init=False, repr=False, compare=False)

    def initial_state(self, theta0: Array) -> State:
        """θ0, θ_{-1} = θ0 and g = 0; with guidance also w_0, D (drawn on the first
        iteration), its Adam moments and LOGO's return history."""
        state = {
            "theta": theta0.copy(),
            "theta_prev": theta0.copy(),
            "tracking": np.zeros_like(theta0),
        }
        if self.guidance:
            seeds = len(theta0)
            empty = np.zeros((seeds, 0))
            guide = self._guide()
            state.update(
                disc=empty,
                disc_m=empty,
                disc_v=empty,
                disc_step=np.zeros(seeds),
                weight=np.full(seeds, self.guidance),
                history=np.tile(initial_history(guide.window), (seeds, 1)),
                iteration=np.zeros(seeds),
            )
        return state

    def _guide(self) -> LOGO:
        """The LOGO object whose discriminator, demonstrations and schedule are reused."""
        if self._logo is None:
            self._logo = LOGO(demos=self.demos, delta0=self.guidance)
        return self._logo

    def _estimate(self, sampler: Sampler, theta: Array, batch: Batch) -> GradientEstimate:
        grad = random_horizon_gradient(sampler.policy, theta, batch, sampler.gamma)
        check_finite("gradient estimate", grad)
        return GradientEstimate(grad, batch)

    def guided_batches(
        self, state: State, sampler: Sampler, now: Batch, prev: Batch
    ) -> tuple[State, Batch, Batch]:
        """Add ``w_k·(−log D)`` to both batches' rewards; step D and the weight schedule."""
        guide, task = self._guide(), sampler.task
        disc = guide.discriminator(task)
        demo_pairs = guide.demonstration_pairs(task)
        new = {k: v.copy() for k, v in state.items()}
        if not new["disc"].shape[1]:
            weights = np.stack([disc.initial_params(rng) for rng in sampler.rngs])
            new.update(disc=weights, disc_m=np.zeros_like(weights), disc_v=np.zeros_like(weights))
        average_return = now.per_seed(now.episode_return)
        rewards = {id(b): b.reward.copy() for b in (now, prev)}
        for s in range(len(new["theta"])):
            weight, new["history"][s] = delta_schedule(
                float(new["weight"][s]),
                new["history"][s],
                int(new["iteration"][s]),
                float(average_return[s]),
                warmup=guide.warmup,
                decay=guide.decay,
                floor=guide.delta_floor,
            )
            new["weight"][s] = weight
            for b in (now, prev):
                steps = b.seed_slices()[s]
                pairs = np.concatenate([b.obs[steps], task.clip_action(b.action[steps])], axis=1)
                rewards[id(b)][steps] += weight * disc.guidance_reward(new["disc"][s], pairs)
            steps = now.seed_slices()[s]
            pairs = np.concatenate([now.obs[steps], task.clip_action(now.action[steps])], axis=1)
            _, d_grad = disc.loss_and_grad(new["disc"][s], pairs, demo_pairs)
            adam = AdamState(new["disc_m"][s], new["disc_v"][s], int(new["disc_step"][s]))
            new["disc"][s], adam = adam_step(new["disc"][s], d_grad, adam, guide.discriminator_lr)
            new["disc_m"][s], new["disc_v"][s], new["disc_step"][s] = adam.m, adam.v, adam.step
            new["iteration"][s] += 1
        return new, replace(now, reward=rewards[id(now)]), replace(prev, reward=rewards[id(prev)])

    def iterate(self, state: State, sampler: Sampler) -> tuple[State, IterationStats]:
        """Two batches, the tracked direction of eq. 13, the step of eq. 14."""
        xi = sampler.draw()
        xi_prev = sampler.draw() if self.independent_batches else xi
        extra: State = {}
        if self.guidance:
            now_batch = sampler.sample(state["theta"], xi)
            guided, now_batch_g, prev_batch_g = self.guided_batches(
                state, sampler, now_batch, sampler.sample(state["theta_prev"], xi_prev)
            )
            own = ("theta", "theta_prev", "tracking")
            extra = {k: v for k, v in guided.items() if k not in own}
            now = self._estimate(sampler, state["theta"], now_batch_g)
            prev = self._estimate(sampler, state["theta_prev"], prev_batch_g)
            now = GradientEstimate(now.grad, now_batch)  # curves report the task's reward
        else:
            now = sampler.estimate(state["theta"], xi)
            prev = sampler.estimate(state["theta_prev"], xi_prev)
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
            **extra,
        }
        return new_state, stats
