"""SB3's actor-critic policy (PPO, A2C) with an htspg family as its action distribution."""

from __future__ import annotations

from typing import Any

from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import Tensor

from htspg.colored_noise import DEFAULT_SEQ_LEN, check_color
from htspg.distributions import make_family
from htspg.sb3.checks import check_spaces
from htspg.sb3.colour import (
    ColoredExploration,
    ColouredPredict,
    check_seq_len,
    coloured_exploration,
    default_noise_seed,
)
from htspg.sb3.distribution import HeavyTailedDistribution


class HeavyTailedPolicy(ColouredPredict, ActorCriticPolicy):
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
        noise_color: the exploration noise's colour β ≥ 0: 0 white (i.i.d., the family's
            own draws), 1 pink, 2 red. Above 0, each environment's ``ε`` follows its own
            Gaussian 1/f^β sequence mapped to the family's marginal (:class:`ColoredExploration`;
            train with ``callback=ColoredNoiseCallback()`` so that episodes restart it).
        noise_seq_len: the length of one block of the coloured process (the task's episode
            length).
        noise_seed: the coloured process's seed (default: the algorithm's ``seed``).
        **kwargs: passed to ``ActorCriticPolicy``.
    """

    action_dist: HeavyTailedDistribution  # type: ignore[assignment]
    colour: ColoredExploration | None

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        *args: Any,
        family: str = "cauchy",
        family_kwargs: dict[str, float] | None = None,
        noise_color: float = 0.0,
        noise_seq_len: int = DEFAULT_SEQ_LEN,
        noise_seed: int | None = None,
        **kwargs: Any,
    ) -> None:
        check_spaces("HeavyTailedPolicy", observation_space, action_space, kwargs)
        # Set before ActorCriticPolicy.__init__, which calls _build.
        self.family = make_family(family, **{k: float(v) for k, v in (family_kwargs or {}).items()})
        self.noise_color = check_color(noise_color, "HeavyTailedPolicy: noise_color")
        self.noise_seq_len = check_seq_len(noise_seq_len, "HeavyTailedPolicy")
        self.noise_seed = default_noise_seed(self.noise_color, noise_seed)
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)

    def _build(self, lr_schedule: Schedule) -> None:
        # SB3's _build makes the networks for the Box space's DiagGaussianDistribution: a linear
        # location head and a log-scale vector at log_std_init, which is exactly
        # HeavyTailedDistribution's parameterization; the family then replaces the Gaussian.
        super()._build(lr_schedule)
        action_dim = get_action_dim(self.action_space)
        self.action_dist = HeavyTailedDistribution(action_dim, self.family)
        self.colour = coloured_exploration(
            self.noise_color,
            self.family,
            action_dim,
            self.noise_seq_len,
            self.noise_seed,
            "HeavyTailedPolicy",
        )

    def _get_action_dist_from_latent(self, latent_pi: Tensor) -> HeavyTailedDistribution:
        return self.action_dist.proba_distribution(self.action_net(latent_pi), self.log_std)

    def _acting(self, deterministic: bool) -> Any:
        # the coloured noise serves the actions taken in an environment (rollouts, predict);
        # the log-probabilities and entropies of training are the marginal's, unchanged
        source = None if deterministic or self.colour is None else self.colour.noise
        return self.action_dist.drawing_from(source)

    def forward(self, obs: Tensor, deterministic: bool = False) -> tuple[Tensor, Tensor, Tensor]:
        """SB3's rollout step (action, value, log-probability), the action's noise coloured
        when ``noise_color`` > 0; the log-probability is the marginal density at the action."""
        with self._acting(deterministic):
            return super().forward(obs, deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> Tensor:
        with self._acting(deterministic):
            return super()._predict(observation, deterministic)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            family=self.family.name,
            family_kwargs=dict(self.family.params),
            noise_color=self.noise_color,
            noise_seq_len=self.noise_seq_len,
            noise_seed=self.noise_seed,
        )
        return data


#: SB3's preprocessing takes these observation spaces (a Dict holds them, one level deep)
_SB3_OBSERVATION_SPACES = (spaces.Box, spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary)
