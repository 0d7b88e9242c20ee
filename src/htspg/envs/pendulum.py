"""Sparse Pendulum (docs/design.md §1): Pendulum-v1 dynamics, reward 1 while within ±2° of
upright."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from htspg.envs.base import Array, BatchedTaskEnv, SparseTask1D, Transition, compilable, float_field
from htspg.envs.drawing import AGENT, BAND, HEIGHT, TRACK, WIDTH, Canvas

MAX_SPEED = 8.0
MAX_TORQUE = 2.0
DT = 0.05
MASS = 1.0
LENGTH = 1.0


@compilable
def angle_normalize(theta: Array) -> Array:
    """Map angles to [-π, π), as Pendulum-v1 does."""
    return ((theta + np.pi) % (2 * np.pi)) - np.pi


@compilable
def transition(
    th: Array, thdot: Array, u: Array, g: float, angle_limit: float, max_speed_reward: float
) -> tuple[Array, Array, Array]:
    """Pendulum-v1's semi-implicit Euler step of angles ``th``, speeds ``thdot`` under clipped
    torques ``u``: ``(θ', θ̇', reward)``; ``angle_limit`` in radians.

    Elementwise on arrays (the batched step) and on scalars (the compiled row step), so the
    dynamics are written once. The reward looks at the state before the step, where
    Pendulum-v1 takes its cost.
    """
    upright = (np.abs(angle_normalize(th)) <= angle_limit) & (np.abs(thdot) <= max_speed_reward)
    new_thdot = thdot + (3 * g / (2 * LENGTH) * np.sin(th) + 3.0 / (MASS * LENGTH**2) * u) * DT
    new_thdot = np.minimum(np.maximum(new_thdot, -MAX_SPEED), MAX_SPEED)
    return th + new_thdot * DT, new_thdot, 1.0 * upright


def step_row(
    state: Array, action: Array, params: Array, next_state: Array, outcome: Array
) -> None:
    """:func:`transition` of one copy, in the compiled rollout's row form (htspg.compiled);
    ``params`` holds g, the angle limit in radians and the speed limit (∞: none);
    ``outcome`` gets the reward, termination (never) and the upright event."""
    next_state[0], next_state[1], reward = transition(
        state[0], state[1], action[0], params[0], params[1], params[2]
    )
    outcome[0], outcome[1], outcome[2] = reward, 0.0, reward


def observe_row(state: Array, obs: Array) -> None:
    """[cos θ, sin θ, θ̇] of one copy, in the compiled rollout's row form."""
    obs[0], obs[1], obs[2] = np.cos(state[0]), np.sin(state[0]), state[1]


@dataclass(frozen=True)
class SparsePendulumParams:
    """The parameters of :class:`SparsePendulum`."""

    g: float = 10.0
    """Gravity, as Pendulum-v1's ``g`` (default 10.0)."""
    angle_limit_deg: float = 2.0
    """A step pays 1 when the angle before it is within this many degrees of upright; > 0."""
    max_speed_reward: float | None = None
    """If set, a paying step also needs |θ̇| at most this; None: no speed condition."""

    def __post_init__(self) -> None:
        float_field(self, "g")
        angle_limit_deg = float_field(self, "angle_limit_deg")
        if self.max_speed_reward is not None:
            float_field(self, "max_speed_reward")
        if angle_limit_deg <= 0:
            raise ValueError(f"angle_limit_deg {angle_limit_deg} must be > 0")


class SparsePendulum(SparseTask1D):
    """State (θ, θ̇) with θ = 0 upright; observation [cos θ, sin θ, θ̇]; never terminates.

    The reward is 1 on a step whose angle before the step (where Pendulum-v1 takes its cost)
    is within ``angle_limit_deg`` of upright, and, if ``max_speed_reward`` is set, whose speed
    is at most that; else 0.
    """

    name = "pendulum"
    env_id = "htspg/SparsePendulum-v0"
    entry_point = "htspg.envs.pendulum:SparsePendulumEnv"
    Params = SparsePendulumParams
    params: SparsePendulumParams
    state_dim = 2
    observation_low = (-1.0, -1.0, -MAX_SPEED)
    observation_high = (1.0, 1.0, MAX_SPEED)
    action_low = (-MAX_TORQUE,)
    action_high = (MAX_TORQUE,)
    max_episode_steps = 200
    event_reduce = {"upright": "mean"}
    success_event = "upright"
    title = "Sparse Pendulum"
    success_label = "fraction of steps upright (±2°)"
    defaults = {"sigma": 0.5, "batch_size": 16, "iterations": 200, "lr": 1e-3, "location": "mlp"}
    step_row = staticmethod(step_row)
    observe_row = staticmethod(observe_row)

    def initial_state(self, rng: np.random.Generator, n: int) -> Array:
        """θ ~ U(-π, π), θ̇ ~ U(-1, 1): the same draw as Pendulum-v1's reset."""
        high = np.array([np.pi, 1.0])
        return rng.uniform(low=-high, high=high, size=(n, 2))

    def observe(self, state: Array) -> Array:
        """[cos θ, sin θ, θ̇]."""
        th, thdot = state[:, 0], state[:, 1]
        return np.stack([np.cos(th), np.sin(th), thdot], axis=1)

    def step(self, state: Array, action: Array) -> Transition:
        """Pendulum-v1's semi-implicit Euler step; the reward looks at the angle before it."""
        g, angle_limit, max_speed = self.row_params()
        u = self.clip_action(action)[:, 0]
        new_th, new_thdot, reward = transition(
            state[:, 0], state[:, 1], u, g, angle_limit, max_speed
        )
        terminated = np.zeros(len(state), dtype=bool)
        return Transition(
            np.stack([new_th, new_thdot], axis=1), reward, terminated, {"upright": reward}
        )

    def frame(self, state: Array) -> NDArray[np.uint8]:
        """The pendulum from its pivot, θ = 0 pointing up (drawn as Gymnasium draws
        Pendulum-v1), over the band of angles that pay (±``angle_limit_deg``)."""
        margin, reach = 24, 1.25
        # the same scale on both axes: the wider frame shows more x
        wide = reach * (WIDTH - 2 * margin) / (HEIGHT - 2 * margin)
        canvas = Canvas((-wide, wide), (-reach, reach), margin)
        limit = np.deg2rad(self.params.angle_limit_deg)
        for angle in np.linspace(-limit, limit, 9):
            canvas.curve([0.0, -np.sin(angle)], [0.0, np.cos(angle)], BAND, thickness=5)
        th = float(state[0])
        canvas.curve([0.0, -LENGTH * np.sin(th)], [0.0, LENGTH * np.cos(th)], TRACK, thickness=7)
        canvas.disc(-LENGTH * np.sin(th), LENGTH * np.cos(th), 9, AGENT)
        canvas.disc(0.0, 0.0, 5, TRACK)
        return canvas.pixels

    def row_params(self) -> Array:
        """The parameters :func:`transition` reads: g, the angle limit in radians and the
        speed limit of a paying step (∞ when there is none)."""
        p = self.params
        max_speed = np.inf if p.max_speed_reward is None else p.max_speed_reward
        return np.array([p.g, np.deg2rad(p.angle_limit_deg), max_speed])


class SparsePendulumEnv(BatchedTaskEnv):
    """Gymnasium face of :class:`SparsePendulum`; kwargs are its parameters."""

    task_class = SparsePendulum
