"""The trust-region step: conjugate gradient, Fisher matrices, KL, and the line search."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.stats
import torch
from torch.distributions import kl_divergence

from htspg.distributions import family_names, make_family
from htspg.policies import MLPLocation, Policy
from htspg.trust_region import (
    QUADRATURE_RANGE,
    backtracking_line_search,
    conjugate_gradient,
    fisher_constants,
    fisher_vector_product,
    kl_range,
    mean_kl,
    quadrature_kl,
    trust_region_step,
)

EULER = float(np.euler_gamma)


def test_conjugate_gradient_solves_an_spd_system() -> None:
    """On an 8×8 SPD system, 8 iterations solve it exactly; fewer give a smaller residual."""
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(8, 8)))
    a = torch.from_numpy(q @ np.diag(np.linspace(1.0, 10.0, 8)) @ q.T)
    b = torch.from_numpy(rng.normal(size=8))
    x = conjugate_gradient(lambda v: a @ v, b, iterations=8)
    np.testing.assert_allclose(x.numpy(), np.linalg.solve(a.numpy(), b.numpy()), atol=1e-9)
    residuals = [
        float(torch.linalg.norm(a @ conjugate_gradient(lambda v: a @ v, b, k) - b))
        for k in (1, 3, 5)
    ]
    assert residuals[0] > residuals[1] > residuals[2]


def test_conjugate_gradient_stops_at_zero_residual() -> None:
    """A zero right-hand side gives the zero solution without dividing by zero."""
    x = conjugate_gradient(lambda v: 2.0 * v, torch.zeros(3, dtype=torch.float64))
    assert torch.equal(x, torch.zeros(3, dtype=torch.float64))


def _gen_gaussian_constants(beta: float) -> tuple[float, float, float]:
    c_loc = beta**2 * math.gamma(2.0 - 1.0 / beta) / math.gamma(1.0 / beta)
    return c_loc, 0.0, beta


KNOWN_FISHER = {
    "gaussian": ({}, (1.0, 0.0, 2.0)),
    "cauchy": ({}, (0.5, 0.0, 0.5)),
    "laplace": ({}, (1.0, 0.0, 1.0)),
    "logistic": ({}, (1.0 / 3.0, 0.0, (math.pi**2 + 3.0) / 9.0)),
    "student-t": ({"nu": 2.0}, (3.0 / 5.0, 0.0, 4.0 / 5.0)),
    "gumbel": ({}, (1.0, EULER - 1.0, math.pi**2 / 6.0 + (1.0 - EULER) ** 2)),
    "gen-gaussian": ({"shape": 1.5}, _gen_gaussian_constants(1.5)),
}


def test_every_family_has_known_fisher_constants() -> None:
    """The table below covers every registered family."""
    assert set(KNOWN_FISHER) == set(family_names())


@pytest.mark.parametrize("name", sorted(KNOWN_FISHER))
def test_fisher_constants_match_closed_forms(name: str) -> None:
    """The quadrature Fisher constants in (location, log scale) equal the closed forms."""
    params, expected = KNOWN_FISHER[name]
    got = fisher_constants(make_family(name, **params))
    np.testing.assert_allclose(got, expected, rtol=2e-5, atol=1e-9)


def test_student_t_fisher_follows_nu() -> None:
    """Student-t: c_μ = (ν+1)/(ν+3), c_σ = 2ν/(ν+3)."""
    for nu in (1.0, 5.0):
        got = fisher_constants(make_family("student-t", nu=nu))
        np.testing.assert_allclose(got, ((nu + 1) / (nu + 3), 0.0, 2 * nu / (nu + 3)), atol=1e-8)


def _policy(family: str, obs_dim: int = 3, act_dim: int = 2, **params: float) -> Policy:
    location = MLPLocation(obs_dim, act_dim, (8,))
    return Policy(make_family(family, **params), location, 0.7, learn_scale=True)


def _perturbed_theta(policy: Policy, seed: int) -> np.ndarray:
    """Initial parameters with a larger output layer, so that μ depends on the state."""
    rng = np.random.default_rng(seed)
    theta = policy.initial_params(rng)
    return theta + 0.3 * rng.normal(size=theta.shape)


@pytest.mark.parametrize("name", ["gaussian", "cauchy", "gumbel"])
def test_fisher_vector_product_is_the_hessian_of_the_kl(name: str) -> None:
    """For families with a smooth closed-form KL, F v equals the Hessian of the mean KL at θ
    times v (Laplace's KL has |Δμ|, whose autograd Hessian at Δμ = 0 is not its limit)."""
    policy = _policy(name)
    theta = torch.from_numpy(_perturbed_theta(policy, 1))
    obs = torch.from_numpy(np.random.default_rng(2).normal(size=(50, 3)))
    hessian = torch.autograd.functional.hessian(lambda th: mean_kl(policy, theta, th, obs), theta)
    fvp = fisher_vector_product(policy, theta, obs, damping=0.0)
    v = torch.from_numpy(np.random.default_rng(3).normal(size=theta.shape))
    np.testing.assert_allclose(fvp(v).numpy(), (hessian @ v).numpy(), rtol=1e-5, atol=1e-8)
    damped = fisher_vector_product(policy, theta, obs, damping=0.1)
    np.testing.assert_allclose((damped(v) - fvp(v)).numpy(), (0.1 * v).numpy(), atol=1e-12)


def _scipy_kl(family: str, params: dict, loc: float, scale: float) -> float:
    fam = make_family(family, **params)
    p, q = fam.scipy(), fam.scipy(loc, scale)
    value, _ = scipy.integrate.quad(
        lambda x: p.pdf(x) * (p.logpdf(x) - q.logpdf(x)), -np.inf, np.inf, limit=500
    )
    return value


@pytest.mark.parametrize(
    ("name", "params", "rtol"),
    [
        ("gaussian", {}, 1e-7),
        ("cauchy", {}, 1e-3),
        ("gumbel", {}, 1e-4),
        ("logistic", {}, 1e-7),  # kl_nodes: 1e-7 relative
        ("student-t", {"nu": 2.0}, 1e-7),
        ("student-t", {"nu": 5.0}, 1e-7),
        ("gen-gaussian", {"shape": 1.5}, 3e-3),
    ],
)
def test_quadrature_kl_is_accurate(name: str, params: dict, rtol: float) -> None:
    """The sinh-trapezoid KL matches torch's closed form or scipy's adaptive quadrature for
    KL sizes from 1e-3 to 0.2."""
    family = make_family(name, **params)
    one = torch.ones(1, dtype=torch.float64)
    p = family.distribution(0.0 * one, one)
    for loc, scale in [(0.3, 1.0), (0.0, 1.2), (0.1, 1.1), (0.05, 0.98), (0.5, 1.5)]:
        q = family.distribution(loc * one, scale * one)
        try:
            expected = float(kl_divergence(p, q))
        except NotImplementedError:
            expected = _scipy_kl(name, params, loc, scale)
        assert float(quadrature_kl(family, p, q)[0]) == pytest.approx(expected, rel=rtol)


def _scipy_student_t_kl(nu: float, loc: float, scale: float) -> float:
    """KL(t_ν ‖ t_ν(loc, scale)) by scipy's adaptive quadrature on each half-line (the
    integrand of ν = 0.5 decays only as |x|^-1.5 log |x|)."""
    p, q = scipy.stats.t(nu), scipy.stats.t(nu, loc, scale)
    halves = [
        scipy.integrate.quad(
            lambda x: p.pdf(x) * (p.logpdf(x) - q.logpdf(x)), a, b, limit=1000, epsrel=1e-12
        )[0]
        for a, b in ((-np.inf, 0.0), (0.0, np.inf))
    ]
    return sum(halves)


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")
@pytest.mark.parametrize("nu", [0.5, 1.0, 2.0, 5.0])
def test_student_t_kl_covers_heavy_tails(nu: float) -> None:
    """The Student-t KL rule is widened where its tails are heavy (ν ≤ 1: the rule on
    |t| ≤ 12 was 4.5% off at ν = 0.5 and 2·10⁻⁴ at ν = 1) and matches scipy to 1e-7."""
    family = make_family("student-t", nu=nu)
    one = torch.ones(1, dtype=torch.float64)
    p = family.distribution(0.0 * one, one)
    for loc, scale in [(0.3, 1.0), (0.0, 1.2), (0.1, 1.1), (0.05, 0.98), (0.5, 1.5)]:
        q = family.distribution(loc * one, scale * one)
        expected = _scipy_student_t_kl(nu, loc, scale)
        assert float(quadrature_kl(family, p, q)[0]) == pytest.approx(expected, rel=1e-7)


def test_kl_range_widens_only_heavy_tails() -> None:
    """The families whose tails sinh 12 already covers keep the |t| ≤ 12 rule (so their KLs
    are unchanged); the Student-t widens as ν falls."""
    for name, params in [("student-t", {"nu": 2.0}), ("logistic", {}), ("gumbel", {})]:
        assert kl_range(make_family(name, **params)) == QUADRATURE_RANGE
    widths = [kl_range(make_family("student-t", nu=nu)) for nu in (1.5, 1.0, 0.5)]
    assert QUADRATURE_RANGE < widths[0] < widths[1] < widths[2]


def test_mean_kl_chunks_agree_and_vanish_at_theta() -> None:
    """The chunked quadrature KL is zero at θ itself and positive elsewhere."""
    policy = _policy("logistic")
    theta = torch.from_numpy(_perturbed_theta(policy, 4))
    obs = torch.from_numpy(np.random.default_rng(5).normal(size=(3000, 3)))
    assert abs(float(mean_kl(policy, theta, theta, obs))) < 1e-12
    other = theta + 0.01
    whole = float(mean_kl(policy, theta, other, obs))
    parts = [float(mean_kl(policy, theta, other, obs[i : i + 1000])) for i in range(0, 3000, 1000)]
    assert whole > 0
    assert whole == pytest.approx(np.mean(parts), rel=1e-10)


def test_line_search_backtracks_to_the_kl_bound() -> None:
    """With KL = ‖θ‖² the full step (KL 4 max) is halved once, to exactly the bound."""
    g = torch.tensor([1.0, 0.0], dtype=torch.float64)
    full = torch.tensor([0.5, 0.0], dtype=torch.float64)
    result = backtracking_line_search(
        lambda th: float(g @ th),
        lambda th: float(th @ th),
        torch.zeros(2, dtype=torch.float64),
        full,
        expected_improvement=float(g @ full),
        max_kl=0.0625,
    )
    assert result.fraction == 0.5
    assert result.kl == 0.0625
    np.testing.assert_array_equal(result.theta.numpy(), [0.25, 0.0])


def test_line_search_rejects_steps_that_do_not_improve() -> None:
    """A surrogate that only gets worse along the step leaves θ unchanged."""
    theta = torch.tensor([0.5], dtype=torch.float64)
    result = backtracking_line_search(
        lambda th: -float(th @ th),
        lambda th: 0.0,
        theta,
        torch.tensor([1.0], dtype=torch.float64),
        expected_improvement=1.0,
        max_kl=0.01,
    )
    assert result.fraction == 0.0
    assert torch.equal(result.theta, theta)


def test_line_search_requires_enough_improvement() -> None:
    """The gain must exceed accept_ratio × the linear prediction."""
    result = backtracking_line_search(
        lambda th: 0.05 * float(th[0]),
        lambda th: 0.0,
        torch.zeros(1, dtype=torch.float64),
        torch.ones(1, dtype=torch.float64),
        expected_improvement=1.0,
        max_kl=1.0,
        accept_ratio=0.1,
    )
    assert result.fraction == 0.0


def _step_inputs(policy: Policy, seed: int, n: int = 400) -> tuple:
    rng = np.random.default_rng(seed)
    theta = _perturbed_theta(policy, seed)
    obs = rng.normal(size=(n, 3))
    rows = np.zeros(n, dtype=np.int64)
    with torch.no_grad():
        dist = policy.distribution(torch.from_numpy(theta)[None], torch.from_numpy(obs), rows)
        action = dist.sample().numpy()
    advantage = action[:, 0] - action[:, 1] + 0.1 * rng.normal(size=n)
    return theta, obs, action, (advantage - advantage.mean()) / advantage.std()


@pytest.mark.parametrize(
    ("name", "params"),
    [("gaussian", {}), ("cauchy", {}), ("logistic", {}), ("gen-gaussian", {"shape": 1.5})],
)
@pytest.mark.parametrize("max_kl", [1e-3, 1e-2])
def test_trust_region_step_respects_the_kl_bound(name: str, params: dict, max_kl: float) -> None:
    """A TRPO step improves the surrogate and its exact mean KL stays within max_kl."""
    policy = _policy(name, **params)
    theta, obs, action, advantage = _step_inputs(policy, 7)
    step = trust_region_step(policy, theta, obs, action, advantage, max_kl)
    assert step.fraction > 0
    kl = float(
        mean_kl(
            policy, torch.from_numpy(theta), torch.from_numpy(step.theta), torch.from_numpy(obs)
        )
    )
    assert kl == pytest.approx(step.kl, rel=1e-9)
    assert 0 < kl <= max_kl
    # the quadratic model puts the full step at the boundary: the accepted KL is near it
    assert kl > 0.1 * max_kl
    assert step.step_norm == pytest.approx(np.linalg.norm(step.theta - theta))


def test_trust_region_step_without_signal_does_not_move() -> None:
    """All-zero advantages (a sparse reward that paid nothing) leave θ unchanged."""
    policy = _policy("cauchy")
    theta, obs, action, advantage = _step_inputs(policy, 8)
    step = trust_region_step(policy, theta, obs, action, np.zeros_like(advantage), 0.01)
    np.testing.assert_array_equal(step.theta, theta)
    assert step.fraction == 0.0 and step.gradient_norm == 0.0


def test_old_log_prob_sets_the_importance_ratio() -> None:
    """Passing π_θ's own log-probabilities as ``old_log_prob`` gives the default step."""
    policy = _policy("gaussian")
    theta, obs, action, advantage = _step_inputs(policy, 9)
    rows = np.zeros(len(obs), dtype=np.int64)
    with torch.no_grad():
        own = policy.log_prob(
            torch.from_numpy(theta)[None], torch.from_numpy(obs), torch.from_numpy(action), rows
        ).numpy()
    default = trust_region_step(policy, theta, obs, action, advantage, 0.01)
    explicit = trust_region_step(policy, theta, obs, action, advantage, 0.01, old_log_prob=own)
    np.testing.assert_allclose(default.theta, explicit.theta, rtol=0, atol=1e-12)
    shifted = trust_region_step(policy, theta, obs, action, advantage, 0.01, old_log_prob=own + 0.5)
    # a constant shift rescales the surrogate's gradient only: the same natural direction
    np.testing.assert_allclose(shifted.theta, default.theta, rtol=0, atol=1e-9)
