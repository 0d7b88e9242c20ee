"""The sparse-reward tasks, registered with Gymnasium on ``import htspg``.

``TASKS`` maps the short CLI names to the batched dynamics; ``ENV_IDS`` maps them to the
Gymnasium ids (``gymnasium.make("htspg/Mario1D-v0")``). Sparse Hopper's Gymnasium face needs
MuJoCo, which is imported only when that env or the batched Hopper task is made.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from htspg.envs.base import BatchedTask, BatchedTaskEnv, Transition
from htspg.envs.hopper import SparseHopper
from htspg.envs.mario import Mario1D
from htspg.envs.mountain_car import PathologicalMountainCar
from htspg.envs.pendulum import SparsePendulum
from htspg.errors import choice_error

TASKS: dict[str, type[BatchedTask]] = {
    task.name: task for task in (Mario1D, PathologicalMountainCar, SparsePendulum, SparseHopper)
}
ENV_IDS: dict[str, str] = {name: task.env_id for name, task in TASKS.items()}

_ENTRY_POINTS = {
    "mario": "htspg.envs.mario:Mario1DEnv",
    "pmc": "htspg.envs.mountain_car:PathologicalMountainCarEnv",
    "pendulum": "htspg.envs.pendulum:SparsePendulumEnv",
    "hopper": "htspg.envs.hopper_env:SparseHopperEnv",
}


def register_envs() -> None:
    """Register every task with Gymnasium (idempotent)."""
    for name, task in TASKS.items():
        if task.env_id not in gym.registry:
            gym.register(
                id=task.env_id,
                entry_point=_ENTRY_POINTS[name],
                max_episode_steps=task.max_episode_steps,
            )


def canonical_env_name(name: str) -> str:
    """The short name of a task given its alias or its Gymnasium id."""
    if name in TASKS:
        return name
    for short, env_id in ENV_IDS.items():
        if name == env_id:
            return short
    raise choice_error("env", name, [*TASKS, *ENV_IDS.values()])


def make_task(name: str, **kwargs: Any) -> BatchedTask:
    """The batched dynamics of a task, by alias or Gymnasium id."""
    return TASKS[canonical_env_name(name)](**kwargs)


__all__ = [
    "ENV_IDS",
    "TASKS",
    "BatchedTask",
    "BatchedTaskEnv",
    "Mario1D",
    "PathologicalMountainCar",
    "SparseHopper",
    "SparsePendulum",
    "Transition",
    "canonical_env_name",
    "make_task",
    "register_envs",
]
