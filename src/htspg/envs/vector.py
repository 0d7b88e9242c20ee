"""Gymnasium's vector API over a task's batched dynamics: all copies stepped in one call.

``gymnasium.make_vec("htspg/PathologicalMountainCar-v0", num_envs=256)`` (or with
``vectorization_mode="vector_entry_point"``) builds a :class:`BatchedVectorEnv`: one
``task.step`` on a ``[256, state_dim]`` array a step, instead of 256 single-copy envs stepped
one after another by ``SyncVectorEnv``. What it returns is what
``gymnasium.make_vec(..., vectorization_mode="sync")`` returns, value for value: each copy has
its own ``np_random`` stream, seeded as ``SyncVectorEnv`` seeds its sub-envs (``reset(seed=s)``:
copy i gets ``s + i``); episodes are truncated at ``max_episode_steps`` as ``TimeLimit`` does;
autoreset follows Gymnasium's modes (default ``NEXT_STEP``, also ``SAME_STEP`` and
``DISABLED`` with ``reset(options={"reset_mask": ...})``); ``infos`` hold the task's events
per copy with their ``_name`` masks, as ``SyncVectorEnv`` batches the single env's info.
``tests/envs/test_vector.py`` checks it step by step against the sync vector env.

:func:`htspg.envs.register_task` gives every task with ``has_native_vector()`` (the
``sparse-1d`` suite, and a new task declaring it) the entry point
``htspg.envs.vector:<TaskClass>VectorEnv``, a subclass made here on first use.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from htspg.envs.base import RENDER_MODES, BatchedTask, check_render_mode, task_spaces

#: entry-point attribute name → the task class it runs (filled by :func:`vector_entry_point`)
_ENTRY_TASKS: dict[str, type[BatchedTask]] = {}
#: the subclasses made for those names (one each, so that pickling finds the same class)
_CLASSES: dict[str, type[BatchedVectorEnv]] = {}


class BatchedVectorEnv(VectorEnv[NDArray[np.float32], NDArray[np.float32], NDArray[Any]]):
    """A Gymnasium ``VectorEnv`` of ``num_envs`` copies of a :class:`BatchedTask`.

    Args:
        num_envs: the number of copies.
        task: the task (its parameters set); or leave it out and give the parameters by
            keyword, for a subclass's ``task_class`` (``gymnasium.make_vec`` does that).
        max_episode_steps: truncate an episode after this many steps; None (default): the
            task's ``max_episode_steps``, as ``gymnasium.make`` uses the registered limit.
        autoreset_mode: Gymnasium's :class:`~gymnasium.vector.AutoresetMode` (or its value);
            ``NEXT_STEP`` (default), as ``SyncVectorEnv``.
        render_mode: None (default) or ``"rgb_array"``: :meth:`render` returns every copy's
            frame, as ``SyncVectorEnv`` returns its sub-envs'.
        **params: the task's parameters, for ``task_class``.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": list(RENDER_MODES),
        "render_fps": 30,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    #: the task a subclass runs, built from the keyword arguments
    task_class: ClassVar[type[BatchedTask] | None] = None

    def __init__(
        self,
        num_envs: int = 1,
        *,
        task: BatchedTask | None = None,
        max_episode_steps: int | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **params: Any,
    ) -> None:
        self.task = _resolve_task(type(self), task, params)
        self.render_mode = check_render_mode(type(self).__name__, render_mode, self.task)
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, not {num_envs!r}")
        limit = self.task.max_episode_steps if max_episode_steps is None else max_episode_steps
        if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
            raise ValueError(f"max_episode_steps must be an integer >= 1, not {limit!r}")
        self.num_envs, self.max_episode_steps = num_envs, limit
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        self.single_observation_space, self.single_action_space = task_spaces(self.task)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * num_envs
        self._seeds: list[int | None] = [None] * num_envs
        self._state = np.zeros((num_envs, self.task.state_dim))
        self._elapsed = np.zeros(num_envs, dtype=np.int64)
        self._autoreset = np.zeros(num_envs, dtype=np.bool_)
        self._started = False

    @property
    def np_random(self) -> tuple[np.random.Generator, ...]:  # type: ignore[override]
        """Each copy's random stream (as ``SyncVectorEnv.np_random``: one per sub-env)."""
        return tuple(self._rng(i) for i in range(self.num_envs))

    @property
    def np_random_seed(self) -> tuple[int | None, ...]:  # type: ignore[override]
        """Each copy's seed (-1 or an entropy-drawn seed as for a Gymnasium env)."""
        for i in range(self.num_envs):
            self._rng(i)
        return tuple(self._seeds)

    def _rng(self, i: int) -> np.random.Generator:
        """Copy ``i``'s generator, drawn from entropy on first use (as ``Env.np_random``)."""
        rng = self._rngs[i]
        if rng is None:
            rng, self._seeds[i] = seeding.np_random()
            self._rngs[i] = rng
        return rng

    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start new episodes in every copy, or in those of ``options["reset_mask"]``.

        ``seed``: None (each copy keeps its stream), an int s (copy i is seeded with s + i) or
        one seed (or None) per copy, as ``SyncVectorEnv.reset``.
        """
        seeds = _seed_list(seed, self.num_envs)
        mask = _reset_mask(options, self.num_envs)
        for i in np.flatnonzero(mask):
            if seeds[i] is not None:
                self._rngs[i], self._seeds[i] = seeding.np_random(seeds[i])
        self._restart(mask)
        self._started = True
        return self._observe(), {}

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        """Every copy's current frame under ``render_mode="rgb_array"``; None without one."""
        if self.render_mode is None:
            return None
        if not self._started:
            raise ResetNeeded("Cannot call env.render() before calling env.reset()")
        return tuple(self.task.frame(row) for row in self._state)  # type: ignore[misc]

    def step(
        self, actions: NDArray[Any]
    ) -> tuple[
        NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict
    ]:
        """Step every copy with its row of ``actions`` (clipped by the task)."""
        if not self._started:
            raise ResetNeeded("Cannot call env.step() before calling env.reset()")
        action = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, self.task.act_dim)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            return self._step_next(action)
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            return self._step_same(action)
        assert not self._autoreset.any(), f"{self._autoreset=}"  # DISABLED: the user resets
        stepped = ~self._autoreset  # every copy
        reward, terminated, truncated, events = self._advance(action, self._autoreset)
        self._autoreset = terminated | truncated
        return self._observe(), reward, terminated, truncated, _masked(events, stepped)

    def _step_next(self, action: NDArray[np.float64]) -> tuple[Any, ...]:
        """NEXT_STEP: copies that ended on the last step start over (reward 0, no info)."""
        restart = self._autoreset.copy()
        reward, terminated, truncated, events = self._advance(action, restart)
        infos = _masked(events, ~restart)
        if restart.any():
            self._restart(restart)
        self._autoreset = terminated | truncated
        return self._observe(), reward, terminated, truncated, infos

    def _step_same(self, action: NDArray[np.float64]) -> tuple[Any, ...]:
        """SAME_STEP: copies that end now start over at once; their last observation and info
        go into ``infos["final_obs"]`` and ``infos["final_info"]``."""
        none = np.zeros(self.num_envs, dtype=np.bool_)  # no copy waits for a reset here
        reward, terminated, truncated, events = self._advance(action, none)
        done = terminated | truncated
        infos = _masked(events, ~done)
        if done.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            last = self._observe()
            for i in np.flatnonzero(done):
                final_obs[i] = last[i].copy()  # its own array, as a sub-env's observation
            infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
            infos["final_info"], infos["_final_info"] = _masked(events, done), done.copy()
            self._restart(done)
        return self._observe(), reward, terminated, truncated, infos

    def _advance(
        self, action: NDArray[np.float64], skip: NDArray[np.bool_]
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Step the copies not in ``skip`` one step; rewards, terminations, truncations and
        events (False or 0 for the skipped copies)."""
        if not skip.any():  # every copy: the task's arrays as they are (copied, unshared)
            tr = self.task.step(self._state, action)
            self._state = np.array(tr.next_state, dtype=np.float64)
            self._elapsed += 1
            reward = np.array(tr.reward, dtype=np.float64)
            terminated = np.array(tr.terminated, dtype=np.bool_)
            events = {k: np.array(v, dtype=np.float64) for k, v in tr.events.items()}
            return reward, terminated, self._elapsed >= self.max_episode_steps, events
        n, idx = self.num_envs, np.flatnonzero(~skip)
        tr = self.task.step(self._state[idx], action[idx])
        self._state[idx] = tr.next_state
        self._elapsed[idx] += 1
        reward = np.zeros(n, dtype=np.float64)
        terminated = np.zeros(n, dtype=np.bool_)
        reward[idx] = tr.reward
        terminated[idx] = tr.terminated
        truncated = (self._elapsed >= self.max_episode_steps) & ~skip
        events = {}
        for name, values in tr.events.items():
            events[name] = np.zeros(n, dtype=np.float64)
            events[name][idx] = values
        return reward, terminated, truncated, events

    def _restart(self, mask: NDArray[np.bool_]) -> None:
        """New initial states for the copies in ``mask``, each drawn from its own stream."""
        for i in np.flatnonzero(mask):
            self._state[i] = self.task.initial_state(self._rng(i), 1)[0]
        self._elapsed[mask] = 0
        self._autoreset[mask] = False

    def _observe(self) -> NDArray[np.float32]:
        return self.task.observe(self._state).astype(np.float32)

    def __repr__(self) -> str:
        name = self.spec.id if self.spec is not None else type(self.task).__name__
        return f"{type(self).__name__}({name}, num_envs={self.num_envs})"


def _resolve_task(
    cls: type[BatchedVectorEnv], task: BatchedTask | None, params: dict[str, Any]
) -> BatchedTask:
    """The task a vector env runs: the one given, or ``task_class(**params)``."""
    if task is None:
        if cls.task_class is None:
            raise TypeError(f"{cls.__name__} needs task=<a BatchedTask>")
        return cls.task_class(**params)
    if not isinstance(task, BatchedTask):
        raise TypeError(f"task must be a BatchedTask, not {task!r}")
    if params:
        raise TypeError(f"pass either a task or its parameters, not both: {sorted(params)}")
    return task


def _seed_list(seed: int | list[int | None] | None, n: int) -> list[int | None]:
    """One seed (or None) per copy, as ``SyncVectorEnv.reset`` spreads them."""
    if seed is None:
        return [None] * n
    if isinstance(seed, int):
        return [seed + i for i in range(n)]
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(
            f"If seeds are passed as a list the length must match num_envs={n} but got "
            f"length={len(seeds)}."
        )
    return seeds


def _reset_mask(options: dict[str, Any] | None, n: int) -> NDArray[np.bool_]:
    """The copies a reset restarts: ``options["reset_mask"]`` (checked as ``SyncVectorEnv``
    checks it), else all."""
    if options is None or "reset_mask" not in options:
        return np.ones(n, dtype=np.bool_)
    mask = options["reset_mask"]
    if not isinstance(mask, np.ndarray):
        raise TypeError(f"`options['reset_mask']` must be a numpy array, got {type(mask)}")
    if mask.shape != (n,):
        raise ValueError(f"`options['reset_mask']` must have shape `({n},)`, got {mask.shape}")
    if mask.dtype != np.bool_:
        raise TypeError(f"`options['reset_mask']` must have `dtype=np.bool_`, got {mask.dtype}")
    if not mask.any():
        raise ValueError(
            "`options['reset_mask']` must contain a boolean array with at least one True "
            f"value, got reset_mask={mask}"
        )
    return mask.copy()


def _masked(events: dict[str, NDArray[np.float64]], mask: NDArray[np.bool_]) -> dict[str, Any]:
    """Gymnasium's batched info of the copies in ``mask``: per event its values (0 elsewhere)
    and ``_<event>`` the mask; nothing when no copy is in it."""
    if not mask.any():
        return {}
    whole = mask.all()  # then the values are the copies' own already
    infos: dict[str, Any] = {}
    for name, values in events.items():
        infos[name] = values if whole else np.where(mask, values, 0.0)
        infos[f"_{name}"] = mask.copy()
    return infos


def vector_entry_point(task_cls: type[BatchedTask]) -> str:
    """The Gymnasium ``vector_entry_point`` of a task: ``htspg.envs.vector:<Class>VectorEnv``,
    a :class:`BatchedVectorEnv` subclass running ``task_cls`` (made when first looked up)."""
    attr = f"{task_cls.__name__}VectorEnv"
    other = _ENTRY_TASKS.get(attr)
    if attr in globals() or (other is not None and other is not task_cls):
        taken = "this module" if attr in globals() else f"{other.__module__}.{other.__name__}"
        raise ValueError(
            f"task {task_cls.__module__}.{task_cls.__name__}: the vector entry point name "
            f"{attr!r} is taken by {taken}; rename the task class"
        )
    _ENTRY_TASKS[attr] = task_cls
    return f"{__name__}:{attr}"


def vector_env_class(task_cls: type[BatchedTask]) -> type[BatchedVectorEnv]:
    """The :class:`BatchedVectorEnv` subclass of a task (its vector entry point's class)."""
    return __getattr__(vector_entry_point(task_cls).partition(":")[2])


def __getattr__(name: str) -> type[BatchedVectorEnv]:
    """``<Class>VectorEnv`` for a task given to :func:`vector_entry_point` (PEP 562), so that
    ``gymnasium.make_vec`` and pickle find it by name."""
    task_cls = _ENTRY_TASKS.get(name)
    if task_cls is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    cls = _CLASSES.get(name)
    if cls is None:
        doc = f"Gymnasium vector env of :class:`{task_cls.__module__}.{task_cls.__name__}`."
        cls = type(name, (BatchedVectorEnv,), {"task_class": task_cls, "__doc__": doc})
        cls.__module__ = __name__
        _CLASSES[name] = cls
    return cls


__all__ = ["BatchedVectorEnv", "vector_entry_point", "vector_env_class"]
