"""Sparse Pendulum (docs/design.md §1): Pendulum-v1 dynamics with a ±2° upright reward."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from htspg.envs.pendulum import SparsePendulum, SparsePendulumEnv, angle_normalize

LIMIT = np.deg2rad(2.0)
angles = st.floats(-50.0, 50.0, allow_nan=False)
speeds = st.floats(-8.0, 8.0, allow_nan=False)
torques = st.floats(-10.0, 10.0, allow_nan=False)


def _step(th: float, thdot: float, u: float, **kwargs: float | None) -> tuple[float, bool]:
    tr = SparsePendulum(**kwargs).step(np.array([[th, thdot]]), np.array([[u]]))
    assert tr.events["upright"][0] == tr.reward[0]
    return float(tr.reward[0]), bool(tr.terminated[0])


def _reference_upright(th: float) -> bool:
    """|θ| normalized to [-π, π) is within 2°."""
    return abs((th + np.pi) % (2 * np.pi) - np.pi) <= LIMIT


@settings(deadline=None)
@given(th=angles, thdot=speeds, u=torques)
def test_reward_is_upright_before_step(th: float, thdot: float, u: float) -> None:
    """r = 1 iff the angle before the step is within 2° of upright; never terminates."""
    reward, terminated = _step(th, thdot, u)
    assert reward == float(_reference_upright(th))
    assert not terminated


@settings(deadline=None)
@given(th=st.floats(-LIMIT, LIMIT), thdot=speeds, u=torques, turns=st.integers(-5, 5))
def test_upright_band_pays_one_on_every_turn(th: float, thdot: float, u: float, turns: int) -> None:
    """Inside the band the reward is 1, whatever the speed, torque or number of full turns."""
    reward, _ = _step(th + 2 * np.pi * turns, thdot, u)
    # a whole number of turns may round the angle across the band's edge by ~1e-15
    assert reward == 1.0 or abs(abs(th) - LIMIT) < 1e-12


@settings(deadline=None)
@given(th=st.floats(-0.03, 0.03), thdot=speeds, vmax=st.floats(0.01, 8.0))
def test_optional_velocity_condition(th: float, thdot: float, vmax: float) -> None:
    """With `max_speed_reward` set, the reward also needs |θ̇| ≤ v_max."""
    reward, _ = _step(th, thdot, 0.0, max_speed_reward=vmax)
    assert reward == float(abs(thdot) <= vmax)
    assert _step(th, thdot, 0.0)[0] == 1.0  # off by default


@pytest.mark.parametrize(
    ("deg", "reward"),
    [
        (0.0, 1.0),
        (1.0, 1.0),
        (-1.9, 1.0),
        (1.9999, 1.0),
        (-1.9999, 1.0),
        (2.0001, 0.0),
        (2.1, 0.0),
        (-3.0, 0.0),
        (180.0, 0.0),
        (360.5, 1.0),
        (-359.0, 1.0),
        (362.5, 0.0),
        (90.0, 0.0),
    ],
)
def test_concrete_angles(deg: float, reward: float) -> None:
    """Hand-checked angles, including whole turns and both sides of the band's edges.

    Exactly ±2° is not listed: Pendulum-v1's normalization ((θ + π) mod 2π) - π rounds it
    a few ulps outward, so that single value falls on either side.
    """
    assert _step(np.deg2rad(deg), 0.0, 0.0)[0] == reward


def test_angle_limit_is_configurable() -> None:
    """A wider band pays where the default one does not; a non-positive one is rejected."""
    th = np.deg2rad(4.0)
    assert _step(th, 0.0, 0.0)[0] == 0.0
    assert _step(th, 0.0, 0.0, angle_limit_deg=5.0)[0] == 1.0
    with pytest.raises(ValueError):
        SparsePendulum(angle_limit_deg=0.0)


@settings(deadline=None)
@given(th=st.floats(-1e3, 1e3, allow_nan=False))
def test_angle_normalize_range(th: float) -> None:
    """angle_normalize maps into [-π, π) and changes the angle by whole turns only."""
    x = float(angle_normalize(np.array(th)))
    assert -np.pi <= x < np.pi + 1e-12
    turns = (th - x) / (2 * np.pi)
    assert abs(turns - round(turns)) < 1e-9


def _compare_with_pendulum_v1(seed: int, dtype: type) -> int:
    """Step SparsePendulum and Pendulum-v1 side by side; return the number of upright steps."""
    ours, ref = gym.make("htspg/SparsePendulum-v0"), gym.make("Pendulum-v1")
    obs, _ = ours.reset(seed=seed)
    ref_obs, _ = ref.reset(seed=seed)
    np.testing.assert_array_equal(obs, ref_obs)
    rng = np.random.default_rng(seed + 100)
    upright = 0
    for t in range(200):
        action = rng.uniform(-2.5, 2.5, size=(1,)).astype(dtype)  # beyond ±2 too: clipping
        th_before = float(ref.unwrapped.state[0])
        obs, reward, terminated, truncated, info = ours.step(action)
        ref_obs, _, ref_term, ref_trunc, _ = ref.step(action)
        np.testing.assert_allclose(obs, ref_obs, rtol=0, atol=1e-5)
        assert (terminated, truncated) == (ref_term, ref_trunc) == (False, t == 199)
        if dtype is np.float64:  # identical arithmetic: the states agree to rounding
            np.testing.assert_allclose(
                ours.unwrapped._state[0], ref.unwrapped.state, rtol=0, atol=1e-12
            )
            assert reward == float(_reference_upright(th_before))
            assert info["upright"] == reward
        upright += int(reward)
    return upright


@pytest.mark.parametrize("seed", [0, 1, 2, 6, 7, 8])
def test_dynamics_equal_pendulum_v1(seed: int) -> None:
    """Same seed, same torques: the same observations as Pendulum-v1, and the sparse reward is
    1 exactly when Pendulum-v1's angle before the step is within 2°."""
    _compare_with_pendulum_v1(seed, np.float32)
    _compare_with_pendulum_v1(seed, np.float64)


def test_pendulum_v1_comparison_sees_upright_steps() -> None:
    """The seeds of the comparison do include upright steps, so the reward=1 branch is checked."""
    assert sum(_compare_with_pendulum_v1(seed, np.float64) for seed in [1, 2, 6]) > 0


def test_balanced_near_upright_matches_pendulum_v1() -> None:
    """Started just off upright in both, the reward is 1 until the pole falls past 2°, then 0."""
    ours, ref = SparsePendulumEnv(), gym.make("Pendulum-v1").unwrapped
    ours.reset(seed=0)
    ref.reset(seed=0)
    start = np.array([0.01, 0.0])
    ours._state = start[None, :].copy()
    ref.state = start.copy()
    rewards = []
    for _ in range(40):
        expected = float(_reference_upright(float(ref.state[0])))
        _, reward, terminated, _, _ = ours.step(np.array([0.0]))
        ref.step(np.array([0.0]))
        assert reward == expected and not terminated
        np.testing.assert_allclose(ours._state[0], ref.state, rtol=0, atol=1e-12)
        rewards.append(reward)
    assert rewards[0] == 1.0 and rewards[-1] == 0.0
    # once fallen it stays fallen within this short window: a single switch 1 -> 0
    assert np.count_nonzero(np.diff(rewards)) == 1


def test_reset_distribution_and_spaces() -> None:
    """θ ~ U(-π, π), θ̇ ~ U(-1, 1); observation [cos θ, sin θ, θ̇] within its Box."""
    task = SparsePendulum()
    states = task.initial_state(np.random.default_rng(0), 20_000)
    assert np.all(np.abs(states[:, 0]) <= np.pi) and np.all(np.abs(states[:, 1]) <= 1.0)
    assert states[:, 0].std() == pytest.approx(np.pi / np.sqrt(3), rel=0.02)
    obs = task.observe(states)
    np.testing.assert_allclose(obs[:, 0] ** 2 + obs[:, 1] ** 2, 1.0)
    np.testing.assert_array_equal(obs[:, 2], states[:, 1])
    env = SparsePendulumEnv()
    ref = gym.make("Pendulum-v1")
    np.testing.assert_array_equal(env.observation_space.high, ref.observation_space.high)
    np.testing.assert_array_equal(env.action_space.high, ref.action_space.high)
    assert task.event_reduce == {"upright": "mean"}
