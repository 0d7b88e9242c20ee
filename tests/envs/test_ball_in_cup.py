"""DeepMind Control's ball_in_cup-catch: the batched form against Shimmy's env, step by step,
its seeding, the Gymnasium face, and an SB3 peer trained through htspg's peer path."""

from __future__ import annotations

import ctypes.util
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from htspg import cli
from htspg.envs import ENV_IDS, TASKS, make_task
from htspg.envs.ball_in_cup import (
    JOINTS,
    SHIMMY_ID,
    BallInCupCatch,
    BallInCupCatchEnv,
    dm_control_rng,
)
from htspg.errors import HtspgError

ENV_ID = "htspg/BallInCupCatch-v0"


@pytest.fixture(scope="module")
def task() -> BallInCupCatch:
    """One batched task for the module (building it loads dm_control's model)."""
    return BallInCupCatch()


def _shimmy() -> gym.Env:
    """Shimmy's env as its users make it (without Gymnasium's passive checker's warnings)."""
    return gym.make(SHIMMY_ID, disable_env_checker=True)


def _flat(obs: dict[str, np.ndarray]) -> np.ndarray:
    return np.concatenate([obs["position"], obs["velocity"]])


def test_registered_as_a_task_of_its_own_suite() -> None:
    """`ball-in-cup` is its alias; a 1000-step limit; no 1-D suite, so the 1-D figures and
    `--with-peers` leave it out; the SB3 peers train on the face itself."""
    assert ENV_IDS["ball-in-cup"] == ENV_ID and TASKS["ball-in-cup"] is BallInCupCatch
    assert gym.registry[ENV_ID].max_episode_steps == BallInCupCatch.max_episode_steps == 1000
    assert BallInCupCatch.suite != "sparse-1d" and not BallInCupCatch.has_native_vector()
    assert BallInCupCatch.train_env_id == ENV_ID
    assert BallInCupCatch.budget == 100_000 and BallInCupCatch.event_reduce == {"in_cup": "mean"}
    assert isinstance(make_task(ENV_ID), BallInCupCatch)


def test_import_htspg_does_not_import_dm_control() -> None:
    """Registration is lazy: dm_control, Shimmy and MuJoCo load only when the task is built."""
    modules = "('mujoco', 'dm_control', 'shimmy')"
    code = f"import sys, htspg; print(any(m in sys.modules for m in {modules}))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_model_timing_and_state_size_are_dm_controls(task: BallInCupCatch) -> None:
    """Ten 0.002 s substeps a 0.02 s control step, dm_control's legacy stepping, 1000 steps in
    its 20 s limit; a state row is MuJoCo's integration state of the model."""
    import mujoco

    env = _shimmy().unwrapped._env
    assert task.n_sub_steps == env._n_sub_steps == 10
    assert env.physics.legacy_step and env._step_limit == task.max_episode_steps
    assert mujoco.mj_stateSize(task._model, task._spec) == task.state_dim == 37


@pytest.mark.parametrize(("seed", "steps", "bound"), [(0, 1000, 1.0), (1, 300, 1.0), (4, 300, 2.0)])
def test_batched_form_equals_shimmys_env(
    task: BallInCupCatch, seed: int, steps: int, bound: float
) -> None:
    """From the state Shimmy's `reset(seed)` starts from, with the same random actions, the
    batched task gives Shimmy's physics state, observation, reward and ending bit for bit; an
    action beyond [-1, 1] acts as clipped (MuJoCo clamps the controls; no control cost)."""
    env = _shimmy()
    obs, _ = env.reset(seed=seed)
    physics = env.unwrapped._env.physics
    state = task.initial_state(dm_control_rng(seed), 1)
    np.testing.assert_array_equal(physics.get_state(task._spec), state[0])
    np.testing.assert_array_equal(_flat(obs), task.observe(state)[0])
    rng = np.random.default_rng(100 + seed)
    for t in range(steps):
        action = rng.uniform(-bound, bound, task.act_dim)
        obs, reward, terminated, truncated, _ = env.step(action)
        tr = task.step(state, action[None])
        state = tr.next_state
        mujoco_state = physics.get_state(task._spec)
        if bound > 1.0:  # the controls in the state are as given there, clipped here
            np.testing.assert_array_equal(mujoco_state[:13], state[0, :13])
        else:
            np.testing.assert_array_equal(mujoco_state, state[0])
        np.testing.assert_array_equal(_flat(obs), task.observe(state)[0])
        assert reward == tr.reward[0] == tr.events["in_cup"][0]
        assert terminated is bool(tr.terminated[0]) is False
        assert truncated == (t == task.max_episode_steps - 1)


def test_rewards_of_both_kinds_are_compared() -> None:
    """The parity episodes (seeds 0 and 1, their actions) see the ball in the cup on some
    steps and out of it on others, so both values of the reward are compared."""
    env = _shimmy()
    rewards = set()
    for seed in (0, 1):
        env.reset(seed=seed)
        rng = np.random.default_rng(100 + seed)
        for _ in range(300):
            rewards.add(env.step(rng.uniform(-1.0, 1.0, 2))[1])
    assert rewards == {0.0, 1.0}


def test_seeding_is_the_rngs_alone(task: BallInCupCatch) -> None:
    """Same generator seed, same states, observations and rewards; another seed differs;
    `initial_state(rng, n)` equals n single draws; only collision-free starts are drawn."""

    def run(seed: int) -> list[np.ndarray]:
        rng = np.random.default_rng(seed)
        state = task.initial_state(rng, 4)
        out = [state]
        for _ in range(50):
            tr = task.step(state, rng.uniform(-1.0, 1.0, (4, task.act_dim)))
            state = tr.next_state
            out += [state, task.observe(state), tr.reward]
        return out

    first, second, other = run(3), run(3), run(4)
    assert all(np.array_equal(x, y) for x, y in zip(first, second, strict=True))
    assert not np.array_equal(first[0], other[0])
    rng = np.random.default_rng(9)
    singles = np.concatenate([task.initial_state(rng, 1) for _ in range(5)])
    np.testing.assert_array_equal(task.initial_state(np.random.default_rng(9), 5), singles)
    import mujoco

    data = task._data
    for row in task.initial_state(np.random.default_rng(5), 20):
        mujoco.mj_setState(task._model, data, row, task._spec)
        mujoco.mj_forward(task._model, data)
        assert data.ncon == 0
        ball_x, ball_z = row[task._obs_columns[2:4]]
        assert -0.2 <= ball_x <= 0.2 and 0.2 <= ball_z <= 0.5


def test_batched_step_equals_single_steps_and_is_pure(task: BallInCupCatch) -> None:
    """Stepping n copies at once equals stepping each alone and leaves the input as it was,
    so the same states can be played twice (the rollout's compaction, HT-SPG's pairs)."""
    rng = np.random.default_rng(4)
    state = task.initial_state(rng, 6)
    for _ in range(20):
        state = task.step(state, rng.uniform(-1, 1, (6, 2))).next_state
    before = state.copy()
    actions = rng.uniform(-1, 1, (6, 2))
    batch = task.step(state, actions)
    np.testing.assert_array_equal(state, before)
    np.testing.assert_array_equal(task.step(state, actions).next_state, batch.next_state)
    for i in range(6):
        single = task.step(state[i : i + 1], actions[i : i + 1])
        np.testing.assert_array_equal(single.next_state[0], batch.next_state[i])
        assert single.reward[0] == batch.reward[i]
    kept = task.step(state[[1, 4]], actions[[1, 4]])
    np.testing.assert_array_equal(kept.next_state, batch.next_state[[1, 4]])


def test_an_unstable_simulation_is_an_error(task: BallInCupCatch) -> None:
    """A state MuJoCo flags (a velocity of 10³⁰) raises, as dm_control's PhysicsError does,
    instead of the silent reset MuJoCo makes; every time, not only the first."""
    state = task.initial_state(np.random.default_rng(0), 2)
    state[1, task._obs_columns[4]] = 1e30
    for _ in range(2):
        with pytest.raises(HtspgError, match="mjWARN_BADQVEL"):
            task.step(state, np.zeros((2, 2)))
    task.step(state[:1], np.zeros((1, 2)))  # a sound state steps as before


def test_face_is_shimmys_env_flattened_in_joint_order() -> None:
    """The face's observation is `position` then `velocity`, each in the joint order
    cup_x, cup_z, ball_x, ball_z, as Shimmy's `Dict` flattened; episodes match Shimmy's."""
    face, ref = gym.make(ENV_ID), _shimmy()
    assert face.observation_space == gym.spaces.Box(-np.inf, np.inf, (8,), np.float64)
    assert face.action_space == ref.action_space
    obs, _ = face.reset(seed=2)
    ref_obs, _ = ref.reset(seed=2)
    named = face.unwrapped.physics.named.data
    np.testing.assert_array_equal(
        obs, np.concatenate([named.qpos[list(JOINTS)], named.qvel[list(JOINTS)]])
    )
    np.testing.assert_array_equal(obs, _flat(ref_obs))
    for action in np.random.default_rng(0).uniform(-1, 1, (50, 2)):
        obs, reward, terminated, truncated, info = face.step(action)
        ref_obs, ref_reward, *ending, _ = ref.step(action)
        np.testing.assert_array_equal(obs, _flat(ref_obs))
        assert reward == ref_reward == info["in_cup"]
        assert [terminated, truncated] == ending


@pytest.mark.filterwarnings("ignore:.*Box observation space m.* value is -?infinity")
def test_face_passes_gymnasiums_checker_and_takes_its_render_modes() -> None:
    """Gymnasium's env checker accepts the face; render_mode None or "rgb_array" is taken,
    another is refused by name."""
    env = gym.make(ENV_ID)
    check_env(env.unwrapped, skip_render_check=True)
    env.reset(seed=0)
    assert env.render_mode is None and env.render() is None
    assert gym.make(ENV_ID, render_mode="rgb_array").render_mode == "rgb_array"
    with pytest.raises(HtspgError, match="render_mode='human' is not supported"):
        BallInCupCatchEnv(render_mode="human")


def _offscreen_backend() -> str | None:
    """An offscreen GL MuJoCo can render with here: OSMesa (make render-deps), else Mesa's
    EGL, else None."""
    if ctypes.util.find_library("OSMesa"):
        return "osmesa"
    if ctypes.util.find_library("EGL") and ctypes.util.find_library("EGL_mesa"):
        return "egl"
    return None


@pytest.mark.skipif(_offscreen_backend() is None, reason="needs OSMesa or Mesa's EGL")
def test_face_renders_frames_offscreen() -> None:
    """With render_mode="rgb_array" the face returns dm_control's camera image."""
    code = (
        "import gymnasium as gym, htspg\n"
        "env = gym.make('htspg/BallInCupCatch-v0', render_mode='rgb_array',"
        " render_kwargs={'width': 64, 'height': 48})\n"
        "env.reset(seed=0)\n"
        "frame = env.render()\n"
        "print(frame.shape, frame.dtype, int(frame.std() > 0))\n"
    )
    env = {**os.environ, "MUJOCO_GL": _offscreen_backend() or ""}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    assert out.stdout.strip() == "(48, 64, 3) uint8 1"


def test_sb3_sac_peer_trains_on_the_face_and_evaluates_in_both_modes(tmp_path: Path) -> None:
    """`htspg train --env ball-in-cup --algo sb3-sac`: SB3's SAC trains on the flattened
    Shimmy env and is evaluated on the batched task, stochastic and deterministic."""
    args = ["train", "--env", "ball-in-cup", "--algo", "sb3-sac", "--policy", "gaussian"]
    args += ["--max-env-steps", "300", "--eval-every-steps", "300"]
    args += ["--eval-episodes", "1", "--final-eval-episodes", "1", "--out", str(tmp_path)]
    assert cli.main(args) == 0
    folder = tmp_path / "ball-in-cup" / "sb3-sac-gaussian" / "seed_0"
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["env_steps"] == 300
    for mode in ("", "det_"):
        assert 0.0 <= summary[f"final_{mode}success_rate"] <= 1.0
        success = summary[f"final_{mode}success_rate"]
        assert summary[f"final_{mode}mean_return"] == pytest.approx(1000 * success)
        assert summary[f"final_{mode}episode_length"] == 1000.0
    rows = (folder / "progress.csv").read_text().splitlines()
    assert len(rows) == 3 and "eval_det_success_rate" in rows[0]  # header, step 0, step 300
    sb3_json = json.loads((folder / "sb3.json").read_text())
    assert (sb3_json["class"], sb3_json["policy"]) == ("SAC", "SACPolicy")
    from stable_baselines3 import SAC

    model = SAC.load(folder / "model.zip", device="cpu")
    assert model.observation_space == gym.make(ENV_ID).observation_space  # the face's Box


def test_native_htspg_iterates_on_it(task: BallInCupCatch) -> None:
    """htspg's own algorithms take the task as they take Sparse Hopper: HT-SPG with an MLP
    Cauchy policy iterates on the numpy rollout; fixed-horizon episodes run their full length
    (nothing terminates) and replay exactly from the same noise."""
    from htspg.algorithms import HTSPG, Sampler
    from htspg.distributions import make_family
    from htspg.policies import MLPLocation, Policy
    from htspg.rollout import rollout

    policy = Policy(make_family("cauchy"), MLPLocation(task.obs_dim, task.act_dim), 0.3)
    rng = np.random.default_rng(0)
    theta = policy.initial_params(rng)[None]
    sampler = Sampler(task, policy, [rng], batch_size=2, gamma=0.95)
    algo = HTSPG(lr=1e-3)
    state = algo.initial_state(theta)
    for _ in range(2):
        state, stats = algo.iterate(state, sampler)
        assert int(stats.env_steps.sum()) > 0
    assert not np.array_equal(state["theta"], theta)
    xi = sampler.draw(horizon=50)
    batch = rollout(task, policy, state["theta"], xi)
    assert (batch.length == 50).all() and not batch.terminated.any()
    assert (
        set(batch.events) == {"in_cup"}
        and ((0 <= batch.events["in_cup"]) & (batch.events["in_cup"] <= 1)).all()
    )
    np.testing.assert_array_equal(rollout(task, policy, state["theta"], xi).obs, batch.obs)


def test_without_shimmy_the_error_says_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    """Building the task without Shimmy (or dm_control) is one clear line naming the extra."""
    monkeypatch.setitem(sys.modules, "shimmy", None)  # `import shimmy` raises ImportError
    with pytest.raises(HtspgError, match=r"pip install 'htspg\[dmc\]'"):
        BallInCupCatch()
    with pytest.raises(HtspgError, match=r"pip install 'htspg\[dmc\]'"):
        BallInCupCatchEnv()
