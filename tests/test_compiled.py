"""The compiled rollout against the numpy reference: the same noise, the same trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from htspg import compiled
from htspg.distributions import family_names, make_family
from htspg.envs import TASKS, make_task
from htspg.envs.base import BatchedTask
from htspg.errors import HtspgError
from htspg.estimators import random_horizon_gradient
from htspg.policies import Policy, make_location
from htspg.rollout import Batch, draw_noise, rollout

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba is not installed")

COMPILED_TASKS = [name for name, task in TASKS.items() if task.step_row is not None]
SIGMA = {"mario": 0.05, "pmc": 2.0, "pendulum": 0.5}
# An MLP's tanh and matrix products round differently in numpy (vectorized tanh, BLAS) and
# in compiled scalar loops. Within the first EARLY steps of a trajectory the paths agree to
# MLP_RTOL; Sparse Pendulum's swinging dynamics then amplify the last-bit differences, and
# over a whole 200-step evaluation episode they stay below LATE_RTOL.
MLP_RTOL, EARLY, LATE_RTOL = 1e-12, 50, 1e-9


def _policy(task: BatchedTask, family: str, location: str, learn_scale: bool = False) -> Policy:
    loc = make_location(location, task.obs_dim, task.act_dim, (16, 8))
    return Policy(make_family(family), loc, SIGMA[task.name], learn_scale)


def _theta(policy: Policy, seeds: int) -> np.ndarray:
    """Parameters away from the initial ones, so that every term of the location matters."""
    rngs = [np.random.default_rng(1000 + s) for s in range(seeds)]
    return np.stack([policy.initial_params(r) + r.normal(0, 0.3, policy.num_params) for r in rngs])


def _pair(task: BatchedTask, policy: Policy, theta: np.ndarray, **horizon) -> tuple[Batch, Batch]:
    rngs = [np.random.default_rng(s) for s in range(len(theta))]
    xi = draw_noise(task, policy.family, rngs, 6, **horizon)
    return rollout(task, policy, theta, xi, "numpy"), rollout(task, policy, theta, xi, "compiled")


def _assert_same(a: Batch, b: Batch, rtol: float) -> None:
    """Identical structure (steps, horizons, terminations, event indicators); values equal to
    ``rtol`` relative to each array's largest magnitude (0: bit for bit)."""
    for name in ("t", "trajectory", "seed", "length", "terminated"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name in ("obs", "action", "reward", "episode_return"):
        x, y = getattr(a, name), getattr(b, name)
        if rtol == 0:
            np.testing.assert_array_equal(x, y, err_msg=name)
        else:
            np.testing.assert_allclose(x, y, rtol=0, atol=rtol * max(np.abs(x).max(), 1.0))
    assert a.events.keys() == b.events.keys()
    for name in a.events:
        np.testing.assert_array_equal(a.events[name], b.events[name], err_msg=name)


@pytest.mark.parametrize("family", family_names())
@pytest.mark.parametrize("name", COMPILED_TASKS)
def test_linear_policies_give_the_same_trajectories_bit_for_bit_on_1d_states(
    name: str, family: str
) -> None:
    """Mario and PMC (1-D states, linear location): every number identical, random horizons
    and evaluation-length episodes alike; Sparse Pendulum's 3-D observation sums θᵀφ in
    another order than numpy's einsum, so there the agreement is to the last bits."""
    task = make_task(name)
    policy = _policy(task, family, "linear")
    theta = _theta(policy, 3)
    rtol = 0.0 if task.obs_dim == 1 else MLP_RTOL
    _assert_same(*_pair(task, policy, theta, gamma=0.99), rtol)
    _assert_same(*_pair(task, policy, theta, horizon=task.max_episode_steps), rtol)


@pytest.mark.parametrize("family", ["cauchy", "gaussian", "student-t"])
@pytest.mark.parametrize("name", COMPILED_TASKS)
def test_mlp_policies_give_the_same_trajectories(name: str, family: str) -> None:
    """MLP locations (and a learned scale): the same steps, horizons, terminations and
    events; the same values to ``MLP_RTOL`` in the first ``EARLY`` steps of every trajectory
    and to ``LATE_RTOL`` over whole evaluation episodes."""
    task = make_task(name)
    policy = _policy(task, family, "mlp", learn_scale=True)
    theta = _theta(policy, 2)
    a, b = _pair(task, policy, theta, horizon=task.max_episode_steps)
    _assert_same(a, b, LATE_RTOL)
    early = a.t < EARLY
    for name in ("obs", "action", "reward"):
        x, y = getattr(a, name)[early], getattr(b, name)[early]
        np.testing.assert_allclose(x, y, rtol=0, atol=MLP_RTOL * max(np.abs(x).max(), 1.0))


@pytest.mark.parametrize("name", COMPILED_TASKS)
def test_the_gradient_estimates_agree(name: str) -> None:
    """Eq. 9 from either path's batch: the same estimate (bit for bit on 1-D states)."""
    task = make_task(name)
    policy = _policy(task, "cauchy", "linear")
    theta = _theta(policy, 3)
    a, b = _pair(task, policy, theta, gamma=0.99)
    ga, gb = (random_horizon_gradient(policy, theta, x, 0.99) for x in (a, b))
    if task.obs_dim == 1:
        np.testing.assert_array_equal(ga, gb)
    else:
        np.testing.assert_allclose(ga, gb, rtol=1e-9, atol=1e-12 * np.abs(ga).max())


@pytest.mark.parametrize("name", COMPILED_TASKS)
def test_a_seed_alone_equals_the_seed_inside_a_batch(name: str) -> None:
    """Seed k's compiled trajectories do not depend on the seeds played beside it."""
    task = make_task(name)
    policy = _policy(task, "cauchy", "mlp")
    theta = _theta(policy, 3)
    rngs = [np.random.default_rng(s) for s in range(3)]
    together = rollout(task, policy, theta, draw_noise(task, policy.family, rngs, 4, gamma=0.99))
    alone_xi = draw_noise(task, policy.family, [np.random.default_rng(2)], 4, gamma=0.99)
    alone = rollout(task, policy, theta[2:], alone_xi)
    steps = together.seed_slices()[2]
    np.testing.assert_array_equal(together.obs[steps], alone.obs)
    np.testing.assert_array_equal(together.reward[steps], alone.reward)
    np.testing.assert_array_equal(together.length[8:], alone.length)


def test_the_row_step_is_the_array_step() -> None:
    """Each task's ``step_row``, run as plain Python on one copy, is its numpy ``step``."""
    rng = np.random.default_rng(0)
    for name in COMPILED_TASKS:
        task = make_task(name)
        state = task.initial_state(rng, 5) + rng.normal(0, 0.3, (5, task.state_dim))
        action = task.clip_action(rng.normal(0, 2 * SIGMA[name], (5, task.act_dim)))
        tr = task.step(state, action)
        for i in range(5):
            next_state = np.empty(task.state_dim)
            outcome = np.empty(2 + len(task.event_reduce))
            task.step_row(state[i], action[i], task.row_params(), next_state, outcome)
            np.testing.assert_array_equal(next_state, tr.next_state[i])
            events = [tr.events[e][i] for e in task.event_reduce]
            np.testing.assert_array_equal(outcome, [tr.reward[i], tr.terminated[i], *events])


def test_falls_back_to_numpy_without_numba_or_a_compiled_form(monkeypatch) -> None:
    """No numba, or a task without ``step_row``: the numpy path, with no error."""
    task = make_task("pmc")
    policy = _policy(task, "cauchy", "linear")
    theta = _theta(policy, 2)
    reference, _ = _pair(task, policy, theta, gamma=0.99)
    monkeypatch.setattr(compiled, "available", lambda: False)
    assert not compiled.supports(task, policy)
    _, fallback = _pair(task, policy, theta, gamma=0.99)
    _assert_same(reference, fallback, 0.0)
    monkeypatch.undo()
    monkeypatch.setattr(type(task), "step_row", None)
    assert not compiled.supports(task, policy)


def test_an_unknown_backend_is_refused() -> None:
    task = make_task("mario")
    policy = _policy(task, "cauchy", "linear")
    xi = draw_noise(task, policy.family, [np.random.default_rng(0)], 2, gamma=0.9)
    with pytest.raises(ValueError, match="unknown rollout backend 'jax'"):
        rollout(task, policy, _theta(policy, 1), xi, "jax")


def test_compiled_tanh_is_numpys_to_3_ulp_and_keeps_nan() -> None:
    """The kernel's tanh: within 3 ulp of numpy's over the range a layer meets, ±1 past
    ±20 and at ±∞, and NaN for NaN (a clamp that took NaN to 20 made it ±1)."""
    import numba

    tanh = numba.njit(error_model="numpy")(compiled.tanh)
    x = np.concatenate([np.linspace(-25.0, 25.0, 2001), np.geomspace(1e-300, 1e-3, 100)])
    got, expected = np.array([tanh(v) for v in x]), np.tanh(x)
    ulp = np.spacing(np.abs(expected))
    assert np.max(np.abs(got - expected) / np.where(ulp > 0, ulp, 1e-320)) <= 3
    assert tanh(np.inf) == 1.0 and tanh(-np.inf) == -1.0
    assert np.isnan(tanh(np.nan))


def test_the_kernel_carries_a_nan_parameter_into_the_actions() -> None:
    """An MLP with a NaN weight plays NaN actions through the compiled kernel (not the
    ±1 of a saturated tanh), as through numpy."""
    task = make_task("pmc")
    policy = _policy(task, "cauchy", "mlp")
    theta = _theta(policy, 1)
    theta[0, 0] = np.nan
    xi = draw_noise(task, policy.family, [np.random.default_rng(0)], 2, gamma=0.9)
    action = compiled.play(task, policy, theta, xi)[1]
    assert np.isnan(action).all()


@pytest.mark.parametrize("backend", ["compiled", "numpy"])
def test_a_rollout_refuses_parameters_that_are_not_finite(backend: str) -> None:
    """A NaN or infinite θ stops the rollout with one line naming the seed and the entry."""
    task = make_task("mario")
    policy = _policy(task, "cauchy", "mlp")
    theta = _theta(policy, 3)
    theta[1, 7] = np.nan
    theta[2, 0] = np.inf
    xi = draw_noise(task, policy.family, [np.random.default_rng(s) for s in range(3)], 2, gamma=0.9)
    with pytest.raises(HtspgError, match=r"not finite for seed index\(es\) \[1, 2\].*θ\[7\]"):
        rollout(task, policy, theta, xi, backend)
