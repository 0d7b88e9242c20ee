"""Evaluation of policies on fresh, fixed-length episodes (docs/design.md §1 success measures),
in two modes side by side: the stochastic policy (``a = μ + σε``), and the deterministic one
that plays its location (``a = μ``, every standardized noise ``ε`` zero). Each mode draws its
episodes from its own random stream, so adding one never changes the other's numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial

import numpy as np
from numpy.typing import NDArray

from htspg.envs.base import BatchedTask
from htspg.policies import Policy
from htspg.rollout import Batch, draw_noise, rollout

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Evaluation:
    """Per-seed results of evaluation episodes (of one mode).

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
    deterministic: bool = False,
) -> Evaluation:
    """Run ``episodes`` episodes of ``task.max_episode_steps`` steps per seed, played by the
    rollout ``backend``: of the stochastic policy, or with ``deterministic`` of its location
    (the standardized noise all zeros; the initial states drawn from ``rngs`` as ever)."""
    xi = draw_noise(task, policy.family, rngs, episodes, horizon=task.max_episode_steps)
    if deterministic:
        xi = replace(xi, noise=np.zeros_like(xi.noise))
    return _summarize(task, rollout(task, policy, theta, xi, backend))


#: :func:`evaluate` of the deterministic policy (its location)
evaluate_deterministic = partial(evaluate, deterministic=True)


#: the evaluation modes by the prefix of their progress columns (``eval_*``, ``eval_det_*``)
#: and summary keys (``final_*``, ``final_det_*``)
MODES = {"": evaluate, "det_": evaluate_deterministic}
#: how figures, tables and ``htspg evaluate`` name the modes
MODE_LABELS = {"": "stochastic", "det_": "deterministic"}


def evaluate_modes(
    task: BatchedTask,
    policy: Policy,
    theta: Array,
    rngs: dict[str, list[np.random.Generator]],
    episodes: int,
    backend: str = "compiled",
) -> dict[str, Evaluation]:
    """Both modes of :data:`MODES`, mode ``m`` drawing from ``rngs[m]``, played by the
    rollout ``backend``."""
    return {
        mode: run(task, policy, theta, rngs[mode], episodes, backend)
        for mode, run in MODES.items()
    }


def _summarize(task: BatchedTask, batch: Batch) -> Evaluation:
    """Per-seed means of a batch of evaluation episodes."""
    events = {name: batch.per_seed(v) for name, v in batch.events.items()}
    return Evaluation(
        success_rate=events[task.success_event],
        mean_return=batch.per_seed(batch.episode_return),
        events=events,
        episode_length=batch.per_seed(batch.length.astype(np.float64)),
    )
