"""SB3's ``Distribution`` over an htspg family: the action distribution of the PPO and A2C
policy.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from stable_baselines3.common.distributions import (
    DiagGaussianDistribution,
    Distribution,
    sum_independent_dims,
)
from torch import Tensor, nn
from torch.distributions import Distribution as TorchDistribution

from htspg.distributions import Family
from htspg.sb3.colour import NoiseSource


class HeavyTailedDistribution(Distribution):
    """SB3's :class:`~stable_baselines3.common.distributions.Distribution` over an htspg family.

    Action dimensions are independent copies of the family with per-dimension location and
    scale; log-probabilities and entropies are summed over them.

    Args:
        action_dim: the number of action dimensions.
        family: the policy family (:func:`htspg.distributions.make_family`).
    """

    distribution: TorchDistribution

    def __init__(self, action_dim: int, family: Family) -> None:
        super().__init__()
        self.action_dim = action_dim
        self.family = family
        #: where :meth:`sample` takes its standard noise ``ε`` while a policy acts with
        #: coloured noise (:meth:`drawing_from`); ``None``: the family's own i.i.d. draws
        self.noise_source: NoiseSource | None = None

    @contextmanager
    def drawing_from(self, source: NoiseSource | None) -> Iterator[None]:
        """Inside the block, :meth:`sample` takes ``ε = source(location)`` (``[batch,
        action_dim]``, the family's standard marginal) instead of drawing it i.i.d."""
        previous, self.noise_source = self.noise_source, source
        try:
            yield
        finally:
            self.noise_source = previous

    def proba_distribution_net(
        self, latent_dim: int, log_std_init: float = 0.0
    ) -> tuple[nn.Module, nn.Parameter]:
        """The location head ``latent -> μ`` and the state-independent log-scale parameter.

        The same parameterization as SB3's diagonal Gaussian (a linear head and a log-scale
        vector filled with ``log_std_init``), so it is built by that class.
        """
        return DiagGaussianDistribution(self.action_dim).proba_distribution_net(
            latent_dim=latent_dim, log_std_init=log_std_init
        )

    def proba_distribution(self, mean_actions: Tensor, log_std: Tensor) -> HeavyTailedDistribution:
        """Set the location ``mean_actions`` ``[batch, action_dim]`` and scale ``exp(log_std)``."""
        self.location = mean_actions
        self.scale = mean_actions.new_ones(mean_actions.shape) * log_std.exp()
        self.distribution = self.family.distribution(mean_actions, self.scale)
        return self

    def log_prob(self, actions: Tensor) -> Tensor:
        """The log-density of ``actions`` ``[batch, action_dim]``, summed over dimensions."""
        return sum_independent_dims(self.distribution.log_prob(actions))

    def entropy(self) -> Tensor | None:
        """The closed-form entropy summed over dimensions, or ``None`` where there is none.

        With ``None``, SB3's PPO and A2C use ``-mean(log_prob)`` of the rollout's actions.
        """
        if not self.family.closed_form_entropy:
            return None
        return sum_independent_dims(self.distribution.entropy())

    def sample(self) -> Tensor:
        """An unclipped action ``μ + σ ε`` (reparameterized where the family allows it; ``ε``
        from the noise source while one is set)."""
        if self.noise_source is not None:
            return self.location + self.noise_source(self.location) * self.scale
        if self.distribution.has_rsample:
            return self.distribution.rsample()
        return self.distribution.sample()

    def mode(self) -> Tensor:
        """The location ``μ``, the mode of every registered family."""
        return self.location

    def actions_from_params(
        self, mean_actions: Tensor, log_std: Tensor, deterministic: bool = False
    ) -> Tensor:
        """Actions of the distribution with location ``mean_actions`` and ``exp(log_std)``."""
        self.proba_distribution(mean_actions, log_std)
        return self.get_actions(deterministic=deterministic)

    def log_prob_from_params(self, mean_actions: Tensor, log_std: Tensor) -> tuple[Tensor, Tensor]:
        """A sampled action and its log-probability, given the distribution's parameters."""
        actions = self.actions_from_params(mean_actions, log_std)
        return actions, self.log_prob(actions)
