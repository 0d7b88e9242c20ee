"""The compiled rollout of the 1-D tasks (docs/design.md §3, "Backends").

:func:`htspg.rollout.rollout` plays a :class:`~htspg.rollout.RolloutNoise` step by step in
numpy, every running trajectory at once; at the figures' small batches (B = 8–16 per seed) each
step is a handful of numpy calls on a few dozen rows, so Python's call overhead decides the
speed. Here the whole horizon loop — dynamics, termination, the location function (linear or
MLP) applied to the pre-drawn standardized noise, the scale, clipping at the environment — is
one numba function, compiled once per task and cached on disk, that plays the trajectories one
after another and writes them out already laid out trajectory by trajectory.

The dynamics are not copied: numba compiles the task's own ``step_row``, written with the same
elementwise function as its numpy ``step``. The noise, horizons and initial states are drawn as
before (:func:`htspg.rollout.draw_noise`), so the random streams are the same on both paths.
With a linear location the two paths agree bit for bit; an MLP's ``tanh`` and matrix products
are rounded differently by numpy (vectorized ``tanh``, BLAS) than by compiled scalar loops, so
there they agree to about 1e-15 per step (tests/test_compiled.py).

numba is optional: :func:`available` says whether this path can run; without numba, or for a
task without ``step_row`` (Sparse Hopper), rollouts take the numpy path.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from htspg.envs.base import BatchedTask, compilable_functions
from htspg.policies import LinearLocation, MLPLocation, Policy

Array = NDArray[np.float64]

#: location kinds the kernel knows, by the code it branches on
LINEAR, MLP = 0, 1


def available() -> bool:
    """Whether numba is installed (the compiled rollout can run)."""
    return importlib.util.find_spec("numba") is not None


def supports(task: BatchedTask, policy: Policy) -> bool:
    """Whether the compiled rollout can play ``task`` under ``policy``: numba is installed,
    the task has a ``step_row`` and the location is linear or an MLP."""
    return (
        task.step_row is not None
        and isinstance(policy.location, LinearLocation | MLPLocation)
        and available()
    )


def _location_args(policy: Policy, theta: Array) -> tuple[int, Array, NDArray[np.int64]]:
    """The location's kind code, its parameters ``[S, d]`` and its layer sizes."""
    loc_params = np.ascontiguousarray(theta[:, : policy.location.num_params])
    location = policy.location
    if isinstance(location, MLPLocation):
        sizes = (location.obs_dim, *location.hidden, location.act_dim)
        return MLP, loc_params, np.array(sizes, dtype=np.int64)
    return LINEAR, loc_params, np.array([location.obs_dim, location.act_dim], dtype=np.int64)


def play(task: BatchedTask, policy: Policy, theta: Array, xi: Any) -> tuple[Array, ...]:
    """Play the noise ``xi`` under ``theta[S, d]`` through the compiled kernel.

    Returns per step (trajectory by trajectory, in time order) ``obs``, the unclipped
    ``action``, ``reward`` and ``t``, and per trajectory ``length``, ``episode_return``,
    ``terminated`` and the event totals ``[trajectories, events]``.
    """
    kind, loc_params, sizes = _location_args(policy, theta)
    scale = np.ascontiguousarray(policy.numpy_scale(theta), dtype=np.float64)
    kernel = _kernel(task.step_row, task.observe_row)
    return kernel(
        np.ascontiguousarray(task.row_params(), dtype=np.float64),
        np.asarray(task.action_low, dtype=np.float64),
        np.asarray(task.action_high, dtype=np.float64),
        np.ascontiguousarray(xi.initial_state, dtype=np.float64),
        xi.horizon,
        xi.offset,
        np.ascontiguousarray(xi.noise, dtype=np.float64),
        xi.batch_size,
        kind,
        loc_params,
        sizes,
        scale,
        len(task.event_reduce),
        task.obs_dim,
    )


@cache
def _kernel(step_row: Callable[..., Any], observe_row: Callable[..., Any]) -> Any:
    """The rollout kernel specialized to one task's row functions, compiled on first call
    (numba caches the machine code on disk, so later processes load it)."""
    import numba
    from numba.extending import register_jitable

    for function in compilable_functions():
        if function not in _REGISTERED:
            register_jitable(function)
            _REGISTERED.add(function)
    jit = numba.njit
    location = jit(_make_location(jit(_layer)))
    return _make_kernel(jit(step_row), jit(observe_row), location, jit)


#: the compilable functions already registered with numba (registering twice would clash)
_REGISTERED: set[Callable[..., Any]] = set()


def _layer(theta, offset, fan_in, fan_out, src, dst, hidden):  # type: ignore[no-untyped-def]
    """One layer ``dst = src @ W + b`` (tanh'd if ``hidden``) with ``W[i, o]`` at
    ``theta[offset + i·fan_out + o]`` and ``b`` after it; returns the next layer's offset."""
    weights = theta[offset : offset + fan_in * fan_out]
    bias = theta[offset + fan_in * fan_out : offset + fan_in * fan_out + fan_out]
    for o in range(fan_out):
        dst[o] = 0.0
    for i in range(fan_in):  # row by row of W: contiguous, so the inner loop vectorizes
        x = src[i]
        row = weights[i * fan_out : (i + 1) * fan_out]
        for o in range(fan_out):
            dst[o] += x * row[o]
    for o in range(fan_out):
        dst[o] += bias[o]
    if hidden:
        for o in range(fan_out):
            dst[o] = np.tanh(dst[o])
    return offset + fan_in * fan_out + fan_out


def _make_location(layer: Any) -> Any:
    """The location of one row around a compiled :func:`_layer`."""

    def location(kind, theta, sizes, x, out, buf_a, buf_b):  # type: ignore[no-untyped-def]
        """μ_θ(x) of one row into ``out``: linear θᵀ[x, 1], or the MLP's layers (tanh
        hidden layers, linear output), in the parameter layout of :mod:`htspg.policies`."""
        if kind == LINEAR:
            obs_dim, act_dim = sizes[0], sizes[1]
            for a in range(act_dim):
                row = a * (obs_dim + 1)
                acc = theta[row] * x[0]
                for d in range(1, obs_dim):
                    acc += theta[row + d] * x[d]
                out[a] = acc + theta[row + obs_dim]
            return
        last = len(sizes) - 2
        for i in range(sizes[0]):
            buf_a[i] = x[i]
        offset = 0
        for k in range(last + 1):  # hidden layers alternate between the two buffers
            fan_in, fan_out = sizes[k], sizes[k + 1]
            if k == last:
                src = buf_a if k % 2 == 0 else buf_b
                offset = layer(theta, offset, fan_in, fan_out, src, out, False)
            elif k % 2 == 0:
                offset = layer(theta, offset, fan_in, fan_out, buf_a, buf_b, True)
            else:
                offset = layer(theta, offset, fan_in, fan_out, buf_b, buf_a, True)

    return location


def _make_kernel(step_row: Any, observe_row: Any, location: Any, jit: Any) -> Any:
    """Build the horizon loop around compiled row functions (closed over: numba treats them
    as constants and inlines the calls)."""

    def kernel(  # type: ignore[no-untyped-def]
        params,
        low,
        high,
        initial_state,
        horizon,
        offset,
        noise,
        batch_size,
        kind,
        theta,
        sizes,
        scale,
        n_events,
        obs_dim,
    ):
        n_traj, state_dim = initial_state.shape
        act_dim = sizes[len(sizes) - 1]
        widest = 1
        for k in range(len(sizes)):
            widest = max(widest, sizes[k])
        capacity = noise.shape[0]  # Σ (T + 1): every trajectory runs to its horizon at most
        obs = np.empty((capacity, obs_dim))
        action = np.empty((capacity, act_dim))
        reward = np.empty(capacity)
        t_index = np.empty(capacity, dtype=np.int64)
        length = np.zeros(n_traj, dtype=np.int64)
        episode_return = np.zeros(n_traj)
        terminated = np.zeros(n_traj, dtype=np.bool_)
        totals = np.zeros((n_traj, n_events))
        state, next_state = np.empty(state_dim), np.empty(state_dim)
        events, clipped = np.empty(n_events), np.empty(act_dim)
        mu, buf_a, buf_b = np.empty(act_dim), np.empty(widest), np.empty(widest)
        k = 0
        for j in range(n_traj):
            seed = j // batch_size
            for i in range(state_dim):
                state[i] = initial_state[j, i]
            for t in range(horizon[j] + 1):
                observe_row(state, obs[k])
                location(kind, theta[seed], sizes, obs[k], mu, buf_a, buf_b)
                for i in range(act_dim):
                    a = mu[i] + scale[seed, i] * noise[offset[j] + t, i]
                    action[k, i] = a
                    clipped[i] = min(max(a, low[i]), high[i])
                r, done = step_row(state, clipped, params, next_state, events)
                reward[k] = r
                t_index[k] = t
                episode_return[j] += r
                for e in range(n_events):
                    totals[j, e] += events[e]
                k += 1
                length[j] += 1
                if done:
                    terminated[j] = True
                    break
                for i in range(state_dim):
                    state[i] = next_state[i]
        return (
            obs[:k],
            action[:k],
            reward[:k],
            t_index[:k],
            length,
            episode_return,
            terminated,
            totals,
        )

    return jit(kernel)
