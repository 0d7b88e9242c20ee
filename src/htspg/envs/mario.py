"""1D Mario (SPEC §1): walk left from s0 = 0.9 and collect the coin at s = 0."""

from __future__ import annotations

from typing import Any

import numpy as np

from htspg.envs.base import Array, BatchedTask, BatchedTaskEnv, Transition


class Mario1D(BatchedTask):
    """s ∈ [0, 1], a ∈ [-0.1, 0.1]; r = 1 if s + a < 0; s' = clip(s + a, 0, 1); done at s' = 0."""

    name = "mario"
    env_id = "htspg/Mario1D-v0"
    state_dim = 1
    observation_low = (0.0,)
    observation_high = (1.0,)
    action_low = (-0.1,)
    action_high = (0.1,)
    max_episode_steps = 200
    event_reduce = {"coin": "any"}
    success_event = "coin"

    def __init__(self, start: float = 0.9) -> None:
        if not 0.0 <= start <= 1.0:
            raise ValueError(f"Mario start {start} must lie in [0, 1]")
        self.start = float(start)

    def initial_state(self, rng: np.random.Generator, n: int) -> Array:
        """Every episode starts at ``start`` (deterministic, as in the paper)."""
        return np.full((n, 1), self.start)

    def step(self, state: Array, action: Array) -> Transition:
        """Move by the clipped action; the coin pays 1 when the move would cross 0."""
        moved = state + self.clip_action(action)
        reward = (moved[:, 0] < 0.0).astype(np.float64)
        next_state = np.minimum(np.maximum(moved, 0.0), 1.0)
        # The reference code ends the episode whenever the agent stands on the coin's cell.
        terminated = next_state[:, 0] == 0.0
        return Transition(next_state, reward, terminated, {"coin": reward})

    def config(self) -> dict[str, Any]:
        """The task's parameters."""
        return {"start": self.start}


class Mario1DEnv(BatchedTaskEnv):
    """Gymnasium face of :class:`Mario1D` (``htspg/Mario1D-v0``)."""

    def __init__(self, start: float = 0.9) -> None:
        super().__init__(Mario1D(start=start))
