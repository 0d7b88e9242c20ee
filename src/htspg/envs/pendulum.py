"""Sparse Pendulum (SPEC §1): Pendulum-v1 dynamics, reward 1 while within ±2° of upright."""

from __future__ import annotations

from typing import Any

import numpy as np

from htspg.envs.base import Array, BatchedTask, BatchedTaskEnv, Transition

MAX_SPEED = 8.0
MAX_TORQUE = 2.0
DT = 0.05
MASS = 1.0
LENGTH = 1.0


def angle_normalize(theta: Array) -> Array:
    """Map angles to [-π, π), as Pendulum-v1 does."""
    return ((theta + np.pi) % (2 * np.pi)) - np.pi


class SparsePendulum(BatchedTask):
    """State (θ, θ̇) with θ = 0 upright; observation [cos θ, sin θ, θ̇]; never terminates.

    The reward is 1 on a step whose angle before the step (where Pendulum-v1 takes its cost)
    is within ``angle_limit_deg`` of upright, and, if ``max_speed_reward`` is set, whose speed
    is at most that; else 0.
    """

    name = "pendulum"
    env_id = "htspg/SparsePendulum-v0"
    state_dim = 2
    observation_low = (-1.0, -1.0, -MAX_SPEED)
    observation_high = (1.0, 1.0, MAX_SPEED)
    action_low = (-MAX_TORQUE,)
    action_high = (MAX_TORQUE,)
    max_episode_steps = 200
    event_reduce = {"upright": "mean"}
    success_event = "upright"

    def __init__(
        self, g: float = 10.0, angle_limit_deg: float = 2.0, max_speed_reward: float | None = None
    ) -> None:
        if angle_limit_deg <= 0:
            raise ValueError(f"angle_limit_deg {angle_limit_deg} must be > 0")
        self.g = float(g)
        self.angle_limit_deg = float(angle_limit_deg)
        self.max_speed_reward = None if max_speed_reward is None else float(max_speed_reward)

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
        th, thdot = state[:, 0], state[:, 1]
        u = self.clip_action(action)[:, 0]
        upright = np.abs(angle_normalize(th)) <= np.deg2rad(self.angle_limit_deg)
        if self.max_speed_reward is not None:
            upright &= np.abs(thdot) <= self.max_speed_reward
        new_thdot = (
            thdot + (3 * self.g / (2 * LENGTH) * np.sin(th) + 3.0 / (MASS * LENGTH**2) * u) * DT
        )
        new_thdot = np.clip(new_thdot, -MAX_SPEED, MAX_SPEED)
        new_th = th + new_thdot * DT
        reward = upright.astype(np.float64)
        terminated = np.zeros(len(state), dtype=bool)
        return Transition(
            np.stack([new_th, new_thdot], axis=1), reward, terminated, {"upright": reward}
        )

    def config(self) -> dict[str, Any]:
        """The task's parameters."""
        return {
            "g": self.g,
            "angle_limit_deg": self.angle_limit_deg,
            "max_speed_reward": self.max_speed_reward,
        }


class SparsePendulumEnv(BatchedTaskEnv):
    """Gymnasium face of :class:`SparsePendulum`."""

    def __init__(
        self, g: float = 10.0, angle_limit_deg: float = 2.0, max_speed_reward: float | None = None
    ) -> None:
        super().__init__(SparsePendulum(g, angle_limit_deg, max_speed_reward))
