"""LOGO (Rengarajan et al., ICLR 2022): TRPO on the reward, then a step toward demonstrations.

Each iteration, per seed, following LOGO's code (``update_params`` and ``main_loop`` of
``logo/run_logo.py``; notes/baselines.md §3):

1. B fixed-horizon trajectories at θ_k (or chunks of B up to ``min_batch_steps``); δ_k from
   the schedule (:func:`delta_schedule`).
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

The discriminator sees the observation's first ``observed_dims`` entries (all by default;
LOGO's censored variant observes fewer) and the action as sent to the environment, i.e.
clipped to the action bounds: the demonstrations hold clipped actions, and a heavy-tailed
policy's unclipped samples would otherwise separate the two sets by magnitude alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from htspg.advantages import ValueFunction
from htspg.algorithms.base import Array, IterationStats, Sampler, State
from htspg.algorithms.trpo import TRPO, SeedBatch
from htspg.discriminator import AdamState, Discriminator, adam_step
from htspg.envs.base import BatchedTask
from htspg.errors import HtspgError


def delta_schedule(
    delta: float,
    history: Array,
    iteration: int,
    average_return: float,
    *,
    warmup: int = 50,
    decay: float = 0.95,
    floor: float = 5e-7,
) -> tuple[float, Array]:
    """δ for iteration ``iteration`` (0-based) and the updated return history (LOGO's
    ``main_loop``).

    After ``warmup`` iterations, δ ← max(floor, decay·δ) whenever the mean of the recent
    training average returns is below this iteration's; then this iteration's return joins the
    history. ``history`` is a fixed-length window, oldest first, NaN where empty; it starts
    as ``[0, NaN, …]``, as LOGO's ``deque([0], maxlen=10)``.
    """
    if iteration > warmup and np.nanmean(history) < average_return:
        delta = max(floor, delta * decay)
    history = history.copy()
    empty = np.flatnonzero(np.isnan(history))
    if empty.size:
        history[empty[0]] = average_return
    else:
        history = np.append(history[1:], average_return)
    return delta, history


def initial_history(window: int) -> Array:
    """The return history before the first iteration: ``[0, NaN, …]`` of length ``window``."""
    history = np.full(window, np.nan)
    history[0] = 0.0
    return history


@dataclass
class LOGO(TRPO):
    """Learning Online with Guidance Offline: TRPO plus a discriminator-reward guidance step.

    Attributes (besides TRPO's):
        delta0: δ_0, the guidance step's initial KL bound.
        delta_floor: the smallest δ the decay reaches.
        delta_off: the guidance step is taken only while δ exceeds this.
        decay: δ's geometric decay factor.
        warmup: iterations K_δ before δ may decay.
        window: how many recent average returns the schedule compares with.
        discriminator_hidden: hidden layers of D.
        discriminator_lr: Adam's step size for D.
        demos: the demonstrations file (empty: the packaged Sparse Hopper demonstrations).
        observed_dims: observation entries D sees (0: all).
    """

    delta0: float = 0.01
    delta_floor: float = 5e-7
    delta_off: float = 6e-7
    decay: float = 0.95
    warmup: int = 50
    window: int = 10
    discriminator_hidden: tuple[int, ...] = (128, 128)
    discriminator_lr: float = 3e-4
    demos: str = ""
    observed_dims: int = 0
    name: str = "logo"
    _demo_pairs: Array | None = field(default=None, init=False, repr=False, compare=False)

    def initial_state(self, theta0: Array) -> State:
        """θ0, δ0 and the return history; the networks are drawn on the first iteration."""
        seeds = len(theta0)
        empty = np.zeros((seeds, 0))
        return {
            "theta": theta0.copy(),
            "value": empty,
            "guide_value": empty,
            "disc": empty,
            "disc_m": empty,
            "disc_v": empty,
            "disc_step": np.zeros(seeds),
            "delta": np.full(seeds, self.delta0),
            "history": np.tile(initial_history(self.window), (seeds, 1)),
            "iteration": np.zeros(seeds),
        }

    def demonstration_pairs(self, task: BatchedTask) -> Array:
        """The demonstrations' (observed state, action) rows, loaded once."""
        if self._demo_pairs is None:
            from htspg.demos import DEFAULT_PATH, Demonstrations

            demos = Demonstrations.load(self.demos or DEFAULT_PATH)
            if demos.obs.shape[1] != task.obs_dim or demos.action.shape[1] != task.act_dim:
                raise HtspgError(
                    f"demonstrations {self.demos or DEFAULT_PATH} have observations of "
                    f"{demos.obs.shape[1]} and actions of {demos.action.shape[1]} entries; "
                    f"task {task.name} has {task.obs_dim} and {task.act_dim}"
                )
            observed = self.observed_dims or task.obs_dim
            action = task.clip_action(demos.action)
            self._demo_pairs = np.concatenate([demos.obs[:, :observed], action], axis=1)
        return self._demo_pairs

    def discriminator(self, task: BatchedTask) -> Discriminator:
        """D over (observed state, action) rows."""
        return Discriminator(
            (self.observed_dims or task.obs_dim) + task.act_dim, self.discriminator_hidden
        )

    def _policy_pairs(self, task: BatchedTask, data: SeedBatch) -> Array:
        observed = self.observed_dims or task.obs_dim
        return np.concatenate([data.obs[:, :observed], task.clip_action(data.action)], axis=1)

    def _initialize(
        self, state: State, sampler: Sampler, vf: ValueFunction, disc: Discriminator
    ) -> State:
        """The state with its networks drawn from each seed's generator, if not yet there."""
        if state["value"].shape[1]:
            return state
        value, guide, weights = [], [], []
        for rng in sampler.rngs:
            value.append(vf.initial_params(rng))
            guide.append(vf.initial_params(rng))
            weights.append(disc.initial_params(rng))
        weights_arr = np.stack(weights)
        return {
            **state,
            "value": np.stack(value),
            "guide_value": np.stack(guide),
            "disc": weights_arr,
            "disc_m": np.zeros_like(weights_arr),
            "disc_v": np.zeros_like(weights_arr),
        }

    def iterate(self, state: State, sampler: Sampler) -> tuple[State, IterationStats]:
        """Sample; δ schedule; discriminator step; improvement step; guidance step."""
        task, policy = sampler.task, sampler.policy
        vf, disc = self.value_function(sampler), self.discriminator(task)
        demo_pairs = self.demonstration_pairs(task)
        new = {k: v.copy() for k, v in self._initialize(state, sampler, vf, disc).items()}
        theta = state["theta"]
        batch, seeds_data = self.draw_batch(theta, sampler)
        average_return = [float(np.mean(d.episode_return)) for d in seeds_data]
        grad_norm = np.zeros(len(theta))
        for s, data in enumerate(seeds_data):
            delta, new["history"][s] = delta_schedule(
                float(new["delta"][s]),
                new["history"][s],
                int(new["iteration"][s]),
                float(average_return[s]),
                warmup=self.warmup,
                decay=self.decay,
                floor=self.delta_floor,
            )
            new["delta"][s] = delta
            pairs = self._policy_pairs(task, data)
            guidance = disc.guidance_reward(new["disc"][s], pairs)
            advantage, returns = self.advantages(vf, new["value"][s], data, data.reward)
            guide_advantage, guide_returns = self.advantages(
                vf, new["guide_value"][s], data, guidance
            )
            rows = np.zeros(len(data.obs), dtype=np.int64)
            with torch.no_grad():
                old_log_prob = policy.log_prob(
                    torch.from_numpy(theta[s])[None],
                    torch.from_numpy(data.obs),
                    torch.from_numpy(data.action),
                    rows,
                ).numpy()
            _, d_grad = disc.loss_and_grad(new["disc"][s], pairs, demo_pairs)
            adam = AdamState(new["disc_m"][s], new["disc_v"][s], int(new["disc_step"][s]))
            new["disc"][s], adam = adam_step(new["disc"][s], d_grad, adam, self.discriminator_lr)
            new["disc_m"][s], new["disc_v"][s], new["disc_step"][s] = adam.m, adam.v, adam.step
            new["value"][s] = vf.fit(
                new["value"][s], data.obs, returns, self.value_iterations, self.value_l2
            )
            improved = self.policy_step(sampler, theta[s], data, advantage, self.max_kl)
            grad_norm[s] = improved.gradient_norm
            new["theta"][s] = improved.theta
            if delta > self.delta_off:
                new["guide_value"][s] = vf.fit(
                    new["guide_value"][s],
                    data.obs,
                    guide_returns,
                    self.value_iterations,
                    self.value_l2,
                )
                guided = self.policy_step(
                    sampler, improved.theta, data, guide_advantage, delta, old_log_prob
                )
                new["theta"][s] = guided.theta
            new["iteration"][s] += 1
        stats = IterationStats(
            env_steps=np.array([d.steps for d in seeds_data], dtype=np.int64),
            trajectories=np.array([len(d.lengths) for d in seeds_data], dtype=np.int64),
            batch=batch,
            estimate_norm=grad_norm,
            direction_norm=np.linalg.norm(new["theta"] - theta, axis=1),
        )
        return new, stats
