"""Sparse Hopper (docs/design.md §1), batched: N copies of Gymnasium's Hopper-v5 physics as arrays.

The state of a copy is its full MuJoCo integration state — time, ``qpos``, ``qvel`` and the
constraint solver's warm start (``mj_getState`` with :data:`STATE_SPEC`) — one row of a
``[n, 19]`` array. A step restores each row into one MuJoCo model, applies the action for
Hopper-v5's ``frame_skip`` physics steps and reads the row back; observation, healthy
termination and the rewards are then computed for all rows at once from Hopper-v5's own
parameters. So ``step`` is a pure function of ``(state, action)``, as for the 1-D tasks: the
rollout's compaction (``state[keep]``) works unchanged, and a batch's initial states can be
played again under other parameters (HT-SPG's coupled pair ξ_k(θ_k), ξ_k(θ_{k−1});
docs/design.md §4).
Env-copy indices into a pool of live envs would not allow that replay: a copy's state is gone
once it has been stepped. ``tests/envs/test_hopper.py`` checks, step by step, that the batched
form and ``gymnasium.make("htspg/SparseHopper-v0")`` agree.

MuJoCo is imported when a task is built, not when this module is imported.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from htspg.envs.base import Array, BatchedTask, Transition
from htspg.envs.hopper_params import SparseHopperParams

OBS_DIM = 11
ACT_DIM = 3


def _state_spec() -> int:
    import mujoco

    s = mujoco.mjtState
    return int(
        s.mjSTATE_TIME | s.mjSTATE_QPOS | s.mjSTATE_QVEL | s.mjSTATE_ACT | s.mjSTATE_WARMSTART
    )


class SparseHopper(BatchedTask):
    """Hopper-v5 with reward ``1[x − x_init > threshold]`` over arrays of N copies.

    Events (per step; how an episode reduces them):

    - ``reached`` (any, the success event): the torso was more than ``threshold`` past its
      initial x, i.e. the episode earned a sparse reward;
    - ``forward_distance`` (sum): the step's displacement of the torso, so an episode's value
      is its final x minus its start x;
    - ``dense_reward`` (sum): Hopper-v5's reward, so an episode's value is its dense return.

    Steps survived per episode are the trajectory lengths, the sparse return is the episode
    return. Actions are clipped to [-1, 1] before they reach the physics (docs/design.md §2); MuJoCo
    would clamp the controls the same way, so only the dense reward's control cost sees it.
    """

    name = "hopper"
    env_id = "htspg/SparseHopper-v0"
    # the Gymnasium face is Hopper-v5 itself (a MuJoCo env), not a BatchedTaskEnv
    entry_point = "htspg.envs.hopper_env:SparseHopperEnv"
    Params = SparseHopperParams
    params: SparseHopperParams
    config_extras = {"dynamics": "gymnasium Hopper-v5"}
    state_dim = 19  # time 1, qpos 6, qvel 6, act 0, qacc_warmstart 6 (a test checks it)
    observation_low = (-np.inf,) * OBS_DIM
    observation_high = (np.inf,) * OBS_DIM
    action_low = (-1.0,) * ACT_DIM
    action_high = (1.0,) * ACT_DIM
    max_episode_steps = 1000
    event_reduce = {"reached": "any", "forward_distance": "sum", "dense_reward": "sum"}
    success_event = "reached"
    title = "Sparse Hopper"
    success_label = "success rate (got 2.0 past the start)"
    # the evaluation columns Hopper's figures plot in their metrics panel (plot_metric_curves)
    metrics = {
        "eval_mean_return": "sparse return (steps with x − x_init > 2)",
        "eval_dense_reward_rate": "dense return (Hopper-v5 reward)",
        "eval_episode_length": "steps survived per episode",
        "eval_forward_distance_rate": "forward distance (final x − initial x)",
    }
    suite = "mujoco"
    # environment steps per seed (all batches), the same for every entry of a panel
    budget = 1_000_000
    # a tenth of the budget keeps a --quick Hopper figure within 10 minutes
    quick_factor = 0.1
    # htspg render films a MuJoCo scene
    renderable = True
    # An MLP 64-64 location (docs/design.md §2); TRPO and LOGO as in LOGO's code: a learned
    # state-independent log-scale starting at σ = 1, and up to 20 000 steps an iteration
    # (20 episodes of at most 1000 steps).
    defaults = {"location": "mlp"}
    algorithm_defaults = {
        "trpo": {"learn_sigma": True, "sigma": 1.0, "batch_size": 20},
        "logo": {"learn_sigma": True, "sigma": 1.0, "batch_size": 20},
    }

    def __init__(self, params: SparseHopperParams | None = None, **overrides: Any) -> None:
        super().__init__(params, **overrides)  # bad parameters fail before MuJoCo loads
        import mujoco

        from htspg.envs.hopper_env import SparseHopperEnv

        self._mujoco = mujoco
        # One Hopper-v5 env lends its model, data and parameters; it is never stepped itself.
        self.env = SparseHopperEnv(self.params.threshold)
        self._spec = _state_spec()
        model = self.env.model
        if mujoco.mj_stateSize(model, self._spec) != self.state_dim:
            raise RuntimeError("the Hopper model's state size differs from SparseHopper's")
        nq, nv = model.nq, model.nv
        self._qpos = slice(1, 1 + nq)
        self._qvel = slice(1 + nq, 1 + nq + nv)
        self._x_init = float(self.env.init_qpos[0])

    def initial_state(self, rng: np.random.Generator, n: int) -> Array:
        """Hopper-v5's reset for ``n`` copies: ``qpos``, then ``qvel``, each U(±0.005) around
        the model's initial values, drawn from ``rng`` copy by copy (so a generator seeded like
        ``env.reset(seed=s)`` gives that reset)."""
        env, mj = self.env, self._mujoco
        noise = env._reset_noise_scale
        out = np.empty((n, self.state_dim))
        for i in range(n):
            qpos = env.init_qpos + rng.uniform(-noise, noise, env.model.nq)
            qvel = env.init_qvel + rng.uniform(-noise, noise, env.model.nv)
            mj.mj_resetData(env.model, env.data)
            env.data.qpos[:] = qpos
            env.data.qvel[:] = qvel
            mj.mj_getState(env.model, env.data, out[i], self._spec)
        return out

    def observe(self, state: Array) -> Array:
        """Hopper-v5's observation: ``qpos[1:]`` and ``qvel`` clipped to ±10."""
        return np.concatenate(
            [state[:, self._qpos][:, 1:], np.clip(state[:, self._qvel], -10.0, 10.0)], axis=1
        )

    def step(self, state: Array, action: Array) -> Transition:
        """``frame_skip`` MuJoCo steps per copy, then Hopper-v5's reward and health check."""
        env, mj = self.env, self._mujoco
        model, data, spec = env.model, env.data, self._spec
        action = self.clip_action(action)
        state = np.ascontiguousarray(state)
        next_state = np.empty_like(state)
        for i in range(len(state)):
            mj.mj_setState(model, data, state[i], spec)
            data.ctrl[:] = action[i]
            mj.mj_step(model, data, env.frame_skip)
            mj.mj_getState(model, data, next_state[i], spec)
        qpos, qvel = next_state[:, self._qpos], next_state[:, self._qvel]
        x_before, x_after = state[:, self._qpos.start], qpos[:, 0]
        x_velocity = (x_after - x_before) / env.dt
        healthy = self._is_healthy(qpos, qvel)
        dense = (
            env._forward_reward_weight * x_velocity
            + healthy * env._healthy_reward
            - env._ctrl_cost_weight * np.sum(np.square(action), axis=1)
        )
        reached = (x_after - self._x_init > self.params.threshold).astype(np.float64)
        terminated = ~healthy if env._terminate_when_unhealthy else np.zeros(len(state), bool)
        events = {
            "reached": reached,
            "forward_distance": x_after - x_before,
            "dense_reward": dense,
        }
        return Transition(next_state, reached, terminated, events)

    def _is_healthy(self, qpos: Array, qvel: Array) -> np.ndarray:
        """Hopper-v5's ``is_healthy``, row by row (NaN compares false: unhealthy)."""
        env = self.env
        z, angle = qpos[:, 1], qpos[:, 2]
        rest = np.concatenate([qpos[:, 2:], qvel], axis=1)
        lo, hi = env._healthy_state_range
        z_lo, z_hi = env._healthy_z_range
        a_lo, a_hi = env._healthy_angle_range
        return (
            np.all((lo < rest) & (rest < hi), axis=1)
            & (z_lo < z)
            & (z < z_hi)
            & (a_lo < angle)
            & (angle < a_hi)
        )
