"""DeepMind Control's ball_in_cup-catch, batched: N copies of dm_control's physics as arrays.

A cup on two actuated slide joints (x, z) holds a ball on a 0.3 m string; the reward is 1 on
every control step with the ball inside the cup and 0 otherwise (dm_control's
``Physics.in_target``), 1000 control steps an episode with no termination. It is a sparse task
designed outside this project, taken as its users install it: dm_control's suite through
Shimmy (``pip install 'shimmy[dm-control]'``, then
``gymnasium.make("dm_control/ball_in_cup-catch-v0")``).

The state of a copy is its full MuJoCo integration state (``mj_getState`` with
``mjSTATE_INTEGRATION``: time, ``qpos``, ``qvel``, the solver's warm start, the controls and
the applied forces), one row of a ``[n, 37]`` array, so that ``step`` is a pure function of
``(state, action)`` as for Sparse Hopper (:mod:`htspg.envs.hopper`): the rollout's compaction
``state[keep]`` works, and a batch's initial states can be played again. A step replays
dm_control's control step exactly, in the same MuJoCo model (``suite.load``'s physics):

- ``before_step``: the action becomes ``data.ctrl`` (``Physics.set_control``); here it is
  clipped to [-1, 1] first, which MuJoCo's ``ctrlrange`` clamp makes a no-op for the physics,
  and the reward has no control cost, so every action acts exactly as in dm_control;
- ``Physics.step(n_sub_steps)`` with dm_control's legacy stepping: ``mj_step2``, then
  ``mj_step`` for the remaining ``n_sub_steps − 1`` substeps, then ``mj_step1``; the control
  step is 0.02 s, ten substeps of 0.002 s. dm_control keeps the ``mj_step1`` results of the step
  before in its ``MjData``; a batched step recomputes them from the restored state
  (``mj_step1`` is a function of the state), so both start ``mj_step2`` from the same data;
- ``get_reward``: ``in_target``, the ball's (x, z) closer to the target site's than the target's
  half-size less the ball's radius, on both axes, after the step's final ``mj_step1``.

As dm_control's ``Physics.step``, a step that raises a MuJoCo warning (an unstable simulation)
is an error rather than a silent reset. The Gymnasium face :class:`BallInCupCatchEnv` is
Shimmy's env with its ``Dict`` observation flattened; ``tests/envs/test_ball_in_cup.py`` checks,
step by step, that the batched form and Shimmy's env agree bit for bit.

dm_control, Shimmy and MuJoCo are imported when a task or its face is built, not when this
module is imported.
"""

from __future__ import annotations

import warnings
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from htspg.envs.base import Array, BatchedTask, Transition
from htspg.errors import HtspgError

#: the Gymnasium id Shimmy registers for the task (``import shimmy``)
SHIMMY_ID = "dm_control/ball_in_cup-catch-v0"
#: the joints in the order of ``qpos`` and ``qvel``, hence of each half of the observation
JOINTS = ("cup_x", "cup_z", "ball_x", "ball_z")
OBS_DIM = 8
ACT_DIM = 2
INSTALL = "the ball-in-cup task needs dm_control through Shimmy: pip install 'htspg[dmc]'"


def require_dm_control() -> Any:
    """dm_control's ``suite`` module (importing Shimmy registers its Gymnasium ids), or an
    error saying how to install them."""
    try:
        with warnings.catch_warnings():
            # dm_control probes its render backends on import, GLFW first, which warns
            # without a display; the offscreen ones (EGL, OSMesa) need none
            warnings.filterwarnings("ignore", message=r".*DISPLAY environment variable")
            import shimmy  # noqa: F401  (registers dm_control/* with Gymnasium)
            from dm_control import suite
    except ImportError as exc:
        raise HtspgError(f"{INSTALL} ({exc})") from exc
    return suite


def dm_control_rng(seed: int) -> np.random.Generator:
    """The generator with which :meth:`BallInCupCatch.initial_state` draws what dm_control
    draws after Shimmy's ``reset(seed=seed)`` (the task's :meth:`~BallInCupCatch.face_rng`).

    Shimmy seeds dm_control's task with ``np.random.RandomState(seed)`` (a Mersenne Twister,
    legacy seeding); this is a ``Generator`` over that same Mersenne Twister state, and both
    draw a uniform as ``low + (high − low)·next_double``.
    """
    legacy = np.random.RandomState(seed).get_state(legacy=False)
    bit_generator = np.random.MT19937()
    bit_generator.state = {"bit_generator": "MT19937", "state": legacy["state"]}
    return np.random.Generator(bit_generator)


class BallInCupCatch(BatchedTask):
    """dm_control's ball_in_cup-catch over arrays of N copies.

    Observation (8, float64, Shimmy's ``Dict`` flattened in its key order): ``position`` —
    ``qpos`` of cup_x, cup_z, ball_x, ball_z — then ``velocity``, their ``qvel``. Action (2):
    the cup's x and z motors in [-1, 1]. Events (per step; how an episode reduces them):

    - ``in_cup`` (mean, the success event): the ball is in the cup, dm_control's reward; an
      episode's value is the fraction of its 1000 steps with the ball in the cup, its return
      divided by 1000.

    Episodes never terminate; the 1000-step limit (dm_control's 20 s at 0.02 s a step)
    truncates them.
    """

    name = "ball-in-cup"
    env_id = "htspg/BallInCupCatch-v0"
    entry_point = "htspg.envs.ball_in_cup:BallInCupCatchEnv"
    config_extras = {"dynamics": "dm_control suite ball_in_cup-catch (via Shimmy)"}
    state_dim = 37  # time 1, qpos 4, qvel 4, warm start 4, ctrl 2, qfrc 4, xfrc 3×6 (tested)
    observation_low = (-np.inf,) * OBS_DIM
    observation_high = (np.inf,) * OBS_DIM
    action_low = (-1.0,) * ACT_DIM
    action_high = (1.0,) * ACT_DIM
    max_episode_steps = 1000
    event_reduce = {"in_cup": "mean"}
    success_event = "in_cup"
    title = "ball_in_cup-catch (DMC)"
    success_label = "steps with the ball in the cup (return / 1000)"
    # environment steps per seed (all batches) a figure gives the task
    budget = 100_000
    suite = "dmc"
    #: the environment the SB3 peers train on: the face, Shimmy's env flattened
    train_env_id = env_id
    defaults = {"location": "mlp"}

    face_rng = staticmethod(dm_control_rng)

    def __init__(self, params: Any = None, **overrides: Any) -> None:
        super().__init__(params, **overrides)  # bad parameters fail before dm_control loads
        dm_suite = require_dm_control()
        import mujoco
        from dm_control.rl import control
        from dm_control.suite import ball_in_cup

        self._mujoco = mujoco
        self._ball_in_cup = ball_in_cup
        env = dm_suite.load("ball_in_cup", "catch")
        # one dm_control environment lends its physics; it is never stepped itself
        self.physics = env.physics
        if not self.physics.legacy_step:
            raise RuntimeError("dm_control's ball_in_cup no longer uses its legacy step")
        self.n_sub_steps = control.compute_n_steps(env.control_timestep(), env.physics.timestep())
        self._model, self._data = self.physics.model.ptr, self.physics.data.ptr
        model = self._model
        self._spec = int(mujoco.mjtState.mjSTATE_INTEGRATION)
        if mujoco.mj_stateSize(model, self._spec) != self.state_dim:
            raise RuntimeError("the ball_in_cup model's state size differs from BallInCupCatch's")
        # a state element starts after the sizes of the elements of lower bits in the spec
        bits = mujoco.mjtState
        qpos = mujoco.mj_stateSize(model, self._spec & (int(bits.mjSTATE_QPOS) - 1))
        qvel = mujoco.mj_stateSize(model, self._spec & (int(bits.mjSTATE_QVEL) - 1))
        self._obs_columns = np.r_[qpos : qpos + model.nq, qvel : qvel + model.nv]
        obj = mujoco.mjtObj
        self._ball = mujoco.mj_name2id(model, obj.mjOBJ_BODY, "ball")
        self._target = mujoco.mj_name2id(model, obj.mjOBJ_SITE, "target")
        ball_radius = model.geom_size[mujoco.mj_name2id(model, obj.mjOBJ_GEOM, "ball"), 0]
        # in_target's bound on |target − ball| along x and z
        self._bound = model.site_size[self._target, [0, 2]] - ball_radius

    def initial_state(self, rng: np.random.Generator, n: int) -> Array:
        """dm_control's reset for ``n`` copies, drawn from ``rng`` copy by copy.

        Each copy runs dm_control's own ``reset_context`` and ``BallInCup.initialize_episode``
        (the ball placed at x ~ U(−0.2, 0.2), z ~ U(0.2, 0.5), drawn again until it touches
        nothing) with a ``RandomState`` over ``rng``'s bit generator, which draws the uniforms
        ``rng.uniform`` would. So ``initial_state(dm_control_rng(s), 1)`` is the state Shimmy's
        ``reset(seed=s)`` starts from (:func:`dm_control_rng`); any other generator gives
        states of the same distribution.
        """
        physics, mj = self.physics, self._mujoco
        task = self._ball_in_cup.BallInCup(random=np.random.RandomState(rng.bit_generator))
        out = np.empty((n, self.state_dim))
        for i in range(n):
            with physics.reset_context():
                task.initialize_episode(physics)
            mj.mj_getState(self._model, self._data, out[i], self._spec)
        return out

    def observe(self, state: Array) -> Array:
        """``qpos`` then ``qvel`` (dm_control's ``position`` and ``velocity``)."""
        return state[:, self._obs_columns]

    def step(self, state: Array, action: Array) -> Transition:
        """dm_control's control step per copy (see the module), then ``in_target``."""
        mj, model, data, spec = self._mujoco, self._model, self._data, self._spec
        action = self.clip_action(action)
        state = np.ascontiguousarray(state, dtype=np.float64)
        next_state = np.empty_like(state)
        # the (x, z) of the target site and of the ball after each copy's step
        target, ball = np.empty((len(state), 2)), np.empty((len(state), 2))
        # MuJoCo resets the data of an unstable copy, its warning counters too, and counts
        # the warning once more: a count compared to its value before could stay equal
        data.warning.number[:] = 0
        substeps = self.n_sub_steps - 1
        for i in range(len(state)):
            mj.mj_setState(model, data, state[i], spec)
            mj.mj_step1(model, data)
            data.ctrl[:] = action[i]
            mj.mj_step2(model, data)
            if substeps:
                mj.mj_step(model, data, substeps)
            mj.mj_step1(model, data)
            mj.mj_getState(model, data, next_state[i], spec)
            target[i], ball[i] = data.site_xpos[self._target, ::2], data.xpos[self._ball, ::2]
        self._check_warnings()
        in_target = (np.abs(target - ball) < self._bound).all(axis=1)  # in_target's test
        in_cup = in_target.astype(np.float64)
        return Transition(next_state, in_cup, np.zeros(len(state), bool), {"in_cup": in_cup})

    def _check_warnings(self) -> None:
        """Raise as dm_control's ``check_invalid_state`` does if MuJoCo warned during a step."""
        warned = self._data.warning.number > 0
        if warned.any():
            names = np.compress(warned, list(self._mujoco.mjtWarning.__members__))
            raise HtspgError(
                f"ball-in-cup: MuJoCo reported {', '.join(names)} (an unstable simulation); "
                "dm_control would raise PhysicsError here"
            )


class BallInCupCatchEnv(gym.Env[NDArray[np.float64], NDArray[np.float64]]):
    """Gymnasium face of :class:`BallInCupCatch`: Shimmy's ``dm_control/ball_in_cup-catch-v0``
    with its observation flattened (Gymnasium's ``FlattenObservation``).

    Everything else is Shimmy's and dm_control's: reset (seeded as Shimmy seeds it,
    ``RandomState(seed)``; :func:`dm_control_rng` gives the batched form's equivalent),
    dynamics, reward, and the truncation after 1000 steps (dm_control's time limit, and the
    registered ``max_episode_steps``). ``info`` keeps Shimmy's entries and adds ``in_cup``,
    the reward as the task's event. ``render_mode`` is None or ``"rgb_array"`` (dm_control's
    offscreen renderer; set ``MUJOCO_GL=egl`` or ``osmesa`` without a display), with
    dm_control's ``render_kwargs`` (``width``, ``height``, ``camera_id``).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self, render_mode: str | None = None, render_kwargs: dict[str, Any] | None = None
    ) -> None:
        modes = self.metadata["render_modes"]
        if render_mode is not None and render_mode not in modes:
            raise HtspgError(
                f"BallInCupCatchEnv: render_mode={render_mode!r} is not supported; allowed: "
                "None, " + ", ".join(repr(m) for m in modes)
            )
        require_dm_control()
        from gymnasium.wrappers import FlattenObservation

        dm_env = gym.make(
            SHIMMY_ID,
            render_mode=render_mode,
            render_kwargs=render_kwargs,
            disable_env_checker=True,
        )
        self._env = FlattenObservation(dm_env)
        self.render_mode = render_mode
        self.observation_space = self._env.observation_space
        self.action_space = self._env.action_space

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        """Shimmy's reset; a seed reseeds dm_control's task as Shimmy does."""
        super().reset(seed=seed)
        return self._env.reset(seed=seed, options=options)

    def step(
        self, action: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        """Shimmy's step, its observation flattened; ``info["in_cup"]`` is the reward."""
        obs, reward, terminated, truncated, info = self._env.step(action)
        info["in_cup"] = float(reward)
        return obs, float(reward), terminated, truncated, info

    def render(self) -> NDArray[np.uint8] | None:
        """dm_control's camera image (``render_mode="rgb_array"``), else None."""
        return self._env.render() if self.render_mode else None

    def close(self) -> None:
        """Free dm_control's physics."""
        self._env.close()

    @property
    def physics(self) -> Any:
        """dm_control's ``Physics`` of the wrapped environment (its model and data)."""
        return self._env.unwrapped._env.physics
