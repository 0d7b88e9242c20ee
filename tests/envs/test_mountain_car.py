"""Pathological Mountain Car (docs/design.md §1): dynamics, the two goals and the energy cost."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from htspg.envs.base import Transition
from htspg.envs.mountain_car import (
    PathologicalMountainCar,
    PathologicalMountainCarEnv,
    height,
)

LOW, HIGH = -4.0, 3.709
states = st.floats(LOW, HIGH, allow_nan=False)
actions = st.floats(-1e3, 1e3, allow_nan=False)


def _f(s: float) -> float:
    return -(s**3) + 4.0 * s**2 - 4.0


#: where the height crosses 5.481 ± 0.001, i.e. the edges of the 10-reward bands
NEAR_BAND = (brentq(lambda s: _f(s) - 5.480, 2.5, 8 / 3), brentq(lambda s: _f(s) - 5.480, 8 / 3, 3))
WINDOW = (brentq(lambda s: _f(s) - 5.482, -1.5, -1.2), brentq(lambda s: _f(s) - 5.480, -1.5, -1.2))


def _step(s: float, a: float, **kwargs: float) -> Transition:
    return PathologicalMountainCar(**kwargs).step(np.array([[s]]), np.array([[a]]))


def test_band_edges_match_spec() -> None:
    """The reference-code rule gives the bands quoted in docs/design.md §1."""
    assert NEAR_BAND == pytest.approx((2.6474, 2.6859), abs=1e-4)
    assert WINDOW[1] - WINDOW[0] == pytest.approx(1.25e-4, rel=0.01)
    assert WINDOW[0] == pytest.approx(-4 / 3, abs=1e-3)
    np.testing.assert_allclose(height(np.array([-4.0, 0.0, 8 / 3])), [124.0, -4.0, 5.48148148])


@settings(deadline=None)
@given(s=states, a=actions)
def test_transition_rule(s: float, a: float) -> None:
    """s' = clip(s + 0.1 clip(a, ±20), -4, 3.709); goals on f(s'); cost 0.001 clip(a)²."""
    clipped = min(max(a, -20.0), 20.0)
    tr = _step(s, a)
    next_s = float(tr.next_state[0, 0])
    assert next_s == min(max(s + 0.1 * clipped, LOW), HIGH)
    f = _f(next_s)
    near = abs(f - 5.481) < 0.001
    far = not near and abs(f - 124.0) < 0.001
    assert tr.reward[0] == pytest.approx(10.0 * near + 500.0 * far - 0.001 * clipped**2, abs=1e-9)
    assert bool(tr.terminated[0]) == (near or far)
    assert tr.events["near_goal"][0] == float(near)
    assert tr.events["far_goal"][0] == float(far)


@settings(deadline=None)
@given(s=st.floats(NEAR_BAND[0] + 1e-9, NEAR_BAND[1] - 1e-9))
def test_low_hill_band_pays_ten(s: float) -> None:
    """Every s' inside the low-hill band pays 10 and terminates (a = 0 lands on s' = s)."""
    tr = _step(s, 0.0)
    assert tr.reward[0] == 10.0
    assert tr.terminated[0]
    assert tr.events == {"far_goal": np.array([0.0]), "near_goal": np.array([1.0])}


@settings(deadline=None)
@given(
    s=st.one_of(
        st.floats(0.0, NEAR_BAND[0] - 1e-6),
        st.floats(NEAR_BAND[1] + 1e-6, HIGH),
        st.floats(-1.3, 0),
    )
)
def test_outside_the_goals_nothing_happens(s: float) -> None:
    """Away from the goals a zero action pays 0 and the episode goes on."""
    tr = _step(s, 0.0)
    assert tr.reward[0] == 0.0
    assert not tr.terminated[0]
    assert tr.events["near_goal"][0] == tr.events["far_goal"][0] == 0.0


@pytest.mark.parametrize(
    ("s_next", "reward", "done", "event"),
    [
        (2.667, 10.0, True, "near_goal"),  # the low hill top
        (8 / 3, 10.0, True, "near_goal"),
        (2.65, 10.0, True, "near_goal"),
        (2.68, 10.0, True, "near_goal"),
        (2.60, 0.0, False, None),
        (2.70, 0.0, False, None),
        (1.5, 0.0, False, None),  # the start
        (0.0, 0.0, False, None),  # the valley floor
        (sum(WINDOW) / 2, 10.0, True, "near_goal"),  # the s ≈ -4/3 crossing also pays 10
        (WINDOW[0] - 1e-4, 0.0, False, None),
        (WINDOW[1] + 1e-4, 0.0, False, None),
        (-1.3, 0.0, False, None),
        (-4.0, 500.0, True, "far_goal"),  # the far hill
        (-4.0 + 1e-6, 500.0, True, "far_goal"),
        (-3.999, 0.0, False, None),
        (HIGH, 0.0, False, None),
    ],
)
def test_concrete_points(s_next: float, reward: float, done: bool, event: str | None) -> None:
    """Hand-checked points: a zero action from s lands on s' = s at no cost."""
    tr = _step(s_next, 0.0)
    assert tr.next_state[0, 0] == s_next
    assert tr.reward[0] == reward
    assert bool(tr.terminated[0]) == done
    for name in ("near_goal", "far_goal"):
        assert tr.events[name][0] == float(name == event)


def test_far_goal_reached_by_clipping_at_minus_four() -> None:
    """Driving into the left wall clips s' to -4, which is the 500 goal (minus the cost)."""
    tr = _step(-3.5, -1e6)
    assert tr.next_state[0, 0] == -4.0
    assert tr.reward[0] == pytest.approx(500.0 - 0.001 * 400.0)
    assert tr.terminated[0]
    assert tr.events["far_goal"][0] == 1.0


def test_near_goal_reached_by_moving() -> None:
    """Reaching the low hill by a move pays 10 minus the cost of that move."""
    tr = _step(2.567, 1.0)
    assert tr.next_state[0, 0] == pytest.approx(2.667)
    assert tr.reward[0] == pytest.approx(10.0 - 0.001)
    assert tr.terminated[0]


@settings(deadline=None)
@given(
    s=st.floats(-1.0, 1.0),
    a=st.floats(-100.0, 100.0),
    cost=st.floats(0.0, 2.0),
    bound=st.floats(0.5, 30.0),
)
def test_cost_coefficient_and_bound_are_configurable(
    s: float, a: float, cost: float, bound: float
) -> None:
    """The energy cost is -cost·clip(a, ±bound)² with both parameters configurable."""
    tr = _step(s, a, action_cost=cost, action_bound=bound)
    clipped = min(max(a, -bound), bound)
    next_s = float(tr.next_state[0, 0])
    assert next_s == min(max(s + 0.1 * clipped, LOW), HIGH)
    if not tr.terminated[0]:
        assert tr.reward[0] == pytest.approx(-cost * clipped**2, abs=1e-12)


def test_start_spaces_and_config() -> None:
    """Start 1.5, observation [-4, 3.709], action [-20, 20], invalid parameters rejected."""
    task = PathologicalMountainCar()
    np.testing.assert_array_equal(task.initial_state(np.random.default_rng(0), 4), 1.5)
    assert task.config() == {"start": 1.5, "action_bound": 20.0, "action_cost": 0.001}
    assert task.success_event == "far_goal"
    env = PathologicalMountainCarEnv(action_bound=5.0)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (1,) and obs[0] == np.float32(1.5)
    np.testing.assert_allclose(env.observation_space.low, [-4.0])
    np.testing.assert_allclose(env.observation_space.high, [3.709], rtol=1e-6)
    np.testing.assert_allclose(env.action_space.high, [5.0])
    np.testing.assert_allclose(PathologicalMountainCarEnv().action_space.low, [-20.0])
    for kwargs in ({"start": 5.0}, {"action_bound": 0.0}, {"action_cost": -1.0}):
        with pytest.raises(ValueError):
            PathologicalMountainCar(**kwargs)
