"""The sparse-reward tasks, registered with Gymnasium on ``import htspg``.

``TASKS`` maps the short CLI names to the batched dynamics; ``ENV_IDS`` maps them to the
Gymnasium ids (``gymnasium.make("htspg/Mario1D-v0")``). Both list every task passed to
:func:`register_task`: the built-in ones, and any a user adds, e.g. ::

    from htspg.envs import register_task

    register_task(MyTask)  # a BatchedTask subclass declaring name, env_id, entry_point, ...

Sparse Hopper's Gymnasium face needs MuJoCo, and ball_in_cup-catch's needs dm_control
through Shimmy; they are imported only when that env or its batched task is made (entry points
are strings, imported by ``gymnasium.make``).

The tasks that batch cheaply (``BatchedTask.has_native_vector``: the ``sparse-1d`` suite) also
get a ``vector_entry_point``, so that ``gymnasium.make_vec(env_id, num_envs=256)`` steps all
copies in one call of their batched dynamics (:mod:`htspg.envs.vector`).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

import gymnasium as gym

from htspg.envs.ball_in_cup import BallInCupCatch
from htspg.envs.base import BatchedTask, BatchedTaskEnv, Transition
from htspg.envs.gym_mountain_car import GymMountainCar
from htspg.envs.hopper import SparseHopper
from htspg.envs.hopper_params import SparseHopperParams
from htspg.envs.mario import Mario1D, MarioParams
from htspg.envs.mountain_car import PathologicalMountainCar, PathologicalMountainCarParams
from htspg.envs.pendulum import SparsePendulum, SparsePendulumParams
from htspg.envs.vector import vector_entry_point
from htspg.errors import choice_error

TASKS: dict[str, type[BatchedTask]] = {}


class _EnvIds(Mapping[str, str]):
    """A live view of ``TASKS``: task name → Gymnasium id, for tasks registered at any time."""

    def __getitem__(self, name: str) -> str:
        return TASKS[name].env_id

    def __iter__(self) -> Iterator[str]:
        return iter(TASKS)

    def __len__(self) -> int:
        return len(TASKS)

    def __repr__(self) -> str:
        return repr(dict(self))


ENV_IDS: Mapping[str, str] = _EnvIds()


def register_task(task_cls: type[BatchedTask]) -> type[BatchedTask]:
    """Add a task to ``TASKS`` and register its Gymnasium id; returns the class (a decorator).

    The class is checked first (:meth:`BatchedTask.check_declaration`). Registering the same
    class again does nothing; another class under a name or id already taken is a ValueError.
    The Gymnasium id gets the task's ``entry_point`` and ``max_episode_steps``; the entry point
    is a string, so the face's module (MuJoCo, for Hopper) is imported only by ``gym.make``.
    A task with ``has_native_vector()`` also gets the ``vector_entry_point``
    ``htspg.envs.vector:<Class>VectorEnv``, which ``gym.make_vec`` then uses by default.
    """
    task_cls.check_declaration()
    name, env_id = task_cls.name, task_cls.env_id
    for other in TASKS.values():
        if other is not task_cls and (other.name == name or other.env_id == env_id):
            raise ValueError(
                f"task {task_cls.__name__} ({name!r}, {env_id!r}) clashes with "
                f"{other.__name__} ({other.name!r}, {other.env_id!r})"
            )
    spec = gym.registry.get(env_id)
    if spec is not None and spec.entry_point != task_cls.entry_point:
        raise ValueError(
            f"Gymnasium id {env_id!r} is registered with entry point {spec.entry_point!r}, "
            f"not {task_cls.name!r}'s {task_cls.entry_point!r}"
        )
    vector = vector_entry_point(task_cls) if task_cls.has_native_vector() else None
    if spec is None:
        gym.register(
            id=env_id,
            entry_point=task_cls.entry_point,
            vector_entry_point=vector,
            max_episode_steps=task_cls.max_episode_steps,
        )
    elif vector is not None and spec.vector_entry_point is None:
        spec.vector_entry_point = vector
    TASKS[name] = task_cls
    return task_cls


def register_envs() -> None:
    """Register every task of ``TASKS`` with Gymnasium (idempotent)."""
    for task in list(TASKS.values()):
        register_task(task)


def canonical_env_name(name: str) -> str:
    """The short name of a task given its alias or its Gymnasium id."""
    if name in TASKS:
        return name
    for short, env_id in ENV_IDS.items():
        if name == env_id:
            return short
    raise choice_error("env", name, [*TASKS, *ENV_IDS.values()])


def make_task(name: str, **kwargs: Any) -> BatchedTask:
    """The batched dynamics of a task, by alias or Gymnasium id; kwargs are its parameters."""
    return TASKS[canonical_env_name(name)](**kwargs)


for _task in (
    Mario1D,
    PathologicalMountainCar,
    SparsePendulum,
    SparseHopper,
    GymMountainCar,
    BallInCupCatch,
):
    register_task(_task)
del _task

__all__ = [
    "ENV_IDS",
    "TASKS",
    "BallInCupCatch",
    "BatchedTask",
    "BatchedTaskEnv",
    "GymMountainCar",
    "Mario1D",
    "MarioParams",
    "PathologicalMountainCar",
    "PathologicalMountainCarParams",
    "SparseHopper",
    "SparseHopperParams",
    "SparsePendulum",
    "SparsePendulumParams",
    "Transition",
    "canonical_env_name",
    "make_task",
    "register_envs",
    "register_task",
]
