"""Heavy-tailed action distributions for Stable-Baselines3's PPO and A2C (extra ``htspg[sb3]``).

``PPO(HeavyTailedPolicy, env, policy_kwargs={"family": "cauchy"})`` trains SB3's own
actor-critic with an action distribution from any registered htspg family
(:func:`htspg.distributions.family_names`): the actor's network outputs the location ``μ(s)``
and a learnable, state-independent log-scale vector (``log_std_init``, as in SB3's Gaussian
policy) gives the scale, so an action is ``a = μ(s) + σ ε`` with ``ε`` from the family's
standard form.

How it behaves inside SB3:

- **Clipping.** Actions are unclipped samples. SB3 clips them to the ``Box`` only when stepping
  the env (and in ``predict``); the rollout buffer keeps the unclipped sample, so the score
  ``∇ log π(a | s)`` is taken at the unclipped action, as in htspg's own algorithms.
- **Deterministic actions** (``predict(obs, deterministic=True)``) are the location ``μ(s)``,
  which is the mode of every registered family (clipped to the ``Box`` by ``predict``).
- **Entropy.** Where the family has a closed-form entropy (``Family.closed_form_entropy``; all
  registered families do) the entropy bonus uses it, summed over action dimensions. For a
  family without one, :meth:`HeavyTailedDistribution.entropy` returns ``None`` and SB3's PPO and
  A2C fall back to the estimate ``-mean(log_prob)`` over the minibatch's stored actions. That
  estimate's value is unbiased at the rollout policy, but its expected gradient there is zero
  (the score has zero mean), so unlike a closed form it does not push the scale up; it only
  acts once the policy has moved away from the one that sampled the actions.
- **Shape parameters** (``nu`` of ``student-t``, ``beta`` of ``gen-gaussian``) pass through
  ``policy_kwargs={"family": "student-t", "family_kwargs": {"nu": 3.0}}``; both are stored
  with the model, so ``save``/``load`` restore the same family.
"""

from __future__ import annotations

from typing import Any

from gymnasium import spaces
from torch import Tensor, nn
from torch.distributions import Distribution as TorchDistribution

from htspg.distributions import Family, make_family
from htspg.errors import HtspgError


class MissingExtraError(HtspgError, ImportError):
    """An optional dependency is not installed (both an :class:`ImportError` and a user error)."""


try:
    from stable_baselines3.common.distributions import (
        DiagGaussianDistribution,
        Distribution,
        sum_independent_dims,
    )
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.preprocessing import get_action_dim
    from stable_baselines3.common.type_aliases import Schedule
except ImportError as exc:
    raise MissingExtraError(
        "htspg.sb3 needs Stable-Baselines3, which is not installed: "
        'install htspg[sb3] (pip install "htspg[sb3]")',
        name="stable_baselines3",
    ) from exc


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
        scale = mean_actions.new_ones(mean_actions.shape) * log_std.exp()
        self.distribution = self.family.distribution(mean_actions, scale)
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
        """An unclipped action ``μ + σ ε`` (reparameterized where the family allows it)."""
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


class HeavyTailedPolicy(ActorCriticPolicy):
    """SB3's actor-critic policy with an htspg family as its action distribution.

    Use it as ``PPO(HeavyTailedPolicy, env, policy_kwargs={"family": "cauchy"})`` (or with
    ``A2C``). Every other keyword is :class:`~stable_baselines3.common.policies.ActorCriticPolicy`'s
    (``net_arch``, ``activation_fn``, ``log_std_init``, ``ortho_init``, ...), except gSDE
    (``use_sde``), which is specific to the Gaussian.

    Args:
        observation_space: the observation space.
        action_space: a :class:`gymnasium.spaces.Box`.
        lr_schedule: the learning-rate schedule (given by the algorithm).
        family: a registered family name (:func:`htspg.distributions.family_names`).
        family_kwargs: the family's shape parameters, e.g. ``{"nu": 2.0}`` for ``student-t``.
        **kwargs: passed to ``ActorCriticPolicy``.
    """

    action_dist: HeavyTailedDistribution  # type: ignore[assignment]

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        *args: Any,
        family: str = "cauchy",
        family_kwargs: dict[str, float] | None = None,
        **kwargs: Any,
    ) -> None:
        if not isinstance(action_space, spaces.Box):
            raise HtspgError(
                f"HeavyTailedPolicy needs a continuous (Box) action space, got {action_space}"
            )
        if kwargs.get("use_sde"):
            raise HtspgError("HeavyTailedPolicy does not support gSDE (use_sde=True)")
        # Set before ActorCriticPolicy.__init__, which calls _build.
        self.family = make_family(family, **{k: float(v) for k, v in (family_kwargs or {}).items()})
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)

    def _build(self, lr_schedule: Schedule) -> None:
        # SB3's _build makes the networks for the Box space's DiagGaussianDistribution: a linear
        # location head and a log-scale vector at log_std_init, which is exactly
        # HeavyTailedDistribution's parameterization; the family then replaces the Gaussian.
        super()._build(lr_schedule)
        self.action_dist = HeavyTailedDistribution(get_action_dim(self.action_space), self.family)

    def _get_action_dist_from_latent(self, latent_pi: Tensor) -> HeavyTailedDistribution:
        return self.action_dist.proba_distribution(self.action_net(latent_pi), self.log_std)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(family=self.family.name, family_kwargs=dict(self.family.params))
        return data


__all__ = ["HeavyTailedDistribution", "HeavyTailedPolicy", "MissingExtraError"]
