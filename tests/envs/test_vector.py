"""The native vector env against Gymnasium's ``SyncVectorEnv``, step by step.

Every task registered with a ``vector_entry_point`` (the list comes from Gymnasium's registry)
is stepped twice in lockstep, as ``gym.make_vec(..., vectorization_mode="vector_entry_point")``
and as ``gym.make_vec(..., vectorization_mode="sync")``, with the same seeds and the same
actions, over several episodes with resets: observations, rewards, terminations, truncations,
``infos`` (final observations included) and the copies' random streams must be identical, in
each of Gymnasium's autoreset modes. A toy task registered here checks that a user's task gets
the entry point too and exercises terminations and random initial states.
"""

from __future__ import annotations

import pickle
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from htspg.envs import ENV_IDS, TASKS, BatchedTask, BatchedTaskEnv, Transition, register_task
from htspg.envs.base import Array
from htspg.envs.vector import BatchedVectorEnv, vector_env_class

MODES = [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED]
NUM_ENVS = 6


class ToyHop(BatchedTask):
    """s ~ U(-0.2, 0.2); s' = s + a; done (reward 1) once |s'| > 0.3: short episodes, random
    starts, terminations and truncations both."""

    name = "toy-hop"
    env_id = "htspg-test/ToyHop-v0"
    entry_point = f"{__name__}:ToyHopEnv"
    native_vector = True  # not of the sparse-1d suite: declared
    state_dim = 1
    observation_low = (-1.0,)
    observation_high = (1.0,)
    action_low = (-0.1,)
    action_high = (0.1,)
    max_episode_steps = 12
    event_reduce = {"out": "any", "left": "mean"}
    success_event = "out"
    title = "Toy hop"
    success_label = "success rate (out)"

    def initial_state(self, rng: np.random.Generator, n: int) -> Array:
        """A random start, so that each copy's stream shows."""
        return rng.uniform(-0.2, 0.2, size=(n, 1))

    def step(self, state: Array, action: Array) -> Transition:
        """Hop; done and paid once out of ±0.3."""
        next_state = state + self.clip_action(action)
        out = np.abs(next_state[:, 0]) > 0.3
        left = (next_state[:, 0] < 0).astype(np.float64)
        return Transition(next_state, out.astype(np.float64), out, {"out": out * 1.0, "left": left})


class ToyHopEnv(BatchedTaskEnv):
    """Gymnasium face of :class:`ToyHop`."""

    task_class = ToyHop


@pytest.fixture(scope="module")
def toy() -> Iterator[type[BatchedTask]]:
    assert ToyHop.env_id not in gym.registry
    try:
        yield register_task(ToyHop)
    finally:
        TASKS.pop(ToyHop.name, None)
        gym.registry.pop(ToyHop.env_id, None)


def vector_ids() -> list[str]:
    """The htspg ids Gymnasium's registry has with a vector entry point."""
    return [
        env_id for env_id in ENV_IDS.values() if gym.spec(env_id).vector_entry_point is not None
    ]


def assert_same(a: Any, b: Any, where: str = "") -> None:
    """Equal values of the same types: arrays (dtype and shape too), dicts, object arrays."""
    assert type(a) is type(b), (where, type(a), type(b))
    if isinstance(a, tuple | list):
        assert len(a) == len(b), (where, len(a), len(b))
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, dict):
        assert set(a) == set(b), (where, sorted(a), sorted(b))
        for key in a:
            assert_same(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, (where, a.dtype, b.dtype)
        if a.dtype == object:
            for i, (x, y) in enumerate(zip(a, b, strict=True)):
                assert_same(x, y, f"{where}[{i}]")
        else:
            assert np.array_equal(a, b), (where, a, b)
    else:
        assert a == b, (where, a, b)


def make_pair(env_id: str, mode: AutoresetMode, **kwargs: Any) -> tuple[Any, Any]:
    """The native and the sync vector env of ``env_id`` in autoreset ``mode``."""
    native = gym.make_vec(
        env_id,
        num_envs=NUM_ENVS,
        vectorization_mode="vector_entry_point",
        autoreset_mode=mode,
        **kwargs,
    )
    sync = gym.make_vec(
        env_id,
        num_envs=NUM_ENVS,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": mode},
        **kwargs,
    )
    assert isinstance(native.unwrapped, BatchedVectorEnv)
    assert isinstance(sync, gym.vector.SyncVectorEnv)
    assert native.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"] == mode
    assert native.single_observation_space == sync.single_observation_space
    assert native.single_action_space == sync.single_action_space
    assert native.observation_space == sync.observation_space
    assert native.action_space == sync.action_space
    return native, sync


def lockstep(native: Any, sync: Any, steps: int, seed: int) -> dict[str, int]:
    """Step both envs ``steps`` times with the same actions (1.5× the action range, so clipping
    shows); reset both now and then with each kind of seed. Counts what happened."""
    rng = np.random.default_rng(seed)
    space = sync.single_action_space
    mid, half = (space.low + space.high) / 2, (space.high - space.low) / 2
    assert_same(native.reset(seed=seed), sync.reset(seed=seed), "reset")
    counts = {"terminated": 0, "truncated": 0, "done": 0, "final_obs": 0}
    disabled = sync.metadata["autoreset_mode"] == AutoresetMode.DISABLED
    for t in range(steps):
        if t == steps // 2:  # reset all mid-episode: seeds per copy, some None
            seeds = [seed + 100 + i if i % 2 else None for i in range(NUM_ENVS)]
            assert_same(native.reset(seed=seeds), sync.reset(seed=seeds), f"reset {t}")
        if t == 3 * steps // 4:  # and once without seeds: the streams go on
            assert_same(native.reset(), sync.reset(), f"reset {t}")
        actions = rng.uniform(mid - 1.5 * half, mid + 1.5 * half, (NUM_ENVS, *space.shape))
        actions = actions.astype(np.float32)
        a, b = native.step(actions), sync.step(actions)
        assert_same(a, b, f"step {t}")
        _, _, terminated, truncated, infos = b
        counts["terminated"] += int(terminated.sum())
        counts["truncated"] += int(truncated.sum())
        counts["final_obs"] += int(infos.get("_final_obs", np.zeros(1, bool)).sum())
        done = terminated | truncated
        counts["done"] += int(done.sum())
        if disabled and done.any():
            options = {"reset_mask": done.copy()}
            assert_same(
                native.reset(options=dict(options)), sync.reset(options=options), f"mask {t}"
            )
    for x, y in zip(native.unwrapped.np_random, sync.np_random, strict=True):
        assert x.bit_generator.state == y.bit_generator.state
    assert native.unwrapped.np_random_seed == sync.np_random_seed
    return counts


def test_native_tasks_have_a_vector_entry_point_and_hopper_does_not() -> None:
    """The sparse-1d suite's tasks are registered with one; Sparse Hopper stays on sync."""
    ids = vector_ids()
    suite = [cls.env_id for cls in TASKS.values() if cls.suite == "sparse-1d"]
    assert sorted(ids) == sorted(suite) and len(ids) >= 3
    assert gym.spec("htspg/SparseHopper-v0").vector_entry_point is None
    for env_id in ids:  # without a mode, make_vec takes the vector entry point
        env = gym.make_vec(env_id, num_envs=3)
        assert isinstance(env, BatchedVectorEnv) and env.num_envs == 3
        assert env.max_episode_steps == gym.spec(env_id).max_episode_steps
        assert env.spec is not None and env.spec.id == env_id
        env.close()


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
@pytest.mark.parametrize("env_id", vector_ids())
def test_native_matches_sync_over_episodes(env_id: str, mode: AutoresetMode) -> None:
    """Two full episodes' worth of steps at the registered limit, with resets between."""
    native, sync = make_pair(env_id, mode)
    counts = lockstep(native, sync, 2 * gym.spec(env_id).max_episode_steps + 7, seed=3)
    assert counts["truncated"] + counts["terminated"] > 0
    if mode == AutoresetMode.SAME_STEP:
        assert counts["final_obs"] == counts["done"]


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
@pytest.mark.parametrize("env_id", vector_ids())
def test_native_matches_sync_with_a_short_limit(env_id: str, mode: AutoresetMode) -> None:
    """``max_episode_steps`` given to make_vec truncates both the same: many episodes."""
    native, sync = make_pair(env_id, mode, max_episode_steps=9)
    counts = lockstep(native, sync, 60, seed=11)
    assert counts["truncated"] > 0


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_a_users_task_gets_the_vector_entry_point(
    toy: type[BatchedTask], mode: AutoresetMode
) -> None:
    """register_task gives a declared task the entry point; its episodes end both ways."""
    spec = gym.spec(toy.env_id)
    assert spec.vector_entry_point == f"htspg.envs.vector:{toy.__name__}VectorEnv"
    assert toy.env_id in vector_ids()
    native, sync = make_pair(toy.env_id, mode)
    counts = lockstep(native, sync, 80, seed=5)
    assert counts["terminated"] > 0 and counts["truncated"] > 0


def test_task_parameters_reach_the_copies() -> None:
    """Keyword arguments of make_vec are the task's parameters, as for gym.make."""
    native, sync = make_pair("htspg/PathologicalMountainCar-v0", MODES[0], start=-1.0)
    assert native.unwrapped.task.params.start == -1.0
    lockstep(native, sync, 30, seed=0)


def test_direct_construction_and_pickling() -> None:
    """``BatchedVectorEnv(n, task=...)`` without Gymnasium's registry; the generated classes
    are found by name (pickle), and a task class's is always the same."""
    from htspg.envs import PathologicalMountainCar

    env = BatchedVectorEnv(4, task=PathologicalMountainCar(start=0.0))
    assert env.max_episode_steps == 500 and env.observation_space.shape == (4, 1)
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and np.all(obs == 0.0) and info == {}
    cls = vector_env_class(PathologicalMountainCar)
    assert cls is vector_env_class(PathologicalMountainCar)
    assert pickle.loads(pickle.dumps(cls)) is cls and cls.task_class is PathologicalMountainCar
    assert cls(2, start=0.5).task.params.start == 0.5


def test_misuse_is_refused() -> None:
    """Stepping before reset, a bad reset mask or seed list, bad sizes: as SyncVectorEnv."""
    env = vector_env_class(TASKS["mario"])(3)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros((3, 1), np.float32))
    with pytest.raises(ValueError, match="length must match num_envs=3"):
        env.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="at least one True"):
        env.reset(options={"reset_mask": np.zeros(3, bool)})
    with pytest.raises(TypeError, match="dtype=np.bool_"):
        env.reset(options={"reset_mask": np.zeros(3, int)})
    with pytest.raises(ValueError, match="num_envs"):
        BatchedVectorEnv(0, task=TASKS["mario"]())
    with pytest.raises(TypeError, match="needs task"):
        BatchedVectorEnv(2)
    with pytest.raises(TypeError, match="either a task or its parameters"):
        BatchedVectorEnv(2, task=TASKS["mario"](), start=0.5)


def test_native_vector_declaration() -> None:
    """``native_vector`` must be None or a bool; a task may opt out."""

    class NoVector(ToyHop):
        name, env_id, native_vector = "no-vector", "htspg-test/NoVector-v0", False

    assert not NoVector.has_native_vector() and ToyHop.has_native_vector()
    try:
        register_task(NoVector)
        assert gym.spec(NoVector.env_id).vector_entry_point is None
    finally:
        TASKS.pop(NoVector.name, None)
        gym.registry.pop(NoVector.env_id, None)

    class Odd(ToyHop):
        name, env_id, native_vector = "odd", "htspg-test/Odd-v0", "yes"

    with pytest.raises(ValueError, match="native_vector"):
        Odd.check_declaration()
