"""The policy families of :mod:`htspg.distributions` in JAX: standard samplers and log-densities.

Each registered family is a location–scale distribution ``a = μ + σ ε``; here its standard form
``ε`` is drawn with :mod:`jax.random` and its log-density is :mod:`jax.scipy.stats`'s, so the
families need nothing beyond JAX itself. Every sampler is reparameterized: the location and scale
enter as ``μ + σ ε``, and the Student-t's ``ν`` reaches its samples through
:func:`jax.random.t`, whose Gamma draw has an implicit-reparameterization gradient, which is what
a learnable ``ν`` needs.

A family registered in :mod:`htspg.distributions` without an entry here is refused by
:func:`jax_family` with an error naming the families that have one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import jax.scipy.stats as jstats

from htspg.distributions import Family
from htspg.errors import HtspgError

#: ``(key, shape, shape_param) -> ε``; ``shape_param`` is ν or β (an array for a learnable ν)
JaxSampler = Callable[[jax.Array, tuple[int, ...], jax.Array | float], jax.Array]
#: ``(z, shape_param) -> log f(z)`` of the standard form, elementwise
JaxLogDensity = Callable[[jax.Array, jax.Array | float], jax.Array]


@dataclass(frozen=True)
class JaxFamily:
    """A family's standard form in JAX.

    Attributes:
        name: the family's registered name.
        sample: draws the standard noise ``ε``.
        log_density: ``log f(z)`` of the standard form.
        shape_param: the name of the family's shape parameter (``"nu"``, ``"shape"``), if any.
    """

    name: str
    sample: JaxSampler
    log_density: JaxLogDensity
    shape_param: str | None = None

    def log_prob(
        self, value: jax.Array, loc: jax.Array, scale: jax.Array, param: jax.Array | float
    ) -> jax.Array:
        """``log p(value)`` of the location–scale family, ``log f((value - μ)/σ) - log σ``."""
        return self.log_density((value - loc) / scale, param) - jnp.log(scale)


def _gaussian_log_density(z: jax.Array) -> jax.Array:
    # TFP's Normal.log_prob, term for term, so the gaussian family matches SBX's own SAC
    return -0.5 * jnp.square(z) - 0.5 * jnp.log(2.0 * jnp.pi)


def _logistic_log_density(z: jax.Array) -> jax.Array:
    # -z - 2 softplus(-z), finite far in both tails (jax's own logpdf overflows there)
    return -z - 2.0 * jax.nn.softplus(-z)


def _fixed(
    name: str,
    sample: Callable[[jax.Array, tuple[int, ...]], jax.Array],
    log_density: Callable[[jax.Array], jax.Array],
) -> JaxFamily:
    """A family without a shape parameter: its sampler and log-density ignore the third
    argument that :data:`JaxSampler` and :data:`JaxLogDensity` pass."""
    return JaxFamily(name, lambda key, shape, _: sample(key, shape), lambda z, _: log_density(z))


# in htspg.distributions' registration order, which jax_family_names() keeps
_JAX_FAMILIES: dict[str, JaxFamily] = {
    family.name: family
    for family in [
        _fixed("gaussian", jax.random.normal, _gaussian_log_density),
        _fixed("cauchy", jax.random.cauchy, jstats.cauchy.logpdf),
        _fixed("laplace", jax.random.laplace, jstats.laplace.logpdf),
        JaxFamily(
            "student-t",
            lambda key, shape, nu: jax.random.t(key, nu, shape),
            lambda z, nu: jstats.t.logpdf(z, nu),
            "nu",
        ),
        _fixed("logistic", jax.random.logistic, _logistic_log_density),
        JaxFamily(
            "gen-gaussian",
            lambda key, shape, beta: jax.random.generalized_normal(key, beta, shape),
            lambda z, beta: jstats.gennorm.logpdf(z, beta),
            "shape",
        ),
        _fixed("gumbel", jax.random.gumbel, jstats.gumbel_r.logpdf),
    ]
}


def jax_family_names() -> list[str]:
    """The family names that have a JAX form."""
    return list(_JAX_FAMILIES)


def jax_family(family: Family) -> JaxFamily:
    """The JAX form of ``family`` (any :func:`htspg.distributions.make_family` result).

    Raises:
        HtspgError: the family has no JAX form, naming those that do.
    """
    if family.name not in _JAX_FAMILIES:
        raise HtspgError(
            f"policy family {family.name!r} has no JAX form for SBX; the families with one: "
            + ", ".join(_JAX_FAMILIES)
        )
    return _JAX_FAMILIES[family.name]


def shape_param(family: Family) -> float:
    """The family's fixed shape parameter (ν or β) as a float, 0.0 for families without one."""
    name = jax_family(family).shape_param
    return float(family.params[name]) if name is not None else 0.0
