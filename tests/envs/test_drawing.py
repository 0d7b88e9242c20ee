"""The tasks' frames under ``render_mode="rgb_array"`` and Gymnasium's render conventions:
every registered env takes ``render_mode``, the 1-D tasks draw frames that show the state,
Gymnasium's render wrappers and SB3's ``SubprocVecEnv`` run them."""

from __future__ import annotations

import gymnasium as gym
import imageio.v3 as iio
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import RenderCollection
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv

from htspg.envs import TASKS, BatchedTask, BatchedTaskEnv, Mario1D
from htspg.envs.drawing import AGENT, HEIGHT, WIDTH, Canvas
from htspg.errors import HtspgError

DRAWN = [name for name, task in TASKS.items() if task.draws_frames()]
ALL = list(TASKS)


def _agent_column(frame: np.ndarray) -> float:
    """The mean column of the agent's pixels."""
    rows, cols = np.nonzero((frame == AGENT).all(axis=2))
    assert len(cols) > 0, "the agent is not in the frame"
    return float(cols.mean())


def test_the_1d_tasks_draw_frames() -> None:
    """Mario, PMC, Sparse Pendulum and MountainCarContinuous draw; Sparse Hopper films
    through MuJoCo instead."""
    assert DRAWN == ["mario", "pmc", "pendulum", "mcc"]


@pytest.mark.parametrize("name", DRAWN)
def test_rgb_array_frames_pass_gymnasiums_checks(name: str) -> None:
    """gym.make(id, render_mode="rgb_array"): check_env passes with its render check, and
    render() gives a uint8 frame that shows the agent."""
    env = gym.make(TASKS[name].env_id, render_mode="rgb_array")
    check_env(env.unwrapped)
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8 and frame.shape == (HEIGHT, WIDTH, 3)
    _agent_column(frame)
    env.close()


def test_a_frame_follows_the_state() -> None:
    """Mario's agent is drawn where the state puts it: left as it walks left."""
    env = gym.make("htspg/Mario1D-v0", render_mode="rgb_array")
    env.reset(seed=0)
    before = _agent_column(env.render())
    for _ in range(3):
        env.step(np.array([-0.1], dtype=np.float32))
    after = _agent_column(env.render())
    # 0.3 of the track's 1.1 units over the frame's drawable width
    assert before - after == pytest.approx(0.3 / 1.1 * (WIDTH - 1 - 48), abs=2)


@pytest.mark.parametrize("name", ALL)
def test_every_env_takes_render_mode(name: str) -> None:
    """None (the default) renders nothing; an unknown mode is one clear error; Sparse Hopper
    hands "rgb_array" to Gymnasium's Hopper (filming needs OpenGL, not checked here)."""
    env_id = TASKS[name].env_id
    env = gym.make(env_id)
    assert env.unwrapped.render_mode is None
    env.reset(seed=0)
    assert env.render() is None
    env.close()
    env = gym.make(env_id, render_mode="rgb_array")
    assert env.unwrapped.render_mode == "rgb_array"
    check_env(env.unwrapped, skip_render_check=True)
    env.close()
    with pytest.raises(HtspgError, match="render_mode='pixels' is not supported; allowed: None"):
        gym.make(env_id, render_mode="pixels")


def test_a_task_without_frames_refuses_rgb_array() -> None:
    """A task that draws nothing (a user's, say) takes render_mode=None only."""

    class Blind(Mario1D):
        frame = BatchedTask.frame  # draws nothing

    assert not Blind.draws_frames()

    class BlindEnv(BatchedTaskEnv):
        task_class = Blind

    assert BlindEnv().render_mode is None
    with pytest.raises(HtspgError, match="draws no frame"):
        BlindEnv(render_mode="rgb_array")


def test_frames_make_a_video(tmp_path) -> None:
    """An episode's frames, collected by Gymnasium's RenderCollection ("rgb_array_list"),
    written as an animated GIF by imageio and read back frame for frame."""
    env = gym.make("htspg/SparsePendulum-v0", render_mode="rgb_array_list", max_episode_steps=12)
    env.reset(seed=1)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    assert isinstance(env, RenderCollection) or isinstance(env.env, RenderCollection)
    frames = env.render()
    assert len(frames) == 13  # the reset's frame and one per step
    path = tmp_path / "episode.gif"
    iio.imwrite(path, np.stack(frames), duration=1000 / 30, loop=0)
    back = iio.imread(path)
    assert back.shape == (13, HEIGHT, WIDTH, 3)
    assert not np.array_equal(back[0], back[-1])  # the pendulum moved
    env.close()


def test_the_native_vector_env_renders_every_copy() -> None:
    """gym.make_vec(id, n, render_mode="rgb_array"): one frame per copy."""
    envs = gym.make_vec("htspg/PathologicalMountainCar-v0", num_envs=3, render_mode="rgb_array")
    envs.reset(seed=0)
    frames = envs.render()
    assert len(frames) == 3 and all(f.shape == (HEIGHT, WIDTH, 3) for f in frames)
    envs.close()


def test_the_canvas_maps_the_box_onto_the_frame() -> None:
    """The box's corners land on the margin's corners, y upwards."""
    canvas = Canvas((0.0, 2.0), (-1.0, 1.0), margin=10)
    cols, rows = canvas.to_pixels([0.0, 2.0], [1.0, -1.0])
    assert cols.tolist() == [10, WIDTH - 11] and rows.tolist() == [10, HEIGHT - 11]


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_sb3_subproc_vec_env_runs_every_task() -> None:
    """SB3's make_vec_env(..., vec_env_cls=SubprocVecEnv), which makes each env with
    render_mode="rgb_array", runs every registered task for a few steps: forked workers (a
    few milliseconds to start), and once SB3's default start method, forkserver, whose worker
    imports htspg through the id's module prefix (it re-runs the main module, which here is
    pytest's, not a script that imports htspg) and starts in seconds."""
    runs = [(f"htspg:{TASKS[name].env_id}", 2, "fork") for name in ALL]
    runs.append(("htspg:htspg/Mario1D-v0", 1, None))
    for env_id, n_envs, start_method in runs:
        envs = make_vec_env(
            env_id,
            n_envs=n_envs,
            seed=0,
            vec_env_cls=SubprocVecEnv,
            vec_env_kwargs={"start_method": start_method},
        )
        try:
            envs.reset()
            for _ in range(3):
                actions = np.stack([envs.action_space.sample() for _ in range(n_envs)])
                obs, _, _, _ = envs.step(actions)
            assert obs.shape == (n_envs, *envs.observation_space.shape)
        finally:
            envs.close()
