"""The compiled rollout of the 1-D tasks (docs/design.md §3, "Two ways to play the noise").

:func:`htspg.rollout.rollout` plays a :class:`~htspg.rollout.RolloutNoise` step by step in
numpy, every running trajectory at once; at the figures' small batches (B = 8–16 per seed) each
step is a handful of numpy calls on a few dozen rows, so Python's call overhead decides the
speed. Here the whole horizon loop — dynamics, termination, the location function (linear or
MLP) applied to the pre-drawn standardized noise, the scale, clipping at the environment — is
one numba function that plays the trajectories one after another and writes them out already
laid out trajectory by trajectory.

The dynamics are not copied: numba compiles the task's own ``step_row`` (and ``observe_row``),
written with the same elementwise function as its numpy ``step``, into a C callback that the
kernel calls. The kernel is compiled once for all tasks, and it and every callback are cached
on disk (numba's ``cache=True``, beside each module), so a process pays the compilation only
the first time on a machine. The noise, horizons and initial states are drawn as before
(:func:`htspg.rollout.draw_noise`), so the random streams are the same on both paths. With a
linear location on a 1-D state the two paths agree bit for bit; an MLP's ``tanh`` and matrix
products are rounded differently by numpy (vectorized ``tanh``, BLAS) than here, so there they
agree to the last bits (tests/test_compiled.py).

numba is optional: :func:`available` says whether this path can run; without numba, or for a
task without ``step_row`` (Sparse Hopper), rollouts take the numpy path.
"""

from __future__ import annotations

import importlib.util
import math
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
    step_row, observe_row = _callbacks(task.step_row, task.observe_row)
    # plain arrays and numbers only: numba types a tuple argument slowly (≈ 40 µs a call)
    return _compiled_kernel()(
        step_row,
        observe_row,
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
def _callbacks(step_row: Callable[..., Any], observe_row: Callable[..., Any]) -> tuple[Any, Any]:
    """A task's row functions compiled into C callbacks of fixed signatures (cached on disk
    beside the task's module), so that one compiled kernel serves every task."""
    from numba import types

    _register()
    row = types.float64[::1]
    step = _cfunc(types.void(row, row, row, row, row), step_row)
    return step, _cfunc(types.void(row, row), observe_row)


def _cfunc(signature: Any, function: Callable[..., Any]) -> Any:
    """``function`` as a numba C callback, cached on disk where numba can place a cache (not
    for a function without a source file, e.g. one made by ``exec``: compiled afresh)."""
    import numba

    try:
        return numba.cfunc(signature, cache=True, error_model="numpy")(function)
    except RuntimeError:  # numba: "cannot cache function ...: no locator available"
        return numba.cfunc(signature, error_model="numpy")(function)


@cache
def _compiled_kernel() -> Any:
    """:func:`kernel`, compiled on first use (and cached on disk beside this module)."""
    import numba

    _register()
    # error_model="numpy": no zero-division checks, whose branches keep loops from vectorizing
    return numba.njit(cache=True, error_model="numpy")(kernel)


_REGISTERED: set[Callable[..., Any]] = set()


def _register() -> None:
    """Let numba compile the plain functions the kernel and the row functions call: the
    tasks' :func:`~htspg.envs.base.compilable` dynamics and this module's helpers (in Python
    they stay the plain functions)."""
    from numba.extending import register_jitable

    helpers = {tanh: "always", layer: "never", location: "never", trajectory: "never"}
    for function in (*compilable_functions(), *helpers):
        if function not in _REGISTERED:
            register_jitable(inline=helpers.get(function, "never"), error_model="numpy")(function)
            _REGISTERED.add(function)


# tanh by expm1: Cody–Waite reduction of y = −2|x| to r = y − n ln 2 (ln 2 split in two so
# that n·C1 is exact), expm1(r) by its Taylor series to r¹³/13! (|r| ≤ ln2/2: truncation
# < 1e-17), expm1(y) = 2ⁿ expm1(r) + (2ⁿ − 1), tanh|x| = −expm1(y) / (2 + expm1(y)).
# No branch or library call, so a layer's loop vectorizes: 2.4 ns per value instead of libm's
# 6.9. Within 3 ulp of numpy's tanh (as is libm's), and NaN for NaN (tests/test_compiled.py).
_LN2_HI, _LN2_LO, _LOG2_E = 0.693145751953125, 1.42860682030941723212e-6, 1.4426950408889634
_C = [1.0 / math.factorial(k) for k in range(14)]
_C2, _C3, _C4, _C5, _C6, _C7, _C8, _C9, _C10, _C11, _C12, _C13 = _C[2:]


def tanh(x: float) -> float:
    """tanh(x) to within 3 ulp, in arithmetic a compiled loop vectorizes (see above)."""
    ax = math.fabs(x)
    # tanh(20) is 1 in double precision; written so that a NaN passes (NaN > 20 is false)
    # and comes out NaN, as numpy's tanh gives, not ±1
    ax = 20.0 if ax > 20.0 else ax
    y = -2.0 * ax
    n = math.floor(y * _LOG2_E + 0.5)
    r = (y - n * _LN2_HI) - n * _LN2_LO
    poly = _C10 + r * (_C11 + r * (_C12 + r * _C13))
    poly = _C6 + r * (_C7 + r * (_C8 + r * (_C9 + r * poly)))
    q = r * (1.0 + r * (_C2 + r * (_C3 + r * (_C4 + r * (_C5 + r * poly)))))
    scale = 1.0 / float(np.int64(1) << np.int64(-n))  # 2ⁿ, n in [-58, 0]
    em1 = scale * q + (scale - 1.0)
    return math.copysign(-em1 / (2.0 + em1), x)


def layer(theta, offset, fan_in, fan_out, src, dst, hidden):  # type: ignore[no-untyped-def]
    """``dst = src @ W + b`` (tanh'd if ``hidden``) with ``W[i, o]`` at
    ``theta[offset + i·fan_out + o]`` and ``b`` after it; returns the next layer's offset."""
    weights = theta[offset : offset + fan_in * fan_out]
    bias = theta[offset + fan_in * fan_out : offset + fan_in * fan_out + fan_out]
    for o in range(fan_out):
        dst[o] = 0.0
    i = 0
    # Rows of W four at a time, added in order: the sums round as the row-by-row loop's,
    # with a quarter of its loads and stores of dst. Contiguous rows: the loop vectorizes.
    while i + 4 <= fan_in:
        x0, x1, x2, x3 = src[i], src[i + 1], src[i + 2], src[i + 3]
        r0 = weights[i * fan_out : (i + 1) * fan_out]
        r1 = weights[(i + 1) * fan_out : (i + 2) * fan_out]
        r2 = weights[(i + 2) * fan_out : (i + 3) * fan_out]
        r3 = weights[(i + 3) * fan_out : (i + 4) * fan_out]
        for o in range(fan_out):
            dst[o] = (((dst[o] + x0 * r0[o]) + x1 * r1[o]) + x2 * r2[o]) + x3 * r3[o]
        i += 4
    while i < fan_in:
        x = src[i]
        row = weights[i * fan_out : (i + 1) * fan_out]
        for o in range(fan_out):
            dst[o] += x * row[o]
        i += 1
    for o in range(fan_out):
        dst[o] += bias[o]
    if hidden:
        for o in range(fan_out):
            dst[o] = tanh(dst[o])
    return offset + fan_in * fan_out + fan_out


def location(kind, theta, sizes, x, out, buf_a, buf_b):  # type: ignore[no-untyped-def]
    """μ_θ(x) of one row into ``out``: linear θᵀ[x, 1], or the MLP's layers (tanh hidden
    layers, linear output), in the parameter layout of :mod:`htspg.policies`."""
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


def trajectory(  # type: ignore[no-untyped-def]
    j, k, step_row, observe_row, env, xi, policy, out, work
):
    """Play trajectory ``j`` into the output rows from ``k`` on; the next free row."""
    params, low, high = env
    initial_state, horizon, offset, noise, batch_size = xi
    kind, theta, sizes, scale = policy
    obs, action, reward, t_index, length, episode_return, terminated, totals = out
    state, next_state, outcome, clipped, mu, buf_a, buf_b = work
    seed = j // batch_size
    # element loops, not slice operations: these arrays hold one to three numbers, and a
    # slice operation costs more than the arithmetic
    for i in range(len(state)):
        state[i] = initial_state[j, i]
    for t in range(horizon[j] + 1):
        observe_row(state, obs[k])
        location(kind, theta[seed], sizes, obs[k], mu, buf_a, buf_b)
        for i in range(len(mu)):
            a = mu[i] + scale[seed, i] * noise[offset[j] + t, i]
            action[k, i] = a
            clipped[i] = min(max(a, low[i]), high[i])  # clipped at the environment only
        step_row(state, clipped, params, next_state, outcome)
        reward[k], t_index[k] = outcome[0], t
        episode_return[j] += outcome[0]
        for e in range(totals.shape[1]):
            totals[j, e] += outcome[2 + e]
        length[j] += 1
        k += 1
        if outcome[1] != 0.0:
            terminated[j] = True
            break
        for i in range(len(state)):
            state[i] = next_state[i]
    return k


def kernel(  # type: ignore[no-untyped-def]
    step_row, observe_row, params, low, high, initial_state, horizon, offset, noise,
    batch_size, kind, theta, sizes, scale, n_events, obs_dim,
):  # fmt: skip
    """Every trajectory of the noise, one after another; the arrays of :func:`play`."""
    env = (params, low, high)
    xi = (initial_state, horizon, offset, noise, batch_size)
    policy = (kind, theta, sizes, scale)
    n_traj, state_dim = initial_state.shape
    act_dim, widest = sizes[len(sizes) - 1], sizes.max()
    capacity = noise.shape[0]  # Σ (T + 1): every trajectory runs to its horizon at most
    out = (
        np.empty((capacity, obs_dim)),
        np.empty((capacity, act_dim)),
        np.empty(capacity),
        np.empty(capacity, dtype=np.int64),
        np.zeros(n_traj, dtype=np.int64),
        np.zeros(n_traj),
        np.zeros(n_traj, dtype=np.bool_),
        np.zeros((n_traj, n_events)),
    )
    work = (
        np.empty(state_dim),
        np.empty(state_dim),
        np.empty(2 + n_events),
        np.empty(act_dim),
        np.empty(act_dim),
        np.empty(widest),
        np.empty(widest),
    )
    k = 0
    for j in range(n_traj):
        k = trajectory(j, k, step_row, observe_row, env, xi, policy, out, work)
    obs, action, reward, t_index, length, episode_return, terminated, totals = out
    return obs[:k], action[:k], reward[:k], t_index[:k], length, episode_return, terminated, totals
