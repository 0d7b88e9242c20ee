"""Gymnasium's MountainCarContinuous-v0 as a batched task, checked step by step against
Gymnasium's own environment (to float32 rounding: observations within 10⁻⁶)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from htspg.envs import TASKS, make_task
from htspg.envs.gym_mountain_car import GYMNASIUM_ID, GymMountainCar


def _pump(obs: np.ndarray, rng: np.random.Generator, bound: float) -> np.ndarray:
    """Push along the velocity (an energy pump that reaches the flag), with noise, as float32."""
    push = np.sign(obs[1]) if obs[1] != 0 else 1.0
    return np.array([push + rng.normal(0.0, 0.5)], np.float32).clip(-bound, bound)


def _compare(seed: int, bound: float, **params: float) -> tuple[int, int]:
    """Play an episode of both with the same actions (the reference sees them clipped) and
    the same parameters; returns (steps, flags reached)."""
    ours, ref = gym.make(GymMountainCar.env_id, **params), gym.make(GYMNASIUM_ID, **params)
    obs, _ = ours.reset(seed=seed)
    ref_obs, _ = ref.reset(seed=seed)
    np.testing.assert_array_equal(obs, ref_obs)
    rng = np.random.default_rng(seed + 100)
    for t in range(1000):
        action = _pump(ref_obs, rng, bound)
        obs, reward, terminated, truncated, info = ours.step(action)
        ref_obs, ref_reward, ref_term, ref_trunc, _ = ref.step(np.clip(action, -1.0, 1.0))
        np.testing.assert_allclose(obs, ref_obs, rtol=0, atol=1e-6)
        assert reward == pytest.approx(ref_reward, abs=1e-6)
        assert (terminated, truncated) == (ref_term, ref_trunc)
        assert info["flag"] == float(terminated)
        if terminated or truncated:
            return t + 1, int(terminated)
    raise AssertionError("Gymnasium's time limit did not end the episode")


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_episodes_equal_gymnasium(seed: int) -> None:
    """Same seed, same pushes: the same observations, rewards, terminations and truncations as
    Gymnasium's MountainCarContinuous-v0, actions within the bounds."""
    _compare(seed, bound=1.0)


def test_goal_velocity_as_gymnasium() -> None:
    """Gymnasium's ``goal_velocity`` keyword is the task's parameter, with the same effect."""
    assert _compare(1, 1.0, goal_velocity=0.02) == _compare(1, 1.0, goal_velocity=0.02)
    with pytest.raises(ValueError, match="goal_velocity"):
        GymMountainCar(goal_velocity=1.0)


def test_actions_beyond_the_bounds_act_and_cost_as_clipped() -> None:
    """A push beyond ±1 moves the car as Gymnasium's does and costs what the clipped one does."""
    _compare(4, bound=3.0)
    task = GymMountainCar()
    state = np.array([[-0.5, 0.01], [-0.5, 0.01]])
    big, clipped = (
        task.step(state, np.array([[1e3], [1.0]])),
        task.step(state, np.array([[1.0]] * 2)),
    )
    np.testing.assert_array_equal(big.reward, clipped.reward)
    assert big.reward[0] == pytest.approx(-0.1)


def test_the_comparison_reaches_the_flag_and_the_time_limit() -> None:
    """The pumping episodes do reach the flag (the 100 branch is checked), and doing nothing
    runs into Gymnasium's 999-step limit in both."""
    assert sum(_compare(seed, 1.0)[1] for seed in range(4)) >= 3
    ours, ref = gym.make(GymMountainCar.env_id), gym.make(GYMNASIUM_ID)
    ours.reset(seed=5)
    ref.reset(seed=5)
    for t in range(999):
        _, _, term, trunc, _ = ours.step(np.zeros(1, np.float32))
        _, _, ref_term, ref_trunc, _ = ref.step(np.zeros(1, np.float32))
        assert (term, trunc) == (ref_term, ref_trunc) == (False, t == 998)


def test_left_wall_stops_the_car() -> None:
    """At the left wall, moving left, the velocity is zeroed, as in Gymnasium."""
    tr = GymMountainCar().step(np.array([[-1.19, -0.05]]), np.array([[-1.0]]))
    assert tr.next_state[0, 0] == pytest.approx(-1.2) and tr.next_state[0, 1] == 0.0


def test_registered_with_the_reset_distribution() -> None:
    """`mcc` names it; resets draw x ~ U(-0.6, -0.4), v = 0; spaces match Gymnasium's."""
    assert TASKS["mcc"] is GymMountainCar
    task = make_task("mcc")
    states = task.initial_state(np.random.default_rng(0), 20_000)
    assert states[:, 0].min() >= -0.6 and states[:, 0].max() <= -0.4
    assert states[:, 0].std() == pytest.approx(0.2 / np.sqrt(12), rel=0.02)
    np.testing.assert_array_equal(states[:, 1], 0.0)
    ours, ref = gym.make(GymMountainCar.env_id), gym.make(GYMNASIUM_ID)
    np.testing.assert_array_equal(ours.observation_space.low, ref.observation_space.low)
    np.testing.assert_array_equal(ours.observation_space.high, ref.observation_space.high)
    np.testing.assert_array_equal(ours.action_space.high, ref.action_space.high)
    assert ours.spec.max_episode_steps == ref.spec.max_episode_steps == 999
