"""Guidance by demonstrations (LOGO, Rengarajan et al. 2022), shared by LOGO and HT-SPG.

A discriminator D(s, a) (:mod:`htspg.discriminator`) learns to tell the policy's (state,
action) pairs (label 1) from the demonstrations' (label 0), one Adam step an iteration; its
reward ``−log D(s, a)`` is large where the policy acts like the demonstrator. LOGO takes a
trust-region step of size δ_k on it; HT-SPG with demonstrations adds it to the environment
reward with weight w_k. Both δ_k and w_k follow LOGO's schedule (:func:`delta_schedule`).

D sees the observation's first ``observed_dims`` entries (all by default; LOGO's censored
variant observes fewer) and the action as sent to the environment, i.e. clipped to the action
bounds: the demonstrations hold clipped actions, and a heavy-tailed policy's unclipped samples
would otherwise separate the two sets by magnitude alone.

Everything that changes lives in the algorithm's state arrays (one row per seed: the
discriminator's weights, Adam's moments and step, the schedule's return history and the
iteration count), so it is checkpointed with the rest; :class:`Guidance` holds only what is
fixed — the settings, the network's shape and the demonstration pairs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from htspg.discriminator import AdamState, Discriminator, adam_step
from htspg.envs.base import BatchedTask
from htspg.params import check_integer, check_layers, check_positive

Array = NDArray[np.float64]
State = dict[str, Array]

#: the state keys guidance keeps, besides the schedule's own value (δ or w)
STATE_KEYS = ("disc", "disc_m", "disc_v", "disc_step", "history", "iteration")


def delta_schedule(
    delta: float,
    history: Array,
    iteration: int,
    average_return: float,
    settings: GuidanceSettings | None = None,
) -> tuple[float, Array]:
    """δ for iteration ``iteration`` (0-based) and the updated return history (LOGO's
    ``main_loop``), with the warm-up, decay and floor of ``settings`` (default: LOGO's).

    After ``warmup`` iterations, δ ← max(delta_floor, decay·δ) whenever the mean of the recent
    training average returns is below this iteration's; then this iteration's return joins the
    history. ``history`` is a fixed-length window, oldest first, NaN where empty; it starts
    as ``[0, NaN, …]``, as LOGO's ``deque([0], maxlen=10)``.
    """
    s = GuidanceSettings() if settings is None else settings
    if iteration > s.warmup and np.nanmean(history) < average_return:
        delta = max(s.delta_floor, delta * s.decay)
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
class GuidanceSettings:
    """The discriminator's and the schedule's settings (the values of LOGO's code)."""

    delta_floor: float = 5e-7
    """the smallest value the schedule's decay reaches"""
    decay: float = 0.95
    """the schedule's geometric decay factor"""
    warmup: int = 50
    """iterations K_δ before the schedule may decay"""
    window: int = 10
    """how many recent average returns the schedule compares with"""
    discriminator_hidden: tuple[int, ...] = (128, 128)
    """hidden layers of the discriminator D (tanh)"""
    discriminator_lr: float = 3e-4
    """Adam's step size for D"""
    observed_dims: int = 0
    """observation entries D sees (0: all)"""

    def __post_init__(self) -> None:
        check_positive("delta_floor", self.delta_floor)
        check_positive("decay", self.decay)
        check_integer("warmup", self.warmup, 0)
        check_integer("window", self.window, 1)
        check_layers("discriminator_hidden", self.discriminator_hidden)
        check_positive("discriminator_lr", self.discriminator_lr)
        check_integer("observed_dims", self.observed_dims, 0)

    def guidance_settings(self) -> GuidanceSettings:
        """These settings alone (a subclass such as LOGO carries them among its own)."""
        return GuidanceSettings(
            **{name: getattr(self, name) for name in GuidanceSettings.__dataclass_fields__}
        )


def guidance_state(settings: GuidanceSettings, seeds: int, key: str, value: float) -> State:
    """The guidance part of an algorithm's state before the first iteration: the schedule
    ``key`` at ``value`` for every seed, D not drawn yet (its weights come from each seed's
    training stream on the first iteration, when the task is known)."""
    empty = np.zeros((seeds, 0))
    return {
        "disc": empty,
        "disc_m": empty,
        "disc_v": empty,
        "disc_step": np.zeros(seeds),
        key: np.full(seeds, value),
        "history": np.tile(initial_history(settings.window), (seeds, 1)),
        "iteration": np.zeros(seeds),
    }


class Guidance:
    """The discriminator, the demonstration pairs and the schedule, for one task.

    Args:
        settings: the discriminator's and the schedule's settings.
        task: the task (its observation and action sizes and bounds).
        demo_obs: the demonstrations' observations ``[N, obs_dim]``.
        demo_action: the actions the demonstrator sent to the environment ``[N, act_dim]``.
    """

    def __init__(
        self, settings: GuidanceSettings, task: BatchedTask, demo_obs: Array, demo_action: Array
    ) -> None:
        self.settings = settings
        self.task = task
        self.observed = settings.observed_dims or task.obs_dim
        self.discriminator = Discriminator(
            self.observed + task.act_dim, settings.discriminator_hidden
        )
        self.demo_pairs = self.pairs(demo_obs, demo_action)

    def pairs(self, obs: Array, action: Array) -> Array:
        """The (observed state, clipped action) rows D sees."""
        return np.concatenate([obs[:, : self.observed], self.task.clip_action(action)], axis=1)

    def ensure_discriminator(self, state: State, rngs: list[np.random.Generator]) -> None:
        """Draw D's weights from each seed's generator, in place, if not drawn yet."""
        if state["disc"].shape[1]:
            return
        weights = np.stack([self.discriminator.initial_params(rng) for rng in rngs])
        state.update(disc=weights, disc_m=np.zeros_like(weights), disc_v=np.zeros_like(weights))

    def schedule(self, state: State, seed: int, key: str, average_return: float) -> float:
        """Advance seed ``seed``'s schedule ``key`` by one iteration, in place; its new value."""
        value, state["history"][seed] = delta_schedule(
            float(state[key][seed]),
            state["history"][seed],
            int(state["iteration"][seed]),
            average_return,
            self.settings,
        )
        state[key][seed] = value
        return value

    def reward(self, state: State, seed: int, pairs: Array) -> Array:
        """``−log D(s, a)`` of each row under seed ``seed``'s discriminator."""
        return self.discriminator.guidance_reward(state["disc"][seed], pairs)

    def train_discriminator(self, state: State, seed: int, policy_pairs: Array) -> None:
        """One Adam step of seed ``seed``'s D on its policy's pairs vs the demonstrations'."""
        _, grad = self.discriminator.loss_and_grad(
            state["disc"][seed], policy_pairs, self.demo_pairs
        )
        adam = AdamState(
            state["disc_m"][seed], state["disc_v"][seed], int(state["disc_step"][seed])
        )
        state["disc"][seed], adam = adam_step(
            state["disc"][seed], grad, adam, self.settings.discriminator_lr
        )
        state["disc_m"][seed], state["disc_v"][seed], state["disc_step"][seed] = (
            adam.m,
            adam.v,
            adam.step,
        )


__all__ = [
    "STATE_KEYS",
    "Guidance",
    "GuidanceSettings",
    "delta_schedule",
    "guidance_state",
    "initial_history",
]
