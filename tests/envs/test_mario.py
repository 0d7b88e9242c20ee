"""1D Mario (docs/design.md §1): transition and reward rules as property tests."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from htspg.envs.mario import Mario1D, Mario1DEnv, MarioParams

states = st.floats(0.0, 1.0, allow_nan=False)
actions = st.floats(-1.0, 1.0, allow_nan=False)


def _step(s: float, a: float) -> tuple[float, float, bool, float]:
    tr = Mario1D().step(np.array([[s]]), np.array([[a]]))
    return (
        float(tr.next_state[0, 0]),
        float(tr.reward[0]),
        bool(tr.terminated[0]),
        float(tr.events["coin"][0]),
    )


@settings(deadline=None)
@given(s=states, a=actions)
def test_transition_rule(s: float, a: float) -> None:
    """s' = clip(s + clip(a, ±0.1), 0, 1); r = 1 iff s + clip(a) < 0; done iff s' = 0."""
    clipped = min(max(a, -0.1), 0.1)
    next_s, reward, terminated, coin = _step(s, a)
    assert next_s == min(max(s + clipped, 0.0), 1.0)
    assert 0.0 <= next_s <= 1.0
    assert abs(next_s - s) <= 0.1 + 1e-12
    assert reward == (1.0 if s + clipped < 0.0 else 0.0)
    assert terminated == (next_s == 0.0)
    assert coin == reward


@settings(deadline=None)
@given(s=states, a=st.floats(0.1, 1e6, allow_nan=False))
def test_actions_beyond_bound_act_as_bound(s: float, a: float) -> None:
    """Any action beyond ±0.1 moves exactly like ±0.1."""
    assert _step(s, a) == _step(s, 0.1)
    assert _step(s, -a) == _step(s, -0.1)


@pytest.mark.parametrize(
    ("s", "a", "expected"),
    [
        (0.05, -0.1, (0.0, 1.0, True)),  # crosses 0: the coin
        (0.05, -5.0, (0.0, 1.0, True)),  # clipped to -0.1, still crosses
        (0.1, -0.1, (0.0, 0.0, True)),  # lands exactly on 0: done, no reward
        (0.0, 0.0, (0.0, 0.0, True)),  # standing on the coin cell
        (0.0, -0.01, (0.0, 1.0, True)),
        (0.5, -0.1, (0.4, 0.0, False)),
        (0.95, 0.1, (1.0, 0.0, False)),  # clipped at the right wall
        (0.9, 3.0, (1.0, 0.0, False)),
    ],
)
def test_concrete_transitions(s: float, a: float, expected: tuple[float, float, bool]) -> None:
    """Hand-checked transitions at the walls and at the coin."""
    next_s, reward, terminated, _ = _step(s, a)
    assert next_s == pytest.approx(expected[0], abs=1e-12)
    assert (reward, terminated) == expected[1:]


def test_start_state_and_spaces() -> None:
    """Episodes start at s0 = 0.9; observation [0, 1], action [-0.1, 0.1], shape (1,)."""
    task = Mario1D()
    np.testing.assert_array_equal(task.initial_state(np.random.default_rng(0), 3), 0.9)
    env = Mario1DEnv()
    obs, _ = env.reset(seed=0)
    assert obs.shape == (1,)
    assert obs[0] == np.float32(0.9)
    np.testing.assert_array_equal(env.observation_space.low, [0.0])
    np.testing.assert_array_equal(env.observation_space.high, [1.0])
    np.testing.assert_allclose(env.action_space.low, [-0.1])
    np.testing.assert_allclose(env.action_space.high, [0.1])
    assert task.success_event == "coin"
    assert task.event_reduce == {"coin": "any"}


def test_fastest_walk_collects_coin() -> None:
    """Walking left at full speed from 0.9 collects the coin on the 10th step, then stops."""
    env = Mario1DEnv()
    env.reset(seed=0)
    rewards, terminated = [], False
    while not terminated:
        _, reward, terminated, _, info = env.step(np.array([-0.1], dtype=np.float32))
        rewards.append(reward)
        assert len(rewards) <= 10
    assert rewards[-1] == 1.0 and info["coin"] == 1.0
    assert sum(rewards) == 1.0


def test_start_is_configurable_and_validated() -> None:
    """A custom start is honoured; one outside [0, 1] is rejected."""
    assert Mario1D(start=0.3).initial_state(np.random.default_rng(0), 1)[0, 0] == 0.3
    assert Mario1D(start=0.3).config() == {"start": 0.3}
    with pytest.raises(ValueError, match="start"):
        Mario1D(start=1.5)


def test_integer_start_acts_as_the_float() -> None:
    """`start=1` is stored, drawn and written to run folders as 1.0, as `float(start)` was."""
    task = Mario1D(start=1)
    assert type(task.params.start) is float and task.config() == {"start": 1.0}
    assert task.initial_state(np.random.default_rng(0), 2).dtype == np.float64
    assert Mario1DEnv(start=0.5).task.params == MarioParams(start=0.5)
