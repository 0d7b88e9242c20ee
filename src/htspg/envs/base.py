"""The batched task interface and the thin Gymnasium face shared by the 1-D tasks.

Each task writes its dynamics once, as array functions over N copies:
``initial_state(rng, n)``, ``observe(state)`` and ``step(state, action)``. Training steps
thousands of copies at once through these; :class:`BatchedTaskEnv` runs a single copy of the
very same functions, so the two forms agree transition by transition.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Transition:
    """The result of one batched step.

    ``events`` holds per-copy indicators of the task's notable outcomes (the coin collected,
    a goal reached, the pole upright); the task's ``event_reduce`` says how an episode's
    indicators reduce to one number ("any": did it happen; "mean": the fraction of steps;
    "sum": the episode's total, e.g. a distance from per-step displacements).
    """

    next_state: Array
    reward: Array
    terminated: NDArray[np.bool_]
    events: dict[str, Array]


class BatchedTask(ABC):
    """Dynamics of a task over arrays of N copies; subclasses fill in the class attributes."""

    name: ClassVar[str]
    env_id: ClassVar[str]
    state_dim: ClassVar[int]
    observation_low: ClassVar[tuple[float, ...]]
    observation_high: ClassVar[tuple[float, ...]]
    action_low: ClassVar[tuple[float, ...]]
    action_high: ClassVar[tuple[float, ...]]
    max_episode_steps: ClassVar[int]
    #: per event name, how an episode's per-step indicators reduce to one number
    event_reduce: ClassVar[dict[str, Literal["any", "mean", "sum"]]]
    #: the event whose episode value is the task's success measure (SPEC §1)
    success_event: ClassVar[str]

    @property
    def obs_dim(self) -> int:
        """Length of an observation vector."""
        return len(self.observation_low)

    @property
    def act_dim(self) -> int:
        """Length of an action vector."""
        return len(self.action_low)

    def clip_action(self, action: Array) -> Array:
        """Clip actions to the action bounds (the only place a sampled action is clipped)."""
        # np.minimum/np.maximum: the same result as np.clip, without its per-call overhead,
        # which shows in the rollout's step loop.
        return np.minimum(np.maximum(action, self.action_low), self.action_high)

    @abstractmethod
    def initial_state(self, rng: np.random.Generator, n: int) -> Array:
        """Draw ``n`` initial states, shape ``[n, state_dim]``, using only ``rng``."""

    def observe(self, state: Array) -> Array:
        """Observations of states ``[n, state_dim]`` as ``[n, obs_dim]``."""
        return state

    @abstractmethod
    def step(self, state: Array, action: Array) -> Transition:
        """One transition of ``n`` copies; ``action`` is ``[n, act_dim]`` and is clipped here."""

    def config(self) -> dict[str, Any]:
        """The task's parameters, for run folders."""
        return {}


class BatchedTaskEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """A Gymnasium environment running one copy of a :class:`BatchedTask`."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, task: BatchedTask) -> None:
        self.task = task
        self.observation_space = gym.spaces.Box(
            np.asarray(task.observation_low, np.float32),
            np.asarray(task.observation_high, np.float32),
            dtype=np.float32,
        )
        self.action_space = gym.spaces.Box(
            np.asarray(task.action_low, np.float32),
            np.asarray(task.action_high, np.float32),
            dtype=np.float32,
        )
        self._state: Array | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start an episode; all randomness comes from ``self.np_random``."""
        super().reset(seed=seed)
        self._state = self.task.initial_state(self.np_random, 1)
        return self._obs(), {}

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Advance one step; actions outside the bounds are clipped by the task."""
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64).reshape(1, self.task.act_dim)
        tr = self.task.step(self._state, a)
        self._state = tr.next_state
        info = {name: float(v[0]) for name, v in tr.events.items()}
        return self._obs(), float(tr.reward[0]), bool(tr.terminated[0]), False, info

    def _obs(self) -> NDArray[np.float32]:
        assert self._state is not None
        return self.task.observe(self._state)[0].astype(np.float32)
