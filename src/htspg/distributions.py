"""The policy families of docs/design.md §2, registered by name in one place.

A family is a location–scale distribution: an action is ``a = μ + σ ε`` with ``ε`` drawn from
the family's standard form. Rollouts draw ``ε`` with numpy (all the noise of an iteration in
one call, shared by coupled trajectories); scores and entropies come from the family's
``torch.distributions`` object. Where torch lacks a family (logistic, generalized Gaussian), a
small :class:`~torch.distributions.Distribution` subclass here fills in.

Add a family by decorating a factory with :func:`register_family`; nothing else needs to change.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch.distributions import Cauchy, Distribution, Gumbel, Laplace, Normal, StudentT, constraints

from htspg.errors import HtspgError, choice_error
from htspg.params import Param, callable_params


class Logistic(Distribution):
    """The logistic distribution, density ``e^{-z} / (σ (1 + e^{-z})²)`` with ``z = (x - μ)/σ``."""

    arg_constraints = {"loc": constraints.real, "scale": constraints.positive}
    support = constraints.real
    has_rsample = True

    def __init__(self, loc: torch.Tensor, scale: torch.Tensor, validate_args: bool | None = None):
        self.loc, self.scale = torch.broadcast_tensors(torch.as_tensor(loc), torch.as_tensor(scale))
        super().__init__(self.loc.shape, validate_args=validate_args)

    def rsample(self, sample_shape: torch.Size = torch.Size()) -> torch.Tensor:  # noqa: B008
        """Inverse-CDF sample: ``μ + σ log(u / (1 - u))``."""
        shape = self._extended_shape(sample_shape)
        u = torch.rand(shape, dtype=self.loc.dtype, device=self.loc.device)
        u = u.clamp(torch.finfo(u.dtype).tiny, 1 - torch.finfo(u.dtype).eps)
        return self.loc + self.scale * (torch.log(u) - torch.log1p(-u))

    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        """Log-density, written with softplus so it stays finite far in the tails."""
        z = (value - self.loc) / self.scale
        return -z - 2.0 * torch.nn.functional.softplus(-z) - torch.log(self.scale)

    def cdf(self, value: torch.Tensor) -> torch.Tensor:
        """Cumulative distribution function."""
        return torch.sigmoid((value - self.loc) / self.scale)

    def entropy(self) -> torch.Tensor:
        """Differential entropy ``log σ + 2``."""
        return torch.log(self.scale) + 2.0

    @property
    def mean(self) -> torch.Tensor:
        """The mean equals the location."""
        return self.loc

    @property
    def variance(self) -> torch.Tensor:
        """``σ² π² / 3``."""
        return self.scale**2 * math.pi**2 / 3.0


class GeneralizedGaussian(Distribution):
    """Generalized Gaussian (scipy's ``gennorm``): density ∝ ``exp(-|z|^β)``.

    ``β = 2`` is a Gaussian with standard deviation ``σ/√2``, ``β = 1`` a Laplace; ``β < 2`` has
    heavier tails than the Gaussian (all its moments stay finite).
    """

    arg_constraints = {
        "loc": constraints.real,
        "scale": constraints.positive,
        "beta": constraints.positive,
    }
    support = constraints.real
    has_rsample = False

    def __init__(
        self,
        loc: torch.Tensor,
        scale: torch.Tensor,
        beta: float | torch.Tensor,
        validate_args: bool | None = None,
    ):
        self.loc, self.scale, self.beta = torch.broadcast_tensors(
            torch.as_tensor(loc),
            torch.as_tensor(scale),
            torch.as_tensor(beta, dtype=torch.as_tensor(loc).dtype),
        )
        super().__init__(self.loc.shape, validate_args=validate_args)

    def _log_normalizer(self) -> torch.Tensor:
        return (
            torch.log(self.beta)
            - math.log(2.0)
            - torch.log(self.scale)
            - torch.lgamma(1.0 / self.beta)
        )

    def sample(self, sample_shape: torch.Size = torch.Size()) -> torch.Tensor:  # noqa: B008
        """``|z|^β ~ Gamma(1/β, 1)`` with a random sign."""
        shape = self._extended_shape(sample_shape)
        with torch.no_grad():
            gamma = torch.distributions.Gamma(1.0 / self.beta, torch.ones_like(self.beta)).sample(
                sample_shape
            )
            sign = torch.where(torch.rand(shape, dtype=self.loc.dtype) < 0.5, -1.0, 1.0)
            return self.loc + self.scale * sign * gamma.pow(1.0 / self.beta)

    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        """Log-density ``log(β / (2σ Γ(1/β))) - |z|^β``."""
        z = (value - self.loc) / self.scale
        return self._log_normalizer() - z.abs().pow(self.beta)

    def entropy(self) -> torch.Tensor:
        """Differential entropy ``1/β - log(β / (2σ Γ(1/β)))``."""
        return 1.0 / self.beta - self._log_normalizer()

    @property
    def mean(self) -> torch.Tensor:
        """The mean equals the location."""
        return self.loc


StandardSampler = Callable[[np.random.Generator, tuple[int, ...]], NDArray[np.float64]]
TorchFactory = Callable[[torch.Tensor, torch.Tensor], Distribution]


@dataclass(frozen=True)
class Family:
    """A location–scale policy family.

    Attributes:
        name: the CLI name.
        distribution: ``(loc, scale) -> torch Distribution``; scores and entropies come from it.
        standard_noise: ``(rng, shape) -> ε`` for the standard form (loc 0, scale 1).
        scipy_name: the matching ``scipy.stats`` distribution, for tests and reference.
        scipy_args: shape parameters of the scipy distribution.
        params: the family's shape parameters (ν, β), for run folders.
        heavy_tailed: whether its tails are heavier than any exponential.
        closed_form_entropy: whether ``distribution(...).entropy()`` is available.
        dlogf: ``z -> (log f)'(z)``, the derivative of the standard form's log-density, in
            numpy; with it the score of a linear-location policy needs no autograd pass
            (:mod:`htspg.estimators`), and tests check it against ``distribution``'s. None:
            scores come from autograd only.
    """

    name: str
    distribution: TorchFactory
    standard_noise: StandardSampler
    scipy_name: str
    scipy_args: tuple[float, ...] = ()
    params: dict[str, float] = field(default_factory=dict)
    heavy_tailed: bool = False
    closed_form_entropy: bool = True
    dlogf: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None

    def scipy(self, loc: float = 0.0, scale: float = 1.0) -> Any:
        """The frozen ``scipy.stats`` reference distribution."""
        import scipy.stats

        return getattr(scipy.stats, self.scipy_name)(*self.scipy_args, loc=loc, scale=scale)


FamilyFactory = Callable[..., Family]
_FAMILIES: dict[str, FamilyFactory] = {}


def register_family(name: str) -> Callable[[FamilyFactory], FamilyFactory]:
    """Register a factory ``(**params) -> Family`` under ``name``.

    The factory's keyword parameters, with their defaults, are the family's shape parameters;
    each is documented in an ``Args:`` section of the factory's docstring, which becomes the
    help of its ``htspg train`` flag (:func:`family_params`).
    """

    def decorate(factory: FamilyFactory) -> FamilyFactory:
        _FAMILIES[name] = factory
        return factory

    return decorate


def family_names() -> list[str]:
    """The registered family names, in registration order."""
    return list(_FAMILIES)


def family_params(name: str) -> list[Param]:
    """The shape parameters of family ``name``: names, types, defaults and docs."""
    if name not in _FAMILIES:
        raise choice_error("policy family", name, family_names())
    return callable_params(_FAMILIES[name])


def make_family(name: str, **params: float) -> Family:
    """The family ``name`` with shape parameters ``params`` (e.g. ``nu`` or ``shape``)."""
    if name not in _FAMILIES:
        raise choice_error("policy family", name, family_names())
    try:
        return _FAMILIES[name](**params)
    except TypeError as exc:
        raise HtspgError(f"policy family {name!r} does not take parameters {params}") from exc


def _register_fixed(
    name: str,
    distribution: TorchFactory,
    standard_noise: StandardSampler,
    scipy_name: str,
    dlogf: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    heavy_tailed: bool = False,
) -> None:
    """Register a family without shape parameters: its factory takes no arguments."""

    def factory() -> Family:
        return Family(
            name, distribution, standard_noise, scipy_name, heavy_tailed=heavy_tailed, dlogf=dlogf
        )

    register_family(name)(factory)


# Registration order is the order of `htspg list`, the --policy choices and the JAX table.
_register_fixed(
    "gaussian", Normal, lambda rng, shape: rng.standard_normal(shape), "norm", lambda z: -z
)
_register_fixed(
    "cauchy",
    Cauchy,
    lambda rng, shape: rng.standard_cauchy(shape),
    "cauchy",
    lambda z: -2.0 * z / (1.0 + z * z),
    heavy_tailed=True,
)
_register_fixed(
    "laplace",
    Laplace,
    lambda rng, shape: rng.laplace(0.0, 1.0, shape),
    "laplace",
    lambda z: -np.sign(z),
)


@register_family("student-t")
def _student_t(nu: float = 2.0) -> Family:
    """Student's t.

    Args:
        nu: Student-t degrees of freedom ν > 0 (ν = 1 is the Cauchy; smaller is heavier)
    """
    if not nu > 0:
        raise HtspgError(f"student-t degrees of freedom nu={nu} must be > 0")
    return Family(
        "student-t",
        lambda loc, scale: StudentT(nu, loc, scale),
        lambda rng, shape: rng.standard_t(nu, shape),
        "t",
        (nu,),
        {"nu": nu},
        heavy_tailed=True,
        dlogf=lambda z: -(nu + 1.0) * z / (nu + z * z),
    )


_register_fixed(
    "logistic",
    Logistic,
    lambda rng, shape: rng.logistic(0.0, 1.0, shape),
    "logistic",
    lambda z: -np.tanh(0.5 * z),
)


@register_family("gen-gaussian")
def _gen_gaussian(shape: float = 1.5) -> Family:
    """The generalized Gaussian, density ∝ exp(−|z|^β).

    Args:
        shape: generalized-Gaussian shape β > 0 (2: Gaussian, 1: Laplace; β < 2 is heavier
            than Gaussian)
    """
    if not shape > 0:
        raise HtspgError(f"gen-gaussian shape={shape} must be > 0")
    beta = shape

    def noise(rng: np.random.Generator, shape: tuple[int, ...]) -> NDArray[np.float64]:
        magnitude = rng.gamma(1.0 / beta, 1.0, shape) ** (1.0 / beta)
        return np.where(rng.random(shape) < 0.5, -magnitude, magnitude)

    return Family(
        "gen-gaussian",
        lambda loc, scale: GeneralizedGaussian(loc, scale, beta),
        noise,
        "gennorm",
        (beta,),
        {"shape": beta},
        dlogf=lambda z: -beta * np.abs(z) ** (beta - 1.0) * np.sign(z),
    )


_register_fixed(
    "gumbel",
    Gumbel,
    lambda rng, shape: rng.gumbel(0.0, 1.0, shape),
    "gumbel_r",
    lambda z: np.exp(-z) - 1.0,
)
