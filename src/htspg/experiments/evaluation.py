"""Evaluation of policies on fresh, fixed-length episodes (docs/design.md §1 success measures)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from htspg.envs.base import BatchedTask
from htspg.policies import Policy
from htspg.rollout import draw_noise, rollout

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Evaluation:
    """Per-seed results of evaluation episodes of the stochastic policy.

    Attributes:
        success_rate: mean over episodes of the task's success measure.
        mean_return: mean undiscounted episode return.
        events: mean over episodes of every task event (e.g. ``near_goal`` on PMC).
        episode_length: mean steps per episode.
    """

    success_rate: Array
    mean_return: Array
    events: dict[str, Array]
    episode_length: Array


def evaluate(
    task: BatchedTask,
    policy: Policy,
    theta: Array,
    rngs: list[np.random.Generator],
    episodes: int,
    backend: str = "compiled",
) -> Evaluation:
    """Run ``episodes`` episodes of ``task.max_episode_steps`` steps per seed (stochastic),
    played by the rollout ``backend``."""
    xi = draw_noise(task, policy.family, rngs, episodes, horizon=task.max_episode_steps)
    batch = rollout(task, policy, theta, xi, backend)
    events = {name: batch.per_seed(v) for name, v in batch.events.items()}
    return Evaluation(
        success_rate=events[task.success_event],
        mean_return=batch.per_seed(batch.episode_return),
        events=events,
        episode_length=batch.per_seed(batch.length.astype(np.float64)),
    )
