"""Pathological Mountain Car (docs/design.md §1): a spurious goal worth 10 near the start,
500 far away."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from htspg.envs.base import Array, BatchedTaskEnv, SparseTask1D, Transition, compilable, float_field
from htspg.envs.drawing import AGENT, GOAL, TRACK, TRAP, Canvas

NEAR_GOAL_HEIGHT = 5.481
FAR_GOAL_HEIGHT = 124.0
GOAL_TOLERANCE = 0.001


@compilable
def height(s: Array) -> Array:
    """The hill profile f(s) = -s³ + 4s² - 4."""
    # s·s·s, not s**3: numpy's vectorized power and a compiled scalar power round the cube
    # differently in the last bit; products round the same everywhere.
    return -(s * s * s) + 4.0 * (s * s) - 4.0


@compilable
def transition(s: Array, a: Array, action_cost: float) -> tuple[Array, Array, Array, Array, Array]:
    """One move of positions ``s`` at clipped velocities ``a``:
    ``(s', reward, terminated, far, near)``.

    Elementwise on arrays (the batched step) and on scalars (the compiled row step), so the
    dynamics are written once. Goals are tested on the height of the next state.
    """
    next_s = np.minimum(np.maximum(s + 0.1 * a, -4.0), 3.709)
    f = height(next_s)
    near = np.abs(f - NEAR_GOAL_HEIGHT) < GOAL_TOLERANCE
    far = (np.abs(f - FAR_GOAL_HEIGHT) < GOAL_TOLERANCE) & (
        np.abs(f - NEAR_GOAL_HEIGHT) >= GOAL_TOLERANCE
    )
    reward = 10.0 * near + 500.0 * far - action_cost * (a * a)
    return next_s, reward, near | far, 1.0 * far, 1.0 * near


def step_row(
    state: Array, action: Array, params: Array, next_state: Array, outcome: Array
) -> None:
    """:func:`transition` of one copy, in the compiled rollout's row form (htspg.compiled);
    ``params`` holds the action cost, ``outcome`` gets the reward, termination (1.0 or 0.0)
    and the far and near goal events."""
    next_state[0], reward, terminated, far, near = transition(state[0], action[0], params[0])
    outcome[0], outcome[1], outcome[2], outcome[3] = reward, 1.0 * terminated, far, near


@dataclass(frozen=True)
class PathologicalMountainCarParams:
    """The parameters of :class:`PathologicalMountainCar`."""

    start: float = 1.5
    """Where every episode starts, in [-4, 3.709] (1.5: on the slope up to the 10 goal)."""
    action_bound: float = 20.0
    """Actions (velocities) are clipped to ±action_bound; > 0."""
    action_cost: float = 0.001
    """Every step pays -action_cost · a² on the clipped action a; >= 0."""

    def __post_init__(self) -> None:
        start = float_field(self, "start")
        action_bound = float_field(self, "action_bound")
        action_cost = float_field(self, "action_cost")
        if not -4.0 <= start <= 3.709:
            raise ValueError(f"PMC start {start} must lie in [-4, 3.709]")
        if action_bound <= 0:
            raise ValueError(f"PMC action_bound {action_bound} must be > 0")
        if action_cost < 0:
            raise ValueError(f"PMC action_cost {action_cost} must be >= 0")


class PathologicalMountainCar(SparseTask1D):
    """s ∈ [-4, 3.709]; the action is a velocity: s' = clip(s + 0.1 a, -4, 3.709).

    Goals are tested on the height of the next state, as in the reference code: 10 (and done)
    when |f(s') - 5.481| < 0.001, else 500 (and done) when |f(s') - 124| < 0.001. Every step
    also pays ``-action_cost · a²`` on the clipped action.
    """

    name = "pmc"
    env_id = "htspg/PathologicalMountainCar-v0"
    entry_point = "htspg.envs.mountain_car:PathologicalMountainCarEnv"
    Params = PathologicalMountainCarParams
    params: PathologicalMountainCarParams
    state_dim = 1
    observation_low = (-4.0,)
    observation_high = (3.709,)
    max_episode_steps = 500
    event_reduce = {"far_goal": "any", "near_goal": "any"}
    success_event = "far_goal"
    # the 10 goal near the start is the spurious optimum: reported apart, as "trapped"
    trap_event = "near_goal"
    trap_label = "trapped rate (10 goal)"
    title = "Pathological Mountain Car"
    success_label = "success rate (far goal, 500)"
    defaults = {"sigma": 0.5, "batch_size": 8, "iterations": 300, "lr": 2e-5}
    step_row = staticmethod(step_row)

    @property
    def action_low(self) -> tuple[float, ...]:  # type: ignore[override]
        """Lower action bound, ``-action_bound``."""
        return (-self.params.action_bound,)

    @property
    def action_high(self) -> tuple[float, ...]:  # type: ignore[override]
        """Upper action bound, ``action_bound``."""
        return (self.params.action_bound,)

    def initial_state(self, rng: np.random.Generator, n: int) -> Array:
        """Every episode starts at ``start``."""
        return np.full((n, 1), self.params.start)

    def step(self, state: Array, action: Array) -> Transition:
        """Move at the clipped velocity; pay the goal reached, minus the energy cost."""
        a = self.clip_action(action)[:, 0]
        next_s, reward, terminated, far, near = transition(state[:, 0], a, self.params.action_cost)
        events = {"far_goal": far, "near_goal": near}
        return Transition(next_s[:, None], reward, terminated, events)

    def frame(self, state: Array) -> NDArray[np.uint8]:
        """The hill f(s) over [-4, 3.709], the far goal (500) and the near one (10) where f
        reaches their heights, and the agent on the hill."""
        canvas = Canvas((-4.2, 3.9), (-12.0, 132.0))
        s = np.linspace(-4.0, 3.709, 400)
        canvas.curve(s, height(s), TRACK)
        for goal, color in ((FAR_GOAL_HEIGHT, GOAL), (NEAR_GOAL_HEIGHT, TRAP)):
            # real roots of -s³ + 4s² - 4 - goal inside the track
            for root in np.roots([-1.0, 4.0, 0.0, -4.0 - goal]):
                if abs(root.imag) < 1e-6 and -4.0 - 1e-9 <= root.real <= 3.709:
                    canvas.disc(root.real, goal, 8, color)
        x = float(state[0])
        canvas.disc(x, float(height(np.array(x))), 6, AGENT)
        return canvas.pixels

    def row_params(self) -> Array:
        """The parameters :func:`step_row` reads: the action cost."""
        return np.array([self.params.action_cost])


class PathologicalMountainCarEnv(BatchedTaskEnv):
    """Gymnasium face of :class:`PathologicalMountainCar`; kwargs are its parameters."""

    task_class = PathologicalMountainCar
