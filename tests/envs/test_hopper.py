"""Sparse Hopper (docs/design.md §1): the Gymnasium env, its reward rule, and the batched form."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding

from htspg.distributions import make_family
from htspg.envs import ENV_IDS, TASKS, make_task
from htspg.envs.hopper import SparseHopper
from htspg.envs.hopper_params import SPARSE_THRESHOLD, SparseHopperParams
from htspg.policies import MLPLocation, Policy
from htspg.rollout import draw_noise, rollout

ENV_ID = "htspg/SparseHopper-v0"


@pytest.fixture(scope="module")
def task() -> SparseHopper:
    """One batched task for the module (building it loads the MuJoCo model)."""
    return SparseHopper()


def test_registered_with_alias_and_limit() -> None:
    """`import htspg` registers the env with a 1000-step limit; `hopper` is its alias."""
    assert ENV_IDS["hopper"] == ENV_ID
    assert gym.registry[ENV_ID].max_episode_steps == 1000
    assert TASKS["hopper"] is SparseHopper
    assert isinstance(make_task(ENV_ID), SparseHopper)


def test_import_htspg_does_not_import_mujoco() -> None:
    """Registration is lazy: MuJoCo loads only when a Hopper env or task is made."""
    code = "import sys, htspg; print('mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_spaces_and_parameters_are_hopper_v5s() -> None:
    """Observation and action spaces, frame skip and health ranges equal Hopper-v5's."""
    ours, ref = gym.make(ENV_ID).unwrapped, gym.make("Hopper-v5").unwrapped
    assert ours.observation_space == ref.observation_space
    assert ours.action_space == ref.action_space
    assert ours.frame_skip == ref.frame_skip == 4
    for name in ("_healthy_z_range", "_healthy_angle_range", "_healthy_state_range"):
        assert getattr(ours, name) == getattr(ref, name)
    assert ours._reset_noise_scale == ref._reset_noise_scale == 5e-3


def test_threshold_is_configurable_and_other_kwargs_reach_hopper_v5() -> None:
    """The threshold is the task's one parameter; the face passes Hopper-v5's own kwargs on."""
    assert SparseHopper().config() == {"threshold": 2.0, "dynamics": "gymnasium Hopper-v5"}
    assert SparseHopper(threshold=1).params == SparseHopperParams(threshold=1.0)
    env = gym.make(ENV_ID, threshold=3.0, reset_noise_scale=0.0).unwrapped
    assert env.threshold == 3.0 and env._reset_noise_scale == 0.0
    for bad in (float("inf"), float("nan")):
        with pytest.raises(ValueError, match="must be finite"):
            SparseHopperParams(threshold=bad)
        with pytest.raises(ValueError, match="must be finite"):
            gym.make(ENV_ID, threshold=bad)


def _shift_torso(env: gym.Env, dx: float, x_speed: float) -> None:
    """Move the torso forward by ``dx`` and give it forward speed ``x_speed``."""
    u = env.unwrapped
    qpos, qvel = u.data.qpos.copy(), u.data.qvel.copy()
    qpos[0] += dx
    qvel[0] = x_speed
    u.set_state(qpos, qvel)


@pytest.mark.parametrize("x_offset", [1.95, 1.99, 2.0, 2.01])
def test_reward_is_one_exactly_past_the_threshold(x_offset: float) -> None:
    """+1 on a step exactly when x − x_init > 2.0; dense reward and x in `info` are Hopper-v5's."""
    env, ref = gym.make(ENV_ID), gym.make("Hopper-v5")
    rng = np.random.default_rng(0)
    for e in (env, ref):
        e.reset(seed=3)
        _shift_torso(e, x_offset, 0.5)
    rewards = []
    for _ in range(20):
        action = rng.uniform(-0.2, 0.2, 3)
        _, reward, terminated, _, info = env.step(action)
        _, dense, ref_terminated, _, ref_info = ref.step(action)
        x = info["x_position"] - env.unwrapped.init_qpos[0]
        assert reward == (1.0 if x > SPARSE_THRESHOLD else 0.0)
        assert info["dense_reward"] == dense
        assert info["x_position"] == ref_info["x_position"]
        assert terminated == ref_terminated
        assert set(ref_info) | {"dense_reward"} == set(info)
        rewards.append(reward)
        if terminated:
            break
    assert 0.0 in rewards or x_offset > 2.0
    assert 1.0 in rewards


def test_rewards_zero_from_the_start_and_terminates_like_hopper_v5() -> None:
    """From a reset no reward is earned; unhealthy states end episodes exactly as in Hopper-v5."""
    env, ref = gym.make(ENV_ID), gym.make("Hopper-v5")
    env.reset(seed=1)
    ref.reset(seed=1)
    rng = np.random.default_rng(1)
    steps = 0
    while steps < 1000:
        steps += 1
        action = rng.uniform(-1, 1, 3)
        obs, reward, terminated, truncated, _ = env.step(action)
        ref_obs, _, ref_terminated, ref_truncated, _ = ref.step(action)
        np.testing.assert_array_equal(obs, ref_obs)
        assert reward == 0.0
        assert (terminated, truncated) == (ref_terminated, ref_truncated)
        if terminated or truncated:
            break
    assert terminated and steps < 1000


def _state_at(task: SparseHopper, seed: int, x_offset: float, x_speed: float) -> np.ndarray:
    state = task.initial_state(seeding.np_random(seed)[0], 1)
    state[0, task._qpos.start] += x_offset
    state[0, task._qvel.start] = x_speed
    return state


@pytest.mark.parametrize(("seed", "x_offset"), [(0, 0.0), (5, 0.0), (7, 1.97), (11, 1.9)])
def test_batched_and_gym_forms_agree(task: SparseHopper, seed: int, x_offset: float) -> None:
    """Same seed, same actions: the batched task reproduces the Gymnasium env bit for bit
    (observation, sparse and dense rewards, forward displacement, termination)."""
    env = gym.make(ENV_ID)
    obs, _ = env.reset(seed=seed)
    state = task.initial_state(seeding.np_random(seed)[0], 1)
    np.testing.assert_array_equal(obs, task.observe(state)[0])
    if x_offset:
        _shift_torso(env, x_offset, 0.8)
        state = _state_at(task, seed, x_offset, 0.8)
    x = env.unwrapped.data.qpos[0]
    rng = np.random.default_rng(100 + seed)
    hits = 0
    for _ in range(1000):
        action = rng.uniform(-0.3, 0.3, 3)
        obs, reward, terminated, _, info = env.step(action)
        tr = task.step(state, action[None])
        state = tr.next_state
        np.testing.assert_array_equal(obs, task.observe(state)[0])
        assert reward == tr.reward[0] == tr.events["reached"][0]
        assert info["dense_reward"] == tr.events["dense_reward"][0]
        assert info["x_position"] - x == tr.events["forward_distance"][0]
        x = info["x_position"]
        assert terminated == bool(tr.terminated[0])
        hits += int(reward)
        if terminated:
            break
    assert terminated
    assert (hits > 0) == bool(x_offset)


def test_state_size_matches_mujoco(task: SparseHopper) -> None:
    """The state row is MuJoCo's time, qpos, qvel, act and warm-start vector."""
    import mujoco

    assert mujoco.mj_stateSize(task.env.model, task._spec) == task.state_dim == 19


def test_batched_step_equals_single_steps_and_is_pure(task: SparseHopper) -> None:
    """Stepping n copies at once equals stepping each alone, and the input state is left as
    it was, so the same states can be played twice (HT-SPG's coupled batches)."""
    rng = np.random.default_rng(4)
    state = task.initial_state(rng, 8)
    for _ in range(5):
        state = task.step(state, rng.uniform(-1, 1, (8, 3))).next_state
    before = state.copy()
    actions = rng.uniform(-2, 2, (8, 3))
    batch = task.step(state, actions)
    np.testing.assert_array_equal(state, before)
    again = task.step(state, actions)
    np.testing.assert_array_equal(again.next_state, batch.next_state)
    for i in range(8):
        single = task.step(state[i : i + 1], actions[i : i + 1])
        np.testing.assert_array_equal(single.next_state[0], batch.next_state[i])
        for key in batch.events:
            assert single.events[key][0] == batch.events[key][i]


def test_actions_are_clipped_before_the_physics(task: SparseHopper) -> None:
    """An action outside [-1, 1] acts as its clipped value."""
    state = task.initial_state(np.random.default_rng(2), 1)
    wide = task.step(state, np.array([[5.0, -3.0, 0.5]]))
    clipped = task.step(state, np.array([[1.0, -1.0, 0.5]]))
    np.testing.assert_array_equal(wide.next_state, clipped.next_state)
    assert wide.events["dense_reward"][0] == clipped.events["dense_reward"][0]


def test_rollout_reports_episode_measures(task: SparseHopper) -> None:
    """Through the shared rollout: lengths are steps survived, `forward_distance` sums to the
    torso's displacement and `dense_reward` to the dense return; coupled replays agree."""
    family = make_family("cauchy")
    policy = Policy(family, MLPLocation(task.obs_dim, task.act_dim), 0.3, learn_scale=True)
    rngs = [np.random.default_rng(s) for s in (0, 1)]
    theta = np.stack([policy.initial_params(r) for r in rngs])
    xi = draw_noise(task, family, rngs, 3, horizon=task.max_episode_steps)
    batch = rollout(task, policy, theta, xi)
    assert batch.env_steps == batch.length.sum() and (batch.length < 1000).all()
    assert batch.terminated.all()
    assert set(batch.events) == {"reached", "forward_distance", "dense_reward"}
    x0 = xi.initial_state[:, task._qpos.start]
    replay = rollout(task, policy, theta, xi)
    np.testing.assert_array_equal(replay.obs, batch.obs)
    for j in range(6):
        state = xi.initial_state[j : j + 1]
        steps = batch.trajectory == j
        for action in batch.action[steps]:
            state = task.step(state, action[None]).next_state
        np.testing.assert_allclose(
            batch.events["forward_distance"][j], state[0, task._qpos.start] - x0[j], atol=1e-12
        )
    assert np.all(batch.events["dense_reward"] > 0)
