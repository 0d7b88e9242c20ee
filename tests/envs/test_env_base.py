"""Tests shared by the 1-D tasks: ids and limits, truncation, and agreement of the batched and
Gymnasium forms over whole episodes with clipped actions and every event.

What every registered task must meet (the env checker, seeding, parameters, a short
agreement rollout) is in ``test_registry.py``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding

import htspg
from htspg.envs import ENV_IDS, TASKS, BatchedTask, make_task

ENVS: list[tuple[str, str, int]] = [
    ("mario", "htspg/Mario1D-v0", 200),
    ("pmc", "htspg/PathologicalMountainCar-v0", 500),
    ("pendulum", "htspg/SparsePendulum-v0", 200),
]
NAMES = [name for name, _, _ in ENVS]
SEEDS = [0, 1, 7, 123]


def _random_actions(task: BatchedTask, rng: np.random.Generator, steps: int) -> np.ndarray:
    """float32 actions spread over 1.5x the action range, so that clipping is exercised."""
    low = np.asarray(task.action_low)
    high = np.asarray(task.action_high)
    mid, half = (low + high) / 2, (high - low) / 2
    return rng.uniform(mid - 1.5 * half, mid + 1.5 * half, size=(steps, task.act_dim)).astype(
        np.float32
    )


def _mario_biased_actions(rng: np.random.Generator, steps: int) -> np.ndarray:
    """Leftward-drifting Mario actions, so that some episodes reach the coin."""
    return rng.uniform(-0.3, 0.12, size=(steps, 1)).astype(np.float32)


def _actions(name: str, task: BatchedTask, rng: np.random.Generator, steps: int) -> np.ndarray:
    if name == "mario":
        return _mario_biased_actions(rng, steps)
    return _random_actions(task, rng, steps)


def test_registered_ids_match_tasks() -> None:
    """`import htspg` registers every task under the id and episode limit of docs/design.md §1."""
    assert htspg.__version__
    for name, env_id, limit in ENVS:
        assert ENV_IDS[name] == env_id
        assert env_id in gym.registry
        assert gym.registry[env_id].max_episode_steps == limit
        assert TASKS[name].max_episode_steps == limit


@pytest.mark.parametrize(("name", "env_id", "limit"), ENVS)
def test_make_truncates_at_max_episode_steps(name: str, env_id: str, limit: int) -> None:
    """`gymnasium.make` truncates after exactly `max_episode_steps` when nothing terminates."""
    env = gym.make(env_id)
    env.reset(seed=0)
    # actions that never terminate: Mario walks right, PMC stands still, pendulum never ends
    action = np.array([0.1 if name == "mario" else 0.0], dtype=np.float32)
    for t in range(1, limit + 1):
        _, _, terminated, truncated, _ = env.step(action)
        assert not terminated
        assert truncated == (t == limit)


@pytest.mark.parametrize(("name", "env_id", "limit"), ENVS)
@pytest.mark.parametrize("seed", SEEDS)
def test_batched_and_gym_forms_agree(name: str, env_id: str, limit: int, seed: int) -> None:
    """The batched task and the Gymnasium env agree transition by transition."""
    env = gym.make(env_id)
    task = make_task(name)
    obs, info = env.reset(seed=seed)
    rng, _ = seeding.np_random(seed)
    state = task.initial_state(rng, 1)
    assert state.shape == (1, task.state_dim)
    np.testing.assert_allclose(obs, task.observe(state)[0], rtol=0, atol=1e-6)
    actions = _actions(name, task, np.random.default_rng(1000 + seed), limit)
    for t, action in enumerate(actions):
        obs, reward, terminated, truncated, info = env.step(action)
        tr = task.step(state, action.astype(np.float64)[None, :])
        state = tr.next_state
        np.testing.assert_allclose(obs, task.observe(state)[0], rtol=0, atol=1e-6)
        assert obs.dtype == np.float32
        assert reward == tr.reward[0]
        assert terminated == bool(tr.terminated[0])
        assert set(info) == set(tr.events) == set(task.event_reduce)
        for key, value in tr.events.items():
            assert info[key] == value[0]
        assert truncated == (t == limit - 1 and not terminated)
        if terminated or truncated:
            break


@pytest.mark.parametrize("name", NAMES)
def test_agreement_rollouts_cover_every_event(name: str) -> None:
    """The action sequences of the agreement test trigger every event of the task at least once
    (the coin, both PMC goals, the pendulum upright), so those branches are compared too."""
    task = make_task(name)
    totals = dict.fromkeys(task.event_reduce, 0.0)
    for seed in SEEDS:
        state = task.initial_state(seeding.np_random(seed)[0], 1)
        for action in _actions(name, task, np.random.default_rng(1000 + seed), 500):
            tr = task.step(state, action.astype(np.float64)[None, :])
            state = tr.next_state
            for key, value in tr.events.items():
                totals[key] += value[0]
            if tr.terminated[0]:
                break
    assert all(total > 0 for total in totals.values()), totals


def _random_states(name: str, rng: np.random.Generator, n: int) -> np.ndarray:
    """States spread over each task's whole state space, plus boundary points."""
    if name == "mario":
        s = rng.uniform(0.0, 1.0, size=(n, 1))
        s[:3, 0] = [0.0, 0.05, 1.0]
    elif name == "pmc":
        s = rng.uniform(-4.0, 3.709, size=(n, 1))
        s[:4, 0] = [2.667, -4.0, -1.33330, 3.709]
    else:
        s = np.column_stack([rng.uniform(-10, 10, n), rng.uniform(-8, 8, n)])
        s[:2] = [[0.0, 0.0], [2 * np.pi + 0.01, 1.0]]
    return s


@pytest.mark.parametrize("name", NAMES)
def test_batched_step_equals_single_steps(name: str) -> None:
    """Stepping n copies at once equals stepping each copy alone."""
    task = make_task(name)
    rng = np.random.default_rng(42)
    n = 64
    states = _random_states(name, rng, n)
    actions = 1.5 * task.action_high[0] * rng.uniform(-1, 1, size=(n, task.act_dim))
    actions[:4] = 0.0  # lands exactly on the special states
    batch = task.step(states, actions)
    assert batch.next_state.shape == (n, task.state_dim)
    assert batch.reward.shape == batch.terminated.shape == (n,)
    assert task.observe(states).shape == (n, task.obs_dim)
    for i in range(n):
        single = task.step(states[i : i + 1], actions[i : i + 1])
        np.testing.assert_array_equal(single.next_state[0], batch.next_state[i])
        assert single.reward[0] == batch.reward[i]
        assert single.terminated[0] == batch.terminated[i]
        for key in batch.events:
            assert single.events[key][0] == batch.events[key][i]
        np.testing.assert_array_equal(task.observe(states[i : i + 1])[0], task.observe(states)[i])
