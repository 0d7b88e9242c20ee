"""The batched task interface and the thin Gymnasium face shared by the 1-D tasks.

Each task writes its dynamics once, as array functions over N copies:
``initial_state(rng, n)``, ``observe(state)`` and ``step(state, action)``. Training steps
thousands of copies at once through these; :class:`BatchedTaskEnv` runs a single copy of the
very same functions, so the two forms agree transition by transition. The task class also
declares its parameters (a frozen ``Params`` dataclass) and what figures, tables, defaults and
Gymnasium need to know of it (see :class:`BatchedTask`).
"""

from __future__ import annotations

import dataclasses
import re
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from numpy.typing import NDArray

from htspg.errors import HtspgError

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


_COMPILABLE: list[Callable[..., Any]] = []


def compilable(function: Callable[..., Any]) -> Callable[..., Any]:
    """Mark an elementwise function of a task's dynamics that its ``step_row`` calls.

    In Python it stays the plain numpy function (the reference path); the compiled rollout
    registers every marked function with numba before it compiles a ``step_row``, so the
    same code runs compiled on scalars (see :mod:`htspg.compiled`). Keep a task's marked
    functions in the module of its ``step_row``: numba's disk cache notices a change to the
    compiled function's own file only.
    """
    _COMPILABLE.append(function)
    return function


def compilable_functions() -> tuple[Callable[..., Any], ...]:
    """The functions marked :func:`compilable`, in the order they were marked."""
    return tuple(_COMPILABLE)


def observe_state_row(state: Array, obs: Array) -> None:
    """One copy's observation when it is the state (the default ``observe_row``)."""
    obs[:] = state


@dataclasses.dataclass(frozen=True)
class NoParams:
    """The parameters of a task that has none."""


class BatchedTask(ABC):
    """Dynamics of a task over arrays of N copies, and everything other modules know of it.

    A task is one class in one module of ``htspg.envs`` plus a call of
    :func:`htspg.envs.register_task`; figures, tables, defaults, the CLI and Gymnasium read
    what it declares here instead of keeping tables of their own. Class attributes:

    Identity and Gymnasium:
        name: the short name (CLI alias, run folders), e.g. ``"mario"``.
        env_id: the Gymnasium id, e.g. ``"htspg/Mario1D-v0"``.
        entry_point: the Gymnasium entry point ``"module:Class"`` of the task's Gymnasium face;
            a string, so that registering does not import the module (MuJoCo for Hopper).
        max_episode_steps: the episode limit Gymnasium truncates at.
        native_vector: whether ``gymnasium.make_vec(env_id, num_envs=n)`` steps the batched
            dynamics themselves, all n copies in one call (a
            :class:`htspg.envs.vector.BatchedVectorEnv`, registered as the id's
            ``vector_entry_point``) instead of n single-copy envs in a ``SyncVectorEnv``.
            None (default): True for the tasks of the ``sparse-1d`` suite, whose steps are
            array functions; Sparse Hopper's batched step loops over MuJoCo copies, so it gains
            nothing and stays on the sync path.

    Parameters:
        Params: a frozen dataclass of the task's parameters (gymnax EnvParams style), each
            field with its default, validated in ``__post_init__``; ``Task(**overrides)``
            builds one, ``task.params`` holds it.
        config_extras: constant entries that :meth:`config` adds to the parameters, e.g.
            where the dynamics come from (default: none).

    Spaces and dynamics (see :meth:`initial_state`, :meth:`observe`, :meth:`step`):
        state_dim, observation_low, observation_high, action_low, action_high;
        :meth:`face_rng` relates ``initial_state`` to the face's seeded ``reset``.

    Outcomes:
        event_reduce: per event name, how an episode's per-step indicators reduce to one
            number ("any", "mean" or "sum"; see :class:`Transition`).
        success_event: the event whose episode value is the task's success measure
            (docs/design.md §1).
        trap_event: an event that is a spurious outcome, reported apart from success (figures
            count the seeds mostly trapped there, tables add a column), or None (default).
        trap_label: how figures and tables name the trap event's rate (required with one).

    Reporting:
        title: the task's name in figures and tables, e.g. ``"1D Mario"``.
        success_label: the axis label of the success measure.
        metrics: extra evaluation columns of ``progress.csv`` (``eval_*``) that a figure plots
            in a metrics panel, column → axis label (default: none).
        budget: environment steps per seed (all batches) a figure gives the task.
        quick_factor: the fraction of ``budget`` a figure's ``--quick`` version gives it.
        suite: the group of tasks a figure runs together (``"sparse-1d"``: the 1-D tasks the
            SB3 peers join as well; ``"mujoco"``); ``""`` (default): no group.
        renderable: ``htspg render`` can film it (needs a MuJoCo scene; default False).
        :meth:`frame`: one copy's state as an RGB picture, what the task's Gymnasium face
            returns under ``render_mode="rgb_array"`` (default: none, and that mode refused).

    Compiled form (optional; see :mod:`htspg.compiled`):
        step_row: the dynamics of one copy as a plain function the compiled rollout compiles,
            ``step_row(state, clipped_action, params, next_state, outcome)``, filling
            ``next_state`` and ``outcome``: the reward, 1.0 if the step terminates (else 0.0)
            and the events in ``event_reduce``'s order; written with the same elementwise
            function as :meth:`step`, so the dynamics exist once. None (default): the task
            has no compiled form and rollouts take the numpy path (Sparse Hopper, whose step
            is MuJoCo's).
        observe_row: ``observe_row(state, obs)`` filling one copy's observation (default:
            the state itself); :meth:`row_params` gives ``step_row``'s ``params``.

    Run defaults (before the user's own values):
        defaults: the task's default run values for every algorithm (TrainConfig fields and
            hyperparameters; a value an algorithm does not take is left out for it).
        algorithm_defaults: per algorithm, values that replace ``defaults`` for that one.
        figure: the figure whose step budget and tuned values are the task's train defaults
            (``sparse-1d`` for the 1-D tasks; empty: none), so that ``htspg train`` with its
            defaults shows what the figure shows.
    """

    name: ClassVar[str]
    env_id: ClassVar[str]
    entry_point: ClassVar[str]
    max_episode_steps: ClassVar[int]
    native_vector: ClassVar[bool | None] = None
    Params: ClassVar[type] = NoParams
    config_extras: ClassVar[dict[str, Any]] = {}
    state_dim: ClassVar[int]
    observation_low: ClassVar[tuple[float, ...]]
    observation_high: ClassVar[tuple[float, ...]]
    action_low: ClassVar[tuple[float, ...]]
    action_high: ClassVar[tuple[float, ...]]
    #: per event name, how an episode's per-step indicators reduce to one number
    event_reduce: ClassVar[dict[str, Literal["any", "mean", "sum"]]]
    #: the event whose episode value is the task's success measure (docs/design.md §1)
    success_event: ClassVar[str]
    trap_event: ClassVar[str | None] = None
    trap_label: ClassVar[str] = ""
    title: ClassVar[str]
    success_label: ClassVar[str]
    metrics: ClassVar[dict[str, str]] = {}
    # the 1-D tasks' values: 10⁶ steps per seed, a quarter of them for --quick
    budget: ClassVar[int] = 1_000_000
    quick_factor: ClassVar[float] = 0.25
    suite: ClassVar[str] = ""
    renderable: ClassVar[bool] = False
    step_row: ClassVar[Callable[..., None] | None] = None
    observe_row: ClassVar[Callable[[Array, Array], None]] = staticmethod(observe_state_row)
    defaults: ClassVar[dict[str, Any]] = {}
    algorithm_defaults: ClassVar[dict[str, dict[str, Any]]] = {}
    figure: ClassVar[str] = ""

    #: the task's parameters, an instance of ``Params`` (subclasses narrow the type)
    params: Any

    def __init__(self, params: Any = None, **overrides: Any) -> None:
        self.params = self.make_params(params, **overrides)

    @classmethod
    def make_params(cls, params: Any = None, **overrides: Any) -> Any:
        """``params`` (default: ``Params()``) with ``overrides`` replaced, validated.

        An unknown keyword is a ValueError listing the task's parameter names; ``params`` of
        another type (a positional parameter value, say) is a TypeError.
        """
        allowed = [f.name for f in dataclasses.fields(cls.Params)]
        unknown = sorted(set(overrides) - set(allowed))
        if unknown:
            raise ValueError(
                f"{cls.__name__} has no parameter {', '.join(unknown)}; "
                f"allowed: {', '.join(allowed) or 'none'}"
            )
        if params is None:
            return cls.Params(**overrides)
        if not isinstance(params, cls.Params):
            raise TypeError(
                f"{cls.__name__} takes a {cls.Params.__name__} or its fields by keyword "
                f"({', '.join(allowed)}), not {params!r}"
            )
        return dataclasses.replace(params, **overrides) if overrides else params

    @classmethod
    def check_declaration(cls) -> None:
        """Check that the class declares what other modules read; ValueError naming the first
        missing or inconsistent attribute. :func:`htspg.envs.register_task` calls this."""

        def bad(message: str) -> ValueError:
            return ValueError(f"task {cls.__name__}: {message}")

        for attr in ("name", "env_id", "entry_point", "title", "success_label"):
            value = getattr(cls, attr, None)
            if not isinstance(value, str) or not value:
                raise bad(f"{attr} must be a non-empty string, not {value!r}")
        if not re.fullmatch(r"[\w.]+:[\w.]+", cls.entry_point):
            raise bad(f"entry_point {cls.entry_point!r} must look like 'package.module:Class'")
        params = getattr(cls, "Params", None)
        if not (isinstance(params, type) and dataclasses.is_dataclass(params)):
            raise bad(f"Params must be a dataclass, not {params!r}")
        if not params.__dataclass_params__.frozen:  # type: ignore[attr-defined]
            raise bad(f"Params {params.__name__} must be frozen (@dataclass(frozen=True))")
        clash = {f.name for f in dataclasses.fields(params)} & set(cls.config_extras)
        if clash:
            raise bad(f"config_extras {sorted(clash)} repeat parameter names")
        for attr in ("max_episode_steps", "state_dim", "budget"):
            value = getattr(cls, attr, None)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise bad(f"{attr} must be an integer >= 1, not {value!r}")
        if cls.native_vector not in (None, True, False):
            raise bad(f"native_vector must be None, True or False, not {cls.native_vector!r}")
        if not 0 < cls.quick_factor <= 1:
            raise bad(f"quick_factor {cls.quick_factor} must lie in (0, 1]")
        reduce = getattr(cls, "event_reduce", None)
        if not isinstance(reduce, dict) or not reduce:
            raise bad(f"event_reduce must be a non-empty dict, not {reduce!r}")
        odd = {k: v for k, v in reduce.items() if v not in ("any", "mean", "sum")}
        if odd:
            raise bad(f"event_reduce {odd} must map to 'any', 'mean' or 'sum'")
        success = getattr(cls, "success_event", None)
        if success not in reduce:
            raise bad(f"success_event {success!r} must be one of event_reduce: {list(reduce)}")
        if cls.trap_event is not None:
            if cls.trap_event not in reduce or cls.trap_event == success:
                raise bad(
                    f"trap_event {cls.trap_event!r} must be one of event_reduce other than "
                    f"the success event: {[e for e in reduce if e != success]}"
                )
            if not cls.trap_label:
                raise bad(f"trap_event {cls.trap_event!r} needs a trap_label")
        elif cls.trap_label:
            raise bad(f"trap_label {cls.trap_label!r} without a trap_event")
        columns = [c for c in cls.metrics if not c.startswith("eval_") or not cls.metrics[c]]
        if columns:
            raise bad(f"metrics {columns} must be progress columns 'eval_*' with axis labels")
        for algo, values in cls.algorithm_defaults.items():
            if not isinstance(values, dict):
                raise bad(f"algorithm_defaults[{algo!r}] must be a dict, not {values!r}")

    @classmethod
    def has_native_vector(cls) -> bool:
        """Whether Gymnasium's vector API runs this task's batched dynamics directly
        (``native_vector``, or by default: the task is one of the ``sparse-1d`` suite)."""
        if cls.native_vector is None:
            return cls.suite == "sparse-1d"
        return bool(cls.native_vector)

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

    @staticmethod
    def face_rng(seed: int) -> np.random.Generator:
        """The generator with which ``initial_state(rng, 1)`` draws the state the Gymnasium
        face starts from after ``reset(seed=seed)``: by default Gymnasium's
        ``np_random(seed)``, the face's own ``self.np_random``; a face seeded otherwise (a
        wrapped foreign environment) overrides this."""
        return seeding.np_random(seed)[0]

    def observe(self, state: Array) -> Array:
        """Observations of states ``[n, state_dim]`` as ``[n, obs_dim]``."""
        return state

    @abstractmethod
    def step(self, state: Array, action: Array) -> Transition:
        """One transition of ``n`` copies; ``action`` is ``[n, act_dim]`` and is clipped here."""

    def frame(self, state: Array) -> NDArray[np.uint8] | None:
        """One copy's ``state`` ``[state_dim]`` drawn as an RGB frame ``[H, W, 3]``
        (:mod:`htspg.envs.drawing`); None: the task draws no frame."""
        return None

    @classmethod
    def draws_frames(cls) -> bool:
        """Whether the task overrides :meth:`frame`."""
        return cls.frame is not BatchedTask.frame

    def row_params(self) -> Array:
        """The parameter vector :attr:`step_row` reads (default: none)."""
        return np.empty(0)

    def config(self) -> dict[str, Any]:
        """The task's parameters and ``config_extras``, for run folders."""
        return {**dataclasses.asdict(self.params), **self.config_extras}


def float_field(params: Any, name: str) -> float:
    """Store field ``name`` of a frozen ``Params`` instance as a float and return it.

    For ``__post_init__``: an integer given for a real parameter must act (and be written to
    run folders) exactly as the float does, as when the constructors called ``float()``.
    """
    value = getattr(params, name)
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{type(params).__name__} {name}={value!r} must be a real number"
        ) from None
    object.__setattr__(params, name, number)  # frozen: the dataclass way to set in post-init
    return number


def task_spaces(task: BatchedTask) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """The observation and action spaces of one copy of ``task`` (float32 boxes), shared by
    :class:`BatchedTaskEnv` and :class:`htspg.envs.vector.BatchedVectorEnv`."""
    observation = gym.spaces.Box(
        np.asarray(task.observation_low, np.float32),
        np.asarray(task.observation_high, np.float32),
        dtype=np.float32,
    )
    action = gym.spaces.Box(
        np.asarray(task.action_low, np.float32),
        np.asarray(task.action_high, np.float32),
        dtype=np.float32,
    )
    return observation, action


#: the render modes of the batched tasks' Gymnasium faces (besides None: no rendering)
RENDER_MODES = ("rgb_array",)


def check_render_mode(owner: str, render_mode: str | None, task: BatchedTask) -> str | None:
    """``render_mode`` if ``owner`` (an env class name) can honour it for ``task``: None, or
    ``"rgb_array"`` for a task that draws frames; else one clear error."""
    if render_mode is None:
        return None
    if render_mode not in RENDER_MODES:
        raise HtspgError(
            f"{owner}: render_mode={render_mode!r} is not supported; allowed: None, "
            + ", ".join(repr(m) for m in RENDER_MODES)
        )
    if not task.draws_frames():
        raise HtspgError(
            f"{owner}: task {task.name!r} draws no frame, so render_mode={render_mode!r} "
            "cannot be honoured; leave render_mode at None"
        )
    return render_mode


class SparseTask1D(BatchedTask):
    """A task of the ``sparse-1d`` suite: cheap batched dynamics that the SB3 peers join too,
    trained by default as the ``sparse-1d`` figure trains it (its step budget and tuned
    values). On these tasks σ decides most, and gradients scale like 1/σ², so the step size
    does too (docs/design.md §4); a task's own step size was tuned on seeds 100–104, never on
    the reported seeds 0–9."""

    suite = "sparse-1d"
    figure = "sparse-1d"


class BatchedTaskEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """A Gymnasium environment running one copy of a :class:`BatchedTask`.

    A task's Gymnasium face is a subclass naming the task in ``task_class``; its keyword
    arguments are the task's parameters (``gymnasium.make(env_id, start=0.5)``), so the face
    never repeats them, and Gymnasium's ``render_mode``: None (default) or ``"rgb_array"``,
    under which :meth:`render` returns the task's :meth:`~BatchedTask.frame` of the current
    state.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": list(RENDER_MODES), "render_fps": 30}
    #: the task a subclass runs, built from the keyword arguments
    task_class: ClassVar[type[BatchedTask]]

    def __init__(
        self, task: BatchedTask | None = None, render_mode: str | None = None, **params: Any
    ) -> None:
        if task is None:
            task = self.task_class(**params)
        elif not isinstance(task, BatchedTask):
            raise TypeError(f"{type(self).__name__} takes its task's parameters by keyword")
        elif params:
            raise TypeError(f"pass either a task or its parameters, not both: {sorted(params)}")
        self.task = task
        self.render_mode = check_render_mode(type(self).__name__, render_mode, task)
        self.observation_space, self.action_space = task_spaces(task)
        self._state: Array | None = None

    def render(self) -> NDArray[np.uint8] | None:
        """The current state as an RGB frame under ``render_mode="rgb_array"``; None
        without a render mode."""
        if self.render_mode is None:
            return None
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        return self.task.frame(self._state[0])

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
