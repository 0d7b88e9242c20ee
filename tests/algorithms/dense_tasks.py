"""A small dense-reward task for learning tests of the trust-region baselines."""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np

from htspg.envs.base import Array, BatchedTask, Transition


class DenseReach(BatchedTask):
    """A point in the plane steered to the origin: ``p' = p + 0.1 clip(a, -1, 1)``, reward
    ``−‖p'‖`` every step, start ``p ~ U(-1, 1)²``, 50 steps, never terminates.

    A policy centred on the zero action earns about −40 an episode; heading straight for the
    origin earns about −5. ``near`` is the fraction of steps within 0.1 of the origin.
    """

    name = "dense-reach"
    env_id = "test/DenseReach-v0"
    state_dim = 2
    observation_low = (-np.inf, -np.inf)
    observation_high = (np.inf, np.inf)
    action_low = (-1.0, -1.0)
    action_high = (1.0, 1.0)
    max_episode_steps = 50
    event_reduce: ClassVar[dict[str, Literal["any", "mean", "sum"]]] = {"near": "mean"}
    success_event = "near"

    def initial_state(self, rng: np.random.Generator, n: int) -> Array:
        """Uniform on the square [-1, 1]²."""
        return rng.uniform(-1.0, 1.0, size=(n, 2))

    def step(self, state: Array, action: Array) -> Transition:
        """Move by a tenth of the clipped action; pay minus the distance to the origin."""
        next_state = state + 0.1 * self.clip_action(action)
        distance = np.linalg.norm(next_state, axis=1)
        near = (distance < 0.1).astype(np.float64)
        return Transition(next_state, -distance, np.zeros(len(state), dtype=bool), {"near": near})
