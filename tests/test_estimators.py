"""The eq. 9 estimator is unbiased for ∇J(θ), J(θ) = E Σ_t γ^t r_t, against exact gradients.

The tasks are one- and two-step problems defined here, whose gradients are computed exactly
by one-dimensional quadrature of the pathwise (reparameterized) derivative — a formula that
shares nothing with the score-function estimator under test — and checked against finite
differences of J itself.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np
import pytest
import scipy.integrate

from htspg.advantages import StateBaseline
from htspg.distributions import Family, family_names, make_family
from htspg.envs.base import Array, BatchedTask, Transition
from htspg.estimators import GradientEstimate, random_horizon_gradient, score_weighted_sum
from htspg.policies import LinearLocation, Policy
from htspg.rollout import Batch, draw_noise, rollout

SIGMA = 0.5
GAMMA = 0.64  # γ^½ = 0.8: the horizon cuts the second step off a fifth of the time
STARTS = (-0.5, 1.0)
C0, C1 = 0.3, 0.2
THETAS = [(0.0, 0.0), (0.6, -0.4), (-1.0, 0.5)]
FAMILIES = ["gaussian", "cauchy", "student-t", "laplace", "logistic"]


def first_reward(a: Array) -> Array:
    """r_0(a) = exp(-(a - c0)²): smooth and bounded."""
    return np.exp(-((a - C0) ** 2))


class BanditTask(BatchedTask):
    """s0 uniform on STARTS; step 0 pays r_0(a_0) and moves to s1 = tanh(a_0); with
    ``steps=2``, step 1 pays 1{a_1 > c1}. Then the episode terminates. Actions are not clipped."""

    name = "bandit"
    env_id = "test/Bandit-v0"
    state_dim = 2  # (s, phase)
    observation_low = (-np.inf,)
    observation_high = (np.inf,)
    action_low = (-np.inf,)
    action_high = (np.inf,)
    max_episode_steps = 2
    event_reduce: ClassVar[dict[str, Any]] = {"hit": "any"}
    success_event = "hit"

    def __init__(self, steps: int) -> None:
        self.steps = steps

    def initial_state(self, rng: np.random.Generator, n: int) -> Array:
        """s0 uniform on STARTS, phase 0."""
        return np.stack([rng.choice(STARTS, n), np.zeros(n)], axis=1)

    def observe(self, state: Array) -> Array:
        """The position s only."""
        return state[:, :1]

    def step(self, state: Array, action: Array) -> Transition:
        """r_0 then, on the second step, the indicator reward; terminate after ``steps``."""
        a = action[:, 0]
        first = state[:, 1] == 0.0
        reward = np.where(first, first_reward(a), (a > C1).astype(np.float64))
        next_state = np.stack([np.tanh(a), state[:, 1] + 1.0], axis=1)
        terminated = next_state[:, 1] >= self.steps
        return Transition(next_state, reward, terminated, {"hit": (reward > 0.5) * 1.0})


#: (pdf, survival function) of each family's standard form, written out for fast quadrature
DENSITIES: dict[str, tuple[Callable[[float], float], Callable[[float], float]]] = {
    "gaussian": (
        lambda z: math.exp(-0.5 * z * z) / math.sqrt(2 * math.pi),
        lambda x: 0.5 * math.erfc(x / math.sqrt(2)),
    ),
    "cauchy": (lambda z: 1 / (math.pi * (1 + z * z)), lambda x: 0.5 - math.atan(x) / math.pi),
    "student-t": (  # ν = 2
        lambda z: (2 + z * z) ** -1.5,
        lambda x: 0.5 - x / (2 * math.sqrt(2 + x * x)),
    ),
    "laplace": (
        lambda z: 0.5 * math.exp(-abs(z)),
        lambda x: 0.5 * math.exp(-x) if x >= 0 else 1 - 0.5 * math.exp(x),
    ),
    "logistic": (
        lambda z: math.exp(-abs(z)) / (1 + math.exp(-abs(z))) ** 2,
        lambda x: 0.5 - 0.5 * math.tanh(x / 2),
    ),
}


def _expect(family: Family, fn: Callable[[float], float]) -> float:
    """E[fn(Z)] for Z from the family's standard form, by adaptive quadrature."""
    pdf = DENSITIES[family.name][0]
    parts = [(-math.inf, -1.0), (-1.0, 0.0), (0.0, 1.0), (1.0, math.inf)]
    return sum(
        scipy.integrate.quad(lambda z: fn(z) * pdf(z), lo, hi, epsabs=1e-12, epsrel=1e-11)[0]
        for lo, hi in parts
    )


def exact_objective(family: Family, theta: Array, steps: int) -> float:
    """J(θ) = E[r_0 + γ r_1] (γ r_1 only with two steps)."""
    slope, bias = (float(x) for x in theta)
    sf = DENSITIES[family.name][1]
    total = 0.0
    for s in STARTS:
        mu0 = slope * s + bias
        value = _expect(family, lambda z, mu0=mu0: math.exp(-((mu0 + SIGMA * z - C0) ** 2)))
        if steps == 2:
            value += GAMMA * _expect(
                family,
                lambda z, mu0=mu0: sf((C1 - slope * math.tanh(mu0 + SIGMA * z) - bias) / SIGMA),
            )
        total += value / len(STARTS)
    return total


def exact_gradient(family: Family, theta: Array, steps: int) -> Array:
    """∇J(θ) by the pathwise derivative a = μ + σz, each expectation by quadrature."""
    slope, bias = (float(x) for x in theta)
    pdf = DENSITIES[family.name][0]
    grad = np.zeros(2)
    for s in STARTS:
        phi0 = (s, 1.0)
        mu0 = slope * s + bias

        def first(z: float, mu0: float = mu0) -> float:
            a0 = mu0 + SIGMA * z
            return -2.0 * (a0 - C0) * math.exp(-((a0 - C0) ** 2))  # r_0'(a_0)

        slope0 = _expect(family, first)
        for i in range(2):
            grad[i] += slope0 * phi0[i] / len(STARTS)
            if steps == 1:
                continue

            def second(z: float, mu0: float = mu0, i: int = i, phi: float = phi0[i]) -> float:
                a0 = mu0 + SIGMA * z
                mu1 = slope * math.tanh(a0) + bias
                # μ_1 = θ_s tanh(θ_s s + θ_b + σz) + θ_b, differentiated in θ_i
                dmu1 = (math.tanh(a0), 1.0)[i] + slope * (1 - math.tanh(a0) ** 2) * phi
                # d/dμ P(μ + σZ > c1) = pdf((c1 - μ)/σ) / σ
                return pdf((C1 - mu1) / SIGMA) / SIGMA * dmu1

            grad[i] += GAMMA * _expect(family, second) / len(STARTS)
    return grad


def _family(name: str) -> Family:
    return make_family(name, **({"nu": 2.0} if name == "student-t" else {}))


def _policy(family: Family) -> Policy:
    return Policy(family, LinearLocation(1, 1), SIGMA)


def monte_carlo(
    policy: Policy,
    theta: Array,
    steps: int,
    seeds: int = 50,
    batch_size: int = 2000,
    weights: Callable[[Batch], Array] | None = None,
    stream: int = 0,
    baseline: Callable[[Batch], Array] | None = None,
) -> tuple[Array, Array, Batch]:
    """Mean and standard error of ``seeds`` independent batch estimates of ∇J (with
    ``baseline``: eq. 9 with b(s_t) of every step subtracted, as the algorithms' option)."""
    task = BanditTask(steps)
    rngs = [np.random.default_rng([stream, k]) for k in range(seeds)]
    thetas = np.tile(theta, (seeds, 1))
    batch = rollout(
        task, policy, thetas, draw_noise(task, policy.family, rngs, batch_size, gamma=GAMMA)
    )
    if weights is None:
        values = None if baseline is None else baseline(batch)
        est = random_horizon_gradient(policy, thetas, batch, GAMMA, values)
    else:
        est = score_weighted_sum(policy, thetas, batch, weights(batch))
    return est.mean(0), est.std(0, ddof=1) / np.sqrt(seeds), batch


@pytest.mark.parametrize("steps", [1, 2])
@pytest.mark.parametrize("family_name", FAMILIES)
def test_exact_gradient_matches_finite_differences(family_name: str, steps: int) -> None:
    """The quadrature reference ∇J agrees with central differences of the quadrature J."""
    family = _family(family_name)
    pdf, sf = DENSITIES[family_name]
    for z in (-30.0, -2.0, -0.3, 0.0, 0.7, 4.0):
        assert pdf(z) == pytest.approx(family.scipy().pdf(z), rel=1e-12)
        assert sf(z) == pytest.approx(family.scipy().sf(z), rel=1e-10)
    for theta in map(np.array, THETAS):
        h = 1e-3
        fd = np.array(
            [
                (
                    exact_objective(family, theta + h * e, steps)
                    - exact_objective(family, theta - h * e, steps)
                )
                / (2 * h)
                for e in np.eye(2)
            ]
        )
        np.testing.assert_allclose(exact_gradient(family, theta, steps), fd, atol=2e-6)


@pytest.mark.parametrize("steps", [1, 2])
@pytest.mark.parametrize("family_name", FAMILIES)
def test_random_horizon_gradient_is_unbiased(family_name: str, steps: int) -> None:
    """The mean of 100k-trajectory estimates lies within 4 standard errors of the exact ∇J."""
    family = _family(family_name)
    policy = _policy(family)
    for i, theta in enumerate(map(np.array, THETAS)):
        exact = exact_gradient(family, theta, steps)
        mean, se = monte_carlo(policy, theta, steps, stream=i)[:2]
        assert np.all(se > 0) and np.all(se < 0.02)
        assert np.all(np.abs(mean - exact) < 4 * se), (theta.tolist(), mean, exact, se)


def fixed_baseline(batch: Batch) -> Array:
    """A baseline that is a function of the state alone, far from V: b(s) = 0.7 + 0.5 tanh 3s."""
    return 0.7 + 0.5 * np.tanh(3.0 * batch.obs[:, 0])


def fitted_baseline(policy: Policy, theta: Array, steps: int) -> Callable[[Batch], Array]:
    """b = V_w, the algorithms' :class:`StateBaseline` fitted on an earlier batch of the same
    policy (its own stream), as HT-SPG's and RPG's ``baseline`` uses the previous batch's fit."""
    task, rng = BanditTask(steps), np.random.default_rng(99)
    earlier = rollout(
        task, policy, theta[None], draw_noise(task, policy.family, [rng], 2000, gamma=GAMMA)
    )
    network = StateBaseline(1, (8,))
    fitted = network.fit(network.ensure(np.zeros((1, 0)), [rng]), earlier, GAMMA)
    return lambda batch: network.value.predict(fitted[0], batch.obs)


@pytest.mark.parametrize("kind", ["fixed", "fitted"])
@pytest.mark.parametrize("steps", [1, 2])
@pytest.mark.parametrize("family_name", FAMILIES)
def test_random_horizon_gradient_with_a_baseline_is_unbiased(
    family_name: str, steps: int, kind: str
) -> None:
    """Eq. 9 with a state-value baseline subtracted (weight Σ_{t'≥t} γ^{t'/2} r_{t'} −
    γ^{t/2} b(s_t)) still lies within 4 standard errors of the exact ∇J, for a fixed b(s)
    and for V_w fitted on an earlier batch; on two steps b(s_1) depends on a_0, and still
    adds no bias, since it multiplies only the score of a_1."""
    family = _family(family_name)
    policy = _policy(family)
    for i, theta in enumerate(map(np.array, THETAS)):
        exact = exact_gradient(family, theta, steps)
        b = fixed_baseline if kind == "fixed" else fitted_baseline(policy, theta, steps)
        mean, se = monte_carlo(policy, theta, steps, stream=i, baseline=b)[:2]
        assert np.all(se > 0) and np.all(se < 0.02)
        assert np.all(np.abs(mean - exact) < 4 * se), (theta.tolist(), mean, exact, se)


def test_a_fitted_baseline_lowers_the_variance_and_an_action_dependent_one_is_detected() -> None:
    """The fitted V_w shrinks the estimate's standard error; a 'baseline' that reads the
    batch's own actions (b = a_t) biases it, and the test sees that."""
    family = _family("gaussian")
    policy = _policy(family)
    theta = np.array([0.6, -0.4])
    exact = exact_gradient(family, theta, 2)
    _, se_plain, _ = monte_carlo(policy, theta, 2)
    _, se_fitted, _ = monte_carlo(policy, theta, 2, baseline=fitted_baseline(policy, theta, 2))
    assert np.all(se_fitted < 0.8 * se_plain), (se_fitted, se_plain)  # measured: 0.66, 0.53
    mean, se, _ = monte_carlo(policy, theta, 2, baseline=lambda b: b.action[:, 0])
    assert np.max(np.abs(mean - exact) / se) > 8


def test_wrong_weightings_are_detected() -> None:
    """The test has power: γ^t instead of γ^{t/2}, or dropping Σ_{τ<t} scores, is rejected."""
    family = _family("gaussian")
    policy = _policy(family)
    theta = np.array([0.6, -0.4])
    exact = exact_gradient(family, theta, 2)
    wrong = {
        "full discount": lambda b: b.reward_to_go(GAMMA),
        "own score only": lambda b: GAMMA ** (b.t / 2) * b.reward,
    }
    for name, weights in wrong.items():
        mean, se, _ = monte_carlo(policy, theta, 2, weights=weights)
        assert np.max(np.abs(mean - exact) / se) > 8, name


def test_horizon_zero_sees_only_the_first_reward() -> None:
    """With T = 0 a trajectory stops after step 0; P(T ≥ 1) = γ^½ of them take the second."""
    policy = _policy(_family("gaussian"))
    _, _, batch = monte_carlo(policy, np.zeros(2), 2, seeds=4, batch_size=5000)
    assert set(np.unique(batch.length)) == {1, 2}
    assert abs((batch.length == 2).mean() - np.sqrt(GAMMA)) < 0.01
    assert np.all(batch.t < batch.length[batch.trajectory])


SCORES: dict[str, Callable[[Array], Array]] = {
    # ψ(z) = -(log f)'(z) of the standard density
    "gaussian": lambda z: z,
    "cauchy": lambda z: 2 * z / (1 + z**2),
    "student-t": lambda z: 3.0 * z / (2.0 + z**2),  # ν = 2
    "laplace": np.sign,
    "logistic": lambda z: np.tanh(z / 2),
}


@pytest.mark.parametrize("learn_scale", [False, True])
@pytest.mark.parametrize("family_name", list(SCORES))
def test_score_matches_analytic_form(family_name: str, learn_scale: bool) -> None:
    """∂/∂θ log π = ψ(z)/σ · [s, 1], and ∂/∂log σ log π = -1 + z ψ(z), for the linear location."""
    family = _family(family_name)
    policy = Policy(family, LinearLocation(1, 1), SIGMA, learn_scale=learn_scale)
    rng = np.random.default_rng(3)
    n = 40
    theta = rng.normal(0, 1, (n, policy.num_params))
    if learn_scale:
        theta[:, -1] = np.log(rng.uniform(0.2, 2.0, n))
    task = BanditTask(1)
    xi = draw_noise(task, family, [np.random.default_rng(k) for k in range(n)], 1, gamma=0.5)
    batch = rollout(task, policy, theta, xi)
    assert batch.env_steps == n  # one step per seed: the estimate below is that step's score
    score = score_weighted_sum(policy, theta, batch, np.ones(n))

    sigma = policy.numpy_scale(theta)[:, 0]
    z = xi.noise[xi.offset, 0]
    s = batch.obs[:, 0]
    psi = SCORES[family_name](z)
    np.testing.assert_allclose(batch.action[:, 0], theta[:, 0] * s + theta[:, 1] + sigma * z)
    np.testing.assert_allclose(score[:, 0], psi / sigma * s, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(score[:, 1], psi / sigma, rtol=1e-9, atol=1e-9)
    if learn_scale:
        np.testing.assert_allclose(score[:, 2], -1 + z * psi, rtol=1e-9, atol=1e-9)


def test_score_weighted_sum_divides_by_batch_size_and_is_linear() -> None:
    """The weighted sum is (1/B) Σ weight·score per seed, linear in the weights."""
    policy = _policy(_family("cauchy"))
    task = BanditTask(2)
    rngs = [np.random.default_rng(k) for k in range(3)]
    theta = np.array([[0.2, 0.1], [0.0, -0.3], [1.0, 0.0]])
    batch = rollout(task, policy, theta, draw_noise(task, policy.family, rngs, 4, gamma=GAMMA))
    w1 = np.random.default_rng(0).normal(size=batch.env_steps)
    w2 = np.random.default_rng(1).normal(size=batch.env_steps)
    a = score_weighted_sum(policy, theta, batch, w1)
    b = score_weighted_sum(policy, theta, batch, w2)
    np.testing.assert_allclose(score_weighted_sum(policy, theta, batch, 2 * w1 + w2), 2 * a + b)
    # Per-step scores, summed by hand per seed and divided by B = 4.
    per_step = np.stack(
        [
            score_weighted_sum(policy, theta, _one_step(batch, i), np.ones(1)).sum(0)
            for i in range(batch.env_steps)
        ]
    )
    by_hand = np.stack([(w1[:, None] * per_step)[batch.seed == k].sum(0) / 4 for k in range(3)])
    np.testing.assert_allclose(a, by_hand, rtol=1e-10, atol=1e-12)
    assert isinstance(GradientEstimate(a, batch).grad, np.ndarray)


def _one_step(batch: Batch, i: int) -> Batch:
    """Step ``i`` of ``batch`` as a batch of its own (one trajectory of one seed; B = 1)."""
    seed = int(batch.seed[i])
    return Batch(
        num_seeds=batch.num_seeds,
        batch_size=1,
        obs=batch.obs[i : i + 1],
        action=batch.action[i : i + 1],
        reward=batch.reward[i : i + 1],
        t=np.zeros(1, dtype=np.int64),
        trajectory=np.array([seed]),
        seed=np.array([seed]),
        length=np.eye(batch.num_seeds, dtype=np.int64)[seed],
        episode_return=np.zeros(batch.num_seeds),
        terminated=np.zeros(batch.num_seeds, dtype=bool),
        events={},
    )


@pytest.mark.parametrize("learn_scale", [False, True])
@pytest.mark.parametrize("family_name", family_names())
def test_closed_form_linear_score_equals_autograd(family_name: str, learn_scale: bool) -> None:
    """The closed-form score of a linear location (the family's (log f)') is the autograd
    pass's, for every family, a 3-D observation, 2-D actions, a learned scale and steps of
    weight 0 left out."""
    family = make_family(family_name)
    location = LinearLocation(3, 2)
    policy = Policy(family, location, 0.4, learn_scale=learn_scale)
    autograd = Policy(dataclasses.replace(family, dlogf=None), location, 0.4, learn_scale)
    rng = np.random.default_rng(7)
    length = np.repeat([10, 14, 16], 5)  # 3 seeds × 5 trajectories
    trajectory = np.repeat(np.arange(15), length)
    n, seed = len(trajectory), trajectory // 5
    theta = rng.normal(0, 0.5, (3, policy.num_params))
    obs = rng.normal(size=(n, 3))
    w = theta[seed, : location.num_params].reshape(n, 2, 4)
    mu = np.einsum("nad,nd->na", w[..., :3], obs) + w[..., 3]
    action = mu + policy.numpy_scale(theta)[seed] * family.standard_noise(rng, (n, 2))
    batch = Batch(
        num_seeds=3, batch_size=5, obs=obs, action=action, reward=np.zeros(n),
        t=np.zeros(n, dtype=np.int64), trajectory=trajectory, seed=seed, length=length,
        episode_return=np.zeros(15), terminated=np.zeros(15, dtype=bool), events={},
    )  # fmt: skip
    weight = rng.normal(size=n) * (rng.random(n) < 0.7)
    fast = score_weighted_sum(policy, theta, batch, weight)
    slow = score_weighted_sum(autograd, theta, batch, weight)
    np.testing.assert_allclose(fast, slow, rtol=1e-11, atol=1e-13 * np.abs(slow).max())
