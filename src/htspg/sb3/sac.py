"""SB3's SAC policy and actor with a tanh-squashed htspg family."""

from __future__ import annotations

import math
from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import (
    BaseFeaturesExtractor,
)
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.sac.policies import Actor, SACPolicy
from torch import Tensor, nn

from htspg.colored_noise import DEFAULT_SEQ_LEN, check_color
from htspg.errors import HtspgError
from htspg.sb3.checks import GSDE_MESSAGE, check_spaces
from htspg.sb3.colour import (
    ColoredExploration,
    ColouredPredict,
    check_seq_len,
    coloured_exploration,
    default_noise_seed,
)
from htspg.sb3.squashed import (
    NU_MAX,
    NU_MIN,
    SquashedHeavyTailedDistribution,
    check_colour_and_nu,
    check_squash_epsilon,
    family_from_kwargs,
    squashed_family_settings,
)


class HeavyTailedActor(Actor):
    """SB3's SAC :class:`~stable_baselines3.sac.policies.Actor` with a tanh-squashed htspg
    family (:class:`SquashedHeavyTailedDistribution`) in place of the squashed Gaussian.

    SB3 builds the networks (the latent MLP, the ``mu`` and state-dependent ``log_std`` heads,
    the log-scale clamp to ``[-20, 2]``); this class swaps the distribution and, with
    ``learn_nu=True``, adds a state-independent Student-t ``log ν`` per action dimension
    (``ν`` clamped to ``[NU_MIN, NU_MAX]``), trained by the actor's optimizer.

    Args:
        family: a registered family name.
        family_kwargs: its shape parameters (the initial ``ν`` with ``learn_nu``).
        learn_nu: learn the Student-t degrees of freedom.
        squash_epsilon: ``ε_sq`` of :class:`SquashedHeavyTailedDistribution`.
        noise_color: the colour β ≥ 0 of the noise of the actions it takes (0: white).
        noise_seq_len: the length of one block of the coloured process.
        noise_seed: the coloured process's seed (needed when ``noise_color`` > 0).
        **kwargs: SB3's ``Actor`` arguments (``use_sde=True`` is refused).
    """

    action_dist: SquashedHeavyTailedDistribution  # type: ignore[assignment]
    colour: ColoredExploration | None

    def __init__(
        self,
        *args: Any,
        family: str = "cauchy",
        family_kwargs: dict[str, float] | None = None,
        learn_nu: bool = False,
        squash_epsilon: float = 1e-6,
        noise_color: float = 0.0,
        noise_seq_len: int = DEFAULT_SEQ_LEN,
        noise_seed: int | None = None,
        **kwargs: Any,
    ) -> None:
        if kwargs.get("use_sde"):
            raise HtspgError(GSDE_MESSAGE.format("HeavyTailedActor"))
        resolved = family_from_kwargs(family, family_kwargs, learn_nu, "HeavyTailedActor")
        check_squash_epsilon(squash_epsilon, resolved, learn_nu)
        check_colour_and_nu(noise_color, learn_nu, "HeavyTailedActor")
        super().__init__(*args, **kwargs)
        self.family = resolved
        self.learn_nu = bool(learn_nu)
        action_dim = get_action_dim(self.action_space)
        self.action_dist = SquashedHeavyTailedDistribution(action_dim, resolved, squash_epsilon)
        if self.learn_nu:
            self.log_nu = nn.Parameter(torch.full((action_dim,), math.log(resolved.params["nu"])))
        seq_len = check_seq_len(noise_seq_len, "HeavyTailedActor")
        self.colour = coloured_exploration(
            noise_color, resolved, action_dim, seq_len, noise_seed, "HeavyTailedActor"
        )
        self.colour_settings = {
            "noise_color": check_color(noise_color),
            "noise_seq_len": seq_len,
            "noise_seed": None if self.colour is None else self.colour.seed,
        }

    @property
    def nu(self) -> Tensor | None:
        """The learned Student-t ``ν`` per action dimension (``None`` unless ``learn_nu``)."""
        if not self.learn_nu:
            return None
        return self.log_nu.clamp(math.log(NU_MIN), math.log(NU_MAX)).exp()

    def get_action_dist_params(self, obs: PyTorchObs) -> tuple[Tensor, Tensor, dict[str, Tensor]]:
        """SB3's ``(μ, clamped log σ, {})``, plus ``{"nu": ν}`` with a learnable ``ν``."""
        mean_actions, log_std, kwargs = super().get_action_dist_params(obs)
        if self.learn_nu:
            kwargs = {**kwargs, "nu": self.nu}
        return mean_actions, log_std, kwargs

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> Tensor:
        """SB3's acting step ``tanh(μ + σ ε)``, ``ε`` coloured when ``noise_color`` > 0.

        Training (``action_log_prob``, the actor and critic losses) keeps drawing i.i.d.
        ``ε`` from the marginal: the coloured process serves only the actions taken in an
        environment.
        """
        source = None if deterministic or self.colour is None else self.colour.noise
        with self.action_dist.drawing_from(source):
            return super().forward(obs, deterministic)

    def restart_noise(self, env_indices: Any = None) -> None:
        """New coloured sequences for ``env_indices`` (all if ``None``); white noise: nothing."""
        if self.colour is not None:
            self.colour.restart(env_indices)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            squashed_family_settings(
                self.family, self.learn_nu, self.action_dist.epsilon, self.colour_settings
            )
        )
        return data


class HeavyTailedSACPolicy(ColouredPredict, SACPolicy):
    """SB3's SAC policy (actor and twin critics) with a tanh-squashed htspg family as the actor's
    action distribution.

    Use it as ``SAC(HeavyTailedSACPolicy, env, policy_kwargs={"family": "student-t"})``. Every
    other keyword is :class:`~stable_baselines3.sac.policies.SACPolicy`'s (``net_arch``,
    ``activation_fn``, ``n_critics``, ``share_features_extractor``, ``features_extractor_class``,
    ...), except gSDE (``use_sde``), which is specific to the Gaussian.

    Args:
        observation_space: the observation space (a ``Dict`` needs
            ``features_extractor_class=CombinedExtractor``).
        action_space: a :class:`gymnasium.spaces.Box` (SB3 rescales ``[-1, 1]`` to its bounds).
        lr_schedule: the learning-rate schedule (given by the algorithm).
        family: a registered family name (:func:`htspg.distributions.family_names`).
        family_kwargs: the family's shape parameters, e.g. ``{"nu": 3.0}`` for ``student-t``.
        learn_nu: learn the Student-t ``ν`` (starting at ``family_kwargs["nu"]``, default 2).
        squash_epsilon: the ``ε`` in SB3's squashing correction ``log(1 - a² + ε)``; ``0`` for
            the exact correction.
        noise_color: the exploration noise's colour β ≥ 0: 0 white (i.i.d.), 1 pink, 2 red.
            Above 0, each environment's ``ε`` follows its own Gaussian 1/f^β sequence mapped to
            the family's marginal (:class:`ColoredExploration`; train with
            ``callback=ColoredNoiseCallback()`` so that episodes restart it).
        noise_seq_len: the length of one block of the coloured process (the task's episode
            length).
        noise_seed: the coloured process's seed (default: the algorithm's ``seed``).
        **kwargs: passed to ``SACPolicy``.
    """

    actor: HeavyTailedActor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        *,
        learn_nu: bool = False,
        squash_epsilon: float = 1e-6,
        family: str = "cauchy",
        family_kwargs: dict[str, float] | None = None,
        noise_color: float = 0.0,
        noise_seq_len: int = DEFAULT_SEQ_LEN,
        noise_seed: int | None = None,
        **kwargs: Any,
    ) -> None:
        check_spaces("HeavyTailedSACPolicy", observation_space, action_space, kwargs)
        # Set before SACPolicy.__init__, which calls _build and so make_actor.
        self.family = family_from_kwargs(family, family_kwargs, learn_nu, "HeavyTailedSACPolicy")
        check_squash_epsilon(squash_epsilon, self.family, learn_nu)
        self.learn_nu = bool(learn_nu)
        self.squash_epsilon = float(squash_epsilon)
        color = check_color(noise_color, "HeavyTailedSACPolicy: noise_color")
        check_colour_and_nu(color, learn_nu, "HeavyTailedSACPolicy")
        self.colour_settings = {
            "noise_color": color,
            "noise_seq_len": check_seq_len(noise_seq_len, "HeavyTailedSACPolicy"),
            "noise_seed": default_noise_seed(color, noise_seed),
        }
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _settings(self) -> dict[str, Any]:
        return squashed_family_settings(
            self.family, self.learn_nu, self.squash_epsilon, self.colour_settings
        )

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> Actor:
        """SB3's actor construction, with :class:`HeavyTailedActor` as the class."""
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return HeavyTailedActor(**actor_kwargs, **self._settings()).to(self.device)

    def exploration(self) -> ColoredExploration | None:
        """The actor's coloured noise, ``None`` for white noise."""
        return self.actor.colour

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(self._settings())
        return data
