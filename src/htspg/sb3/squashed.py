"""An htspg family squashed by ``tanh`` (SAC's action distribution) and the checks and settings
of its keywords.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from stable_baselines3.common.distributions import (
    TanhBijector,
    sum_independent_dims,
)
from torch import Tensor, nn
from torch.distributions import Distribution as TorchDistribution
from torch.distributions import StudentT
from torch.nn.functional import softplus

from htspg.colored_noise import check_color
from htspg.distributions import Family, make_family
from htspg.errors import HtspgError
from htspg.sb3.distribution import HeavyTailedDistribution

#: the standard noise ε of a SAC sample is clipped to ±NOISE_BOUND: only a Student-t with
#: ν < 1 ever draws that far (tanh saturates beyond |u| ≈ 9), and beyond it the family's
#: log-density would overflow float32
NOISE_BOUND = 1e15
#: the range of a learnable Student-t ν (``learn_nu=True``), clamped as SB3 clamps the
#: log-scale: below ν = 1 the reparameterized gradient through torch's Gamma sampler is too
#: often NaN in float32 (at ν = 0.5, in 3 of 20 batches of 5·10⁵ samples), and above ν = 100
#: the Student-t is a Gaussian for SAC's purposes
NU_MIN, NU_MAX = 1.0, 100.0


class SquashedHeavyTailedDistribution(HeavyTailedDistribution):
    """An htspg family squashed by ``tanh``: SB3's ``SquashedDiagGaussianDistribution`` for any
    family.

    An action is ``a = tanh(u)`` with ``u = μ + σ ε`` and ``ε`` from the family's standard form,
    reparameterized (gradients reach ``μ`` and ``σ`` through ``u``; with a learnable Student-t
    ``ν``, torch's ``StudentT.rsample`` also reaches ``ν`` through its Gamma sampler). The
    log-probability is the change of variables

        ``log π(a) = Σ_d [log p(u_d) - log(1 - tanh(u_d)² + ε_sq)]``

    with ``ε_sq = epsilon`` (SB3's ``1e-6`` by default, computed exactly as SB3 does, from
    ``a``), or with the exact ``log(1 - tanh(u)²) = 2 (log 2 - |u| - softplus(-2|u|))`` when
    ``epsilon=0``. Neither is ever NaN or infinite for a finite ``u``.

    Args:
        action_dim: the number of action dimensions.
        family: the policy family (:func:`htspg.distributions.make_family`).
        epsilon: ``ε_sq`` above; ``0`` for the exact correction.
    """

    def __init__(self, action_dim: int, family: Family, epsilon: float = 1e-6) -> None:
        super().__init__(action_dim, family)
        check_squash_epsilon(epsilon, family)
        self.epsilon = float(epsilon)
        self.pre_tanh: Tensor | None = None
        self.nu: Tensor | None = None

    def proba_distribution_net(  # type: ignore[override]
        self, latent_dim: int, log_std_init: float = 0.0
    ) -> tuple[nn.Module, nn.Module]:
        """SAC's heads: linear maps ``latent -> μ`` and ``latent -> log σ`` (state-dependent).

        :class:`HeavyTailedActor` does not call this: SB3's ``Actor`` builds the same two heads.
        """
        return nn.Linear(latent_dim, self.action_dim), nn.Linear(latent_dim, self.action_dim)

    def proba_distribution(  # type: ignore[override]
        self, mean_actions: Tensor, log_std: Tensor, nu: Tensor | None = None
    ) -> SquashedHeavyTailedDistribution:
        """Set ``μ = mean_actions``, ``σ = exp(log_std)`` (both ``[batch, action_dim]``), and
        for a learnable Student-t its ``ν`` (``[action_dim]``)."""
        self.location = mean_actions
        self.scale = mean_actions.new_ones(mean_actions.shape) * log_std.exp()
        self.nu = nu
        self.distribution = self._family(mean_actions, self.scale)
        return self

    def _family(self, loc: Tensor, scale: Tensor) -> TorchDistribution:
        if self.nu is None:
            return self.family.distribution(loc, scale)
        return StudentT(self.nu, loc, scale)

    def log_prob(self, actions: Tensor, pre_tanh: Tensor | None = None) -> Tensor:
        """``log π(actions)`` summed over dimensions; ``pre_tanh`` is ``u`` if known (else
        ``atanh`` of the actions, clipped inside ``(-1, 1)`` as SB3 does)."""
        if pre_tanh is None:
            pre_tanh = TanhBijector.inverse(actions)
        log_prob = sum_independent_dims(self.distribution.log_prob(pre_tanh))
        log_prob -= torch.sum(self.log_det_jacobian(pre_tanh, actions), dim=1)
        return log_prob

    def log_det_jacobian(self, pre_tanh: Tensor, actions: Tensor) -> Tensor:
        """``log(1 - tanh(u)² + ε_sq)`` per dimension (exact and stable at ``ε_sq = 0``)."""
        if self.epsilon > 0:
            return torch.log(1 - actions**2 + self.epsilon)  # SB3's own expression
        u = pre_tanh.abs()
        return 2.0 * (math.log(2.0) - u - softplus(-2.0 * u))

    def entropy(self) -> None:  # type: ignore[override]
        """``None``: SAC estimates the entropy by ``-log π`` of its reparameterized samples."""
        return None

    def sample(self) -> Tensor:
        """A reparameterized ``tanh(μ + σ ε)``; ``u = μ + σ ε`` is kept in ``pre_tanh`` (``ε``
        from the noise source while one is set)."""
        if self.noise_source is not None:
            noise = self.noise_source(self.location)
        else:
            zeros = torch.zeros_like(self.location)
            standard = self._family(zeros, torch.ones_like(self.location))
            noise = standard.rsample() if standard.has_rsample else standard.sample()
        noise = noise.clamp(-NOISE_BOUND, NOISE_BOUND)
        # the order of torch's Normal.rsample, so that the gaussian family is SB3's bit for bit
        self.pre_tanh = self.location + noise * self.scale
        return torch.tanh(self.pre_tanh)

    def mode(self) -> Tensor:
        """``tanh(μ)``, SB3's deterministic action."""
        self.pre_tanh = self.location
        return torch.tanh(self.location)

    def actions_from_params(  # type: ignore[override]
        self,
        mean_actions: Tensor,
        log_std: Tensor,
        deterministic: bool = False,
        nu: Tensor | None = None,
    ) -> Tensor:
        """Squashed actions of the distribution with these parameters."""
        self.proba_distribution(mean_actions, log_std, nu)
        return self.get_actions(deterministic=deterministic)

    def log_prob_from_params(  # type: ignore[override]
        self, mean_actions: Tensor, log_std: Tensor, nu: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        """A reparameterized squashed action and its log-probability (from its ``u``)."""
        actions = self.actions_from_params(mean_actions, log_std, nu=nu)
        return actions, self.log_prob(actions, self.pre_tanh)


def family_from_kwargs(
    family: str, family_kwargs: dict[str, float] | None, learn_nu: bool, owner: str
) -> Family:
    """The family of a squashed policy's keywords, checked (``learn_nu`` needs a Student-t
    whose ν starts inside ``[NU_MIN, NU_MAX]``); errors name ``owner``."""
    resolved = make_family(family, **{k: float(v) for k, v in (family_kwargs or {}).items()})
    if learn_nu:
        if resolved.name != "student-t":
            raise HtspgError(f"{owner}: learn_nu=True needs family='student-t', not {family!r}")
        nu = resolved.params["nu"]
        if not NU_MIN <= nu <= NU_MAX:
            raise HtspgError(
                f"{owner}: a learnable nu starts inside [{NU_MIN:g}, {NU_MAX:g}], not nu={nu:g}"
            )
    return resolved


def check_squash_epsilon(epsilon: float, family: Family, learn_nu: bool = False) -> None:
    """Refuse a negative ``ε_sq``, and ``ε_sq = 0`` for a family without a mean (Cauchy,
    Student-t with ν ≤ 1, or a learnable ν, which may reach :data:`NU_MIN` = 1): the squashed
    entropy ``H(u) + E[log(1 − tanh(u)²)]`` is −∞ there, as ``log(1 − tanh²u) ≈ 2 log 2 − 2|u|``
    and ``E|u| = ∞``, so SAC's sampled estimate ``−log π`` grows without bound with the batch
    (and the automatic temperature chases it); ``ε_sq > 0`` bounds the term by ``log ε_sq``."""
    if not epsilon >= 0:
        raise HtspgError(f"squash_epsilon={epsilon} must be >= 0")
    if epsilon > 0:
        return
    if learn_nu or not math.isfinite(float(family.scipy().mean())):
        shape = ", ".join(f"{k}={v:g}" for k, v in family.params.items())
        which = (
            "a learnable Student-t nu (down to 1)"
            if learn_nu
            else f"the {family.name} family" + (f" ({shape})" if shape else "")
        )
        raise HtspgError(
            f"squash_epsilon=0 with {which}: the squashed entropy is -inf for a family "
            "without a mean, so SAC's entropy estimate drifts with the batch size; use "
            "squash_epsilon > 0 (SB3's 1e-6, the default)"
        )


def squashed_family_settings(
    family: Family, learn_nu: bool, squash_epsilon: float, colour: dict[str, Any]
) -> dict[str, Any]:
    """The keywords that rebuild a squashed family's actor or policy (saved with a model);
    ``colour`` holds ``noise_color``, ``noise_seq_len`` and ``noise_seed``."""
    return {
        "family": family.name,
        "family_kwargs": dict(family.params),
        "learn_nu": learn_nu,
        "squash_epsilon": squash_epsilon,
        **colour,
    }


def check_colour_and_nu(noise_color: float, learn_nu: bool, owner: str) -> None:
    """Refuse a learned ν with coloured noise (the learned ν needs the white sampler)."""
    if learn_nu and check_color(noise_color, f"{owner}: noise_color") > 0:
        raise HtspgError(
            f"{owner}: learn_nu=True draws white noise (its ν is learned through the sampler); "
            "use noise_color=0, or a fixed nu with coloured noise"
        )


#: the refusal of gSDE, formatted with the policy's name
