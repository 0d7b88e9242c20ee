"""1D Mario (docs/design.md §1): walk left from s0 = 0.9 and collect the coin at s = 0."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from htspg.envs.base import Array, BatchedTaskEnv, SparseTask1D, Transition, compilable, float_field
from htspg.envs.drawing import AGENT, GOAL, TRACK, Canvas


@compilable
def transition(s: Array, a: Array) -> tuple[Array, Array, Array]:
    """One move of positions ``s`` by clipped actions ``a``: ``(s', reward, terminated)``.

    Elementwise on arrays (the batched step) and on scalars (the compiled row step), so the
    dynamics are written once.
    """
    moved = s + a
    reward = 1.0 * (moved < 0.0)  # the coin pays when the move would cross 0
    next_s = np.minimum(np.maximum(moved, 0.0), 1.0)
    # The reference code ends the episode whenever the agent stands on the coin's cell.
    return next_s, reward, next_s == 0.0


def step_row(
    state: Array, action: Array, params: Array, next_state: Array, outcome: Array
) -> None:
    """:func:`transition` of one copy, in the compiled rollout's row form (htspg.compiled):
    ``outcome`` gets the reward, termination (1.0 or 0.0) and the coin event."""
    next_state[0], reward, terminated = transition(state[0], action[0])
    outcome[0], outcome[1], outcome[2] = reward, 1.0 * terminated, reward


@dataclass(frozen=True)
class MarioParams:
    """The parameters of :class:`Mario1D`."""

    start: float = 0.9
    """Where every episode starts, in [0, 1] (the paper's s0 = 0.9)."""

    def __post_init__(self) -> None:
        start = float_field(self, "start")
        if not 0.0 <= start <= 1.0:
            raise ValueError(f"Mario start {start} must lie in [0, 1]")


class Mario1D(SparseTask1D):
    """s ∈ [0, 1], a ∈ [-0.1, 0.1]; r = 1 if s + a < 0; s' = clip(s + a, 0, 1); done at s' = 0."""

    name = "mario"
    env_id = "htspg/Mario1D-v0"
    entry_point = "htspg.envs.mario:Mario1DEnv"
    Params = MarioParams
    params: MarioParams
    state_dim = 1
    observation_low = (0.0,)
    observation_high = (1.0,)
    action_low = (-0.1,)
    action_high = (0.1,)
    max_episode_steps = 200
    event_reduce = {"coin": "any"}
    success_event = "coin"
    title = "1D Mario"
    success_label = "success rate (coin collected)"
    defaults = {"sigma": 0.01, "batch_size": 16, "iterations": 300, "lr": 1e-5}
    step_row = staticmethod(step_row)

    def initial_state(self, rng: np.random.Generator, n: int) -> Array:
        """Every episode starts at ``start`` (deterministic, as in the paper)."""
        return np.full((n, 1), self.params.start)

    def step(self, state: Array, action: Array) -> Transition:
        """Move by the clipped action; the coin pays 1 when the move would cross 0."""
        next_s, reward, terminated = transition(state[:, 0], self.clip_action(action)[:, 0])
        return Transition(next_s[:, None], reward, terminated, {"coin": reward})

    def frame(self, state: Array) -> NDArray[np.uint8]:
        """The track [0, 1], the coin at 0, a tick at the start and the agent."""
        canvas = Canvas((-0.05, 1.05), (-0.5, 0.5))
        canvas.curve([0.0, 1.0], [0.0, 0.0], TRACK)
        start = self.params.start
        canvas.curve([start, start], [-0.06, 0.06], TRACK, thickness=2)
        canvas.disc(0.0, 0.0, 10, GOAL)
        canvas.disc(float(state[0]), 0.0, 7, AGENT)
        return canvas.pixels


class Mario1DEnv(BatchedTaskEnv):
    """Gymnasium face of :class:`Mario1D` (``htspg/Mario1D-v0``); kwargs are its parameters."""

    task_class = Mario1D
