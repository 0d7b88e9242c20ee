"""The JAX forms of the policy families against scipy: log-densities, samplers, ν's gradient."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.special
import scipy.stats

from htspg.distributions import Family, family_names, make_family
from htspg.errors import HtspgError
from htspg.jax_families import jax_family, jax_family_names, shape_param

#: every registered family with its default shape, plus non-default shapes of the shaped ones
CASES: list[tuple[str, dict[str, float]]] = [(name, {}) for name in family_names()] + [
    ("student-t", {"nu": 0.5}),
    ("student-t", {"nu": 5.0}),
    ("gen-gaussian", {"shape": 0.8}),
]
CASE_IDS = [name + "".join(f"-{k}={v}" for k, v in p.items()) for name, p in CASES]


def test_every_registered_family_has_a_jax_form() -> None:
    """The JAX table covers the registry, in its order."""
    assert jax_family_names() == family_names()


def test_a_family_without_a_jax_form_is_refused_by_name() -> None:
    """A family registered without a JAX form: one line naming it and those that have one."""
    stranger = Family("stranger", make_family("gaussian").distribution, np.zeros, "norm")
    with pytest.raises(HtspgError, match=r"'stranger' has no JAX form.*gaussian, cauchy"):
        jax_family(stranger)


@pytest.mark.parametrize(("name", "params"), CASES, ids=CASE_IDS)
def test_log_prob_is_scipys_logpdf(name: str, params: dict[str, float]) -> None:
    """log p(x) at location 0.5 and scale 2 equals scipy's logpdf in float32, from the mode to 30
    scales out on both sides (gumbel's left tail only to -3 scales: beyond, exp(-z) overflows
    float32, where scipy's density has long underflowed too)."""
    family = make_family(name, **params)
    z = np.concatenate([-np.geomspace(30.0, 1e-3, 25), [0.0], np.geomspace(1e-3, 30.0, 25)])
    if name == "gumbel":
        z = z[z > -3.0]
    x = 0.5 + 2.0 * z
    ours = jax_family(family).log_prob(jnp.asarray(x, jnp.float32), 0.5, 2.0, shape_param(family))
    expected = family.scipy(0.5, 2.0).logpdf(x)
    assert ours.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(ours), expected, rtol=2e-6, atol=2e-5)


@pytest.mark.parametrize(("name", "params"), CASES, ids=CASE_IDS)
def test_standard_samples_pass_a_ks_test_against_scipy(name: str, params: dict[str, float]) -> None:
    """20 000 standard draws pass a KS test against scipy's standard form."""
    family = make_family(name, **params)
    draws = jax_family(family).sample(jax.random.PRNGKey(0), (20_000,), shape_param(family))
    assert draws.shape == (20_000,) and bool(jnp.isfinite(draws).all())
    assert scipy.stats.kstest(np.asarray(draws, np.float64), family.scipy().cdf).pvalue > 1e-3


def _student_t_mean_abs(nu: float) -> float:
    """E|ε| of the standard Student-t, 2 √ν Γ((ν+1)/2) / (√π (ν-1) Γ(ν/2)) for ν > 1."""
    log_ratio = scipy.special.gammaln((nu + 1) / 2) - scipy.special.gammaln(nu / 2)
    return 2 * math.sqrt(nu) * math.exp(log_ratio) / (math.sqrt(math.pi) * (nu - 1))


def test_student_t_samples_are_differentiable_in_nu() -> None:
    """jax.random.t reaches ν through its Gamma draw: the pathwise derivative of the sample mean
    of |ε| estimates dE|ε|/dν, the derivative of the closed form (-0.155 at ν = 3)."""
    student = jax_family(make_family("student-t"))
    key = jax.random.PRNGKey(1)

    def mean_abs(nu: jax.Array) -> jax.Array:
        return jnp.mean(jnp.abs(student.sample(key, (100_000,), nu)))

    value, pathwise = jax.value_and_grad(mean_abs)(jnp.float32(3.0))
    delta = 1e-3
    exact = (_student_t_mean_abs(3.0 + delta) - _student_t_mean_abs(3.0 - delta)) / (2 * delta)
    assert float(value) == pytest.approx(_student_t_mean_abs(3.0), rel=2e-2)
    assert float(pathwise) == pytest.approx(exact, rel=0.1)
