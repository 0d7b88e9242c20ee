"""Tests shared by the 1-D tasks: Gymnasium conformance and batched/Gymnasium agreement."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding
from gymnasium.utils.env_checker import check_env

import htspg
from htspg.envs import ENV_IDS, TASKS, BatchedTask, canonical_env_name, make_task
from htspg.errors import HtspgError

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
    """`import htspg` registers every task under the id and episode limit of SPEC §1."""
    assert htspg.__version__
    for name, env_id, limit in ENVS:
        assert ENV_IDS[name] == env_id
        assert env_id in gym.registry
        assert gym.registry[env_id].max_episode_steps == limit
        assert TASKS[name].max_episode_steps == limit


@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")
@pytest.mark.parametrize("env_id", [env_id for _, env_id, _ in ENVS])
def test_check_env_passes(env_id: str) -> None:
    """Gymnasium's env checker accepts every task."""
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    assert isinstance(env.observation_space, gym.spaces.Box)
    assert env.observation_space.dtype == np.float32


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


@pytest.mark.parametrize(("alias", "env_id"), [(n, i) for n, i, _ in ENVS])
def test_make_task_accepts_alias_and_id(alias: str, env_id: str) -> None:
    """`make_task` resolves both the CLI alias and the Gymnasium id to the same task."""
    assert canonical_env_name(env_id) == alias
    assert type(make_task(alias)) is type(make_task(env_id)) is TASKS[alias]


def test_unknown_env_name_raises() -> None:
    """An unknown task name is a user-facing error naming the allowed ones."""
    with pytest.raises(HtspgError, match="mario"):
        make_task("nope")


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


def _rollout(name: str, seed: int, steps: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """Observations and rewards of one Gymnasium episode with seeded random actions."""
    env = gym.make(ENV_IDS[name])
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    observations, rewards = [obs], []
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards)


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_rollout(name: str) -> None:
    """Two episodes with the same seed are identical; a different seed gives another one."""
    obs_a, rew_a = _rollout(name, seed=5)
    obs_b, rew_b = _rollout(name, seed=5)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    obs_c, _ = _rollout(name, seed=6)
    assert obs_a.shape != obs_c.shape or not np.array_equal(obs_a, obs_c)


@pytest.mark.parametrize("name", NAMES)
def test_batched_same_seed_same_rollout(name: str) -> None:
    """The batched form draws only from the rng it is given: same seed, same arrays."""

    def run(seed: int) -> list[np.ndarray]:
        task = make_task(name)
        rng = np.random.default_rng(seed)
        state = task.initial_state(rng, 16)
        out = [task.observe(state)]
        for _ in range(50):
            action = rng.normal(0.0, 2.0 * task.action_high[0], size=(16, task.act_dim))
            tr = task.step(state, action)
            state = tr.next_state
            out += [task.observe(state), tr.reward, tr.terminated]
        return out

    first, second, other = run(3), run(3), run(4)
    assert all(np.array_equal(x, y) for x, y in zip(first, second, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(first, other, strict=True))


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


@pytest.mark.parametrize("name", NAMES)
def test_initial_state_batch_equals_sequential_draws(name: str) -> None:
    """`initial_state(rng, n)` equals n successive single draws from the same generator."""
    task = make_task(name)
    batch = task.initial_state(np.random.default_rng(9), 8)
    rng = np.random.default_rng(9)
    singles = np.concatenate([task.initial_state(rng, 1) for _ in range(8)])
    assert batch.shape == (8, task.state_dim)
    np.testing.assert_array_equal(batch, singles)
