"""Gymnasium's MountainCarContinuous-v0 as a batched task: the same dynamics, reward and
999-step limit, written once over arrays of N copies.

The one difference from calling Gymnasium's environment directly is where actions are
clipped: Gymnasium clips the force to [-1, 1] but charges ``0.1·a²`` on the action as given;
here the action is clipped first, as every Stable-Baselines3 agent does before it calls
``env.step``, so a heavy-tailed sample of 10³ costs what the clipped push of 1 costs instead of
10⁵. Within the bounds the two agree to float32 rounding, not bit for bit: each step's
observation within 10⁻⁶ and the same rewards and episode ends
(``tests/envs/test_gym_mountain_car.py`` checks it against Gymnasium's own environment;
``benchmarks/mcc_parity.py`` measures how far the states drift apart over whole episodes).
Gymnasium keeps the state in float32; so does :meth:`GymMountainCar.step` (it rounds the
next state to float32), so that both forms see the same positions at the goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from htspg.envs.base import Array, BatchedTask, BatchedTaskEnv, Transition, float_field
from htspg.envs.drawing import AGENT, GOAL, TRACK, Canvas

MIN_POSITION = -1.2
MAX_POSITION = 0.6
MAX_SPEED = 0.07
GOAL_POSITION = 0.45
POWER = 0.0015
GOAL_REWARD = 100.0
ACTION_COST = 0.1
#: the Gymnasium id of the environment this task batches
GYMNASIUM_ID = "MountainCarContinuous-v0"


@dataclass(frozen=True)
class GymMountainCarParams:
    """The parameters of :class:`GymMountainCar`: Gymnasium's own keyword argument."""

    goal_velocity: float = 0.0
    """the least velocity at the flag that ends the episode (Gymnasium's ``goal_velocity``)"""

    def __post_init__(self) -> None:
        if not abs(float_field(self, "goal_velocity")) <= MAX_SPEED:
            raise ValueError(f"goal_velocity {self.goal_velocity} must lie in [-0.07, 0.07]")


class GymMountainCar(BatchedTask):
    """State (position, velocity), observed as is; the action is a force in [-1, 1].

    ``v' = clip(v + 0.0015 a − 0.0025 cos 3x, ±0.07)``, ``x' = clip(x + v', −1.2, 0.6)`` (the
    velocity zeroed at the left wall); done with 100 once ``x' ≥ 0.45`` and
    ``v' ≥ goal_velocity`` (0); every step pays ``−0.1 a²`` on the clipped action.
    Episodes start at ``x ~ U(−0.6, −0.4)``, ``v = 0``, and last at most
    999 steps, as in Gymnasium's ``MountainCarContinuous-v0``.
    """

    name = "mcc"
    env_id = "htspg/MountainCarContinuous-v0"
    entry_point = "htspg.envs.gym_mountain_car:GymMountainCarEnv"
    Params = GymMountainCarParams
    params: GymMountainCarParams
    state_dim = 2
    observation_low = (MIN_POSITION, -MAX_SPEED)
    observation_high = (MAX_POSITION, MAX_SPEED)
    action_low = (-1.0,)
    action_high = (1.0,)
    max_episode_steps = 999
    event_reduce = {"flag": "any"}
    success_event = "flag"
    title = "MountainCarContinuous-v0"
    success_label = "success rate (flag reached)"
    budget = 100_000
    #: the environment the SB3 peers train on: Gymnasium's own, exactly as it ships
    train_env_id = GYMNASIUM_ID
    config_extras = {"dynamics": f"Gymnasium {GYMNASIUM_ID}, actions clipped to [-1, 1]"}
    defaults = {"sigma": 0.5, "batch_size": 4, "location": "mlp", "lr": 1e-4}

    def initial_state(self, rng: np.random.Generator, n: int) -> Array:
        """x ~ U(−0.6, −0.4), v = 0: Gymnasium's reset."""
        return np.stack([rng.uniform(-0.6, -0.4, size=n), np.zeros(n)], axis=1)

    def step(self, state: Array, action: Array) -> Transition:
        """Gymnasium's step on the clipped force; the next state rounded to float32."""
        force = self.clip_action(action)[:, 0].astype(np.float32).astype(np.float64)
        x, v = state[:, 0], state[:, 1]
        v = np.clip(v + force * POWER - 0.0025 * np.cos(3 * x), -MAX_SPEED, MAX_SPEED)
        x = np.clip(x + v, MIN_POSITION, MAX_POSITION)
        v = np.where((x == MIN_POSITION) & (v < 0), 0.0, v)
        next_state = np.stack([x, v], axis=1).astype(np.float32).astype(np.float64)
        done = (next_state[:, 0] >= GOAL_POSITION) & (next_state[:, 1] >= self.params.goal_velocity)
        reward = GOAL_REWARD * done - ACTION_COST * force**2
        return Transition(next_state, reward, done, {"flag": done.astype(np.float64)})

    def frame(self, state: Array) -> NDArray[np.uint8]:
        """The hill over [-1.2, 0.6], the flag at x = 0.45 and the car."""
        canvas = Canvas((MIN_POSITION, MAX_POSITION), (0.0, 1.15))
        x = np.linspace(MIN_POSITION, MAX_POSITION, 300)
        canvas.curve(x, hill(x), TRACK)
        top = float(hill(np.array(GOAL_POSITION)))
        canvas.curve([GOAL_POSITION, GOAL_POSITION], [top, top + 0.12], TRACK, thickness=2)
        canvas.disc(GOAL_POSITION, top + 0.12, 6, GOAL)
        position = float(state[0])
        canvas.disc(position, float(hill(np.array(position))), 8, AGENT)
        return canvas.pixels


def hill(x: Array) -> Array:
    """The track's height at x, as Gymnasium draws it: 0.45 sin 3x + 0.55."""
    return np.sin(3 * x) * 0.45 + 0.55


class GymMountainCarEnv(BatchedTaskEnv):
    """Gymnasium face of :class:`GymMountainCar` (``gymnasium.make(GymMountainCar.env_id)``)."""

    task_class = GymMountainCar
