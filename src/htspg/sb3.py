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
- **Shape parameters** (``nu`` of ``student-t``, ``shape`` (β) of ``gen-gaussian``) pass through
  ``policy_kwargs={"family": "student-t", "family_kwargs": {"nu": 3.0}}``; both are stored
  with the model, so ``save``/``load`` restore the same family.

``SAC(HeavyTailedSACPolicy, env, policy_kwargs={"family": "student-t"})`` does the same for
SB3's SAC: :class:`HeavyTailedSACPolicy` is SB3's ``SACPolicy`` whose actor
(:class:`HeavyTailedActor`, SB3's SAC ``Actor``) draws ``a = tanh(μ(s) + σ(s) ε)`` with ``ε``
from the family's standard form (:class:`SquashedHeavyTailedDistribution`). As in SB3's SAC, the
log-scale is a state-dependent head clamped to ``[LOG_STD_MIN, LOG_STD_MAX] = [-20, 2]``,
``deterministic=True`` gives ``tanh(μ(s))``, samples are reparameterized (so the actor loss
reaches ``μ`` and ``σ`` through the action), and the entropy for the automatic temperature is
the sampled ``-log π(a | s)``, so no closed form is needed. The log-probability includes the
tanh change of variables, ``log π(a) = log p(u) - Σ log(1 - tanh(u)²)``, with SB3's
``+ ε`` inside the logarithm by default (``squash_epsilon=1e-6``): it bounds the correction by
``log(1/ε)`` ≈ 13.8 nats a dimension when ``tanh`` saturates, which heavy tails do often
(a Cauchy at σ = 1 puts 7% of its samples beyond ``|u| = 9``, where ``tanh(u)`` is ``±1`` in
float32). ``squash_epsilon=0`` gives the exact correction in the overflow-free form
``2 (log 2 - |u| - softplus(-2 |u|))``, finite for every finite ``u``; it is refused for a
family without a mean (Cauchy, Student-t with ν ≤ 1, a learnable ν), whose squashed entropy is
−∞ (:func:`check_squash_epsilon`).
With the ``gaussian`` family the policy is SB3's ``MlpPolicy`` exactly: same networks, same
random draws, same losses.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from torch import Tensor, nn
from torch.distributions import Distribution as TorchDistribution
from torch.distributions import StudentT
from torch.nn.functional import softplus

from htspg.colored_noise import DEFAULT_SEQ_LEN, ColoredNoise, check_color, gaussian_copula
from htspg.distributions import Family, make_family
from htspg.errors import HtspgError


class MissingExtraError(HtspgError, ImportError):
    """An optional dependency is not installed (both an :class:`ImportError` and a user error)."""


try:
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.distributions import (
        DiagGaussianDistribution,
        Distribution,
        TanhBijector,
        sum_independent_dims,
    )
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.preprocessing import get_action_dim
    from stable_baselines3.common.torch_layers import (
        BaseFeaturesExtractor,
        CombinedExtractor,
        FlattenExtractor,
        NatureCNN,
    )
    from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
    from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN, Actor, SACPolicy
except ImportError as exc:
    raise MissingExtraError(
        "htspg.sb3 needs Stable-Baselines3, which is not installed: "
        'install htspg[sb3] (pip install "htspg[sb3]")',
        name="stable_baselines3",
    ) from exc


#: ``location [batch, action_dim] -> ε`` of the same shape, dtype and device
NoiseSource = Callable[[Tensor], Tensor]


class ColoredExploration(nn.Module):
    """The coloured exploration noise of a policy: :class:`htspg.colored_noise.ColoredNoise`
    through the family's Gaussian copula, one sequence per environment.

    The process is made at the first action with as many sequences as the batch has rows (the
    number of environments); a batch of another size starts a new process of that size. Its
    state is the module's extra state, so it travels in the policy's ``state_dict`` and SB3's
    ``save``/``load`` continue the same sequences.

    Args:
        beta: the exponent β > 0 of the power spectrum.
        family: the policy family; each step's ``ε`` has its standard distribution.
        action_dim: the action dimensions.
        seq_len: the length of one block of the process (the task's episode length).
        seed: the root of every process this module makes.
    """

    def __init__(
        self, beta: float, family: Family, action_dim: int, seq_len: int, seed: int
    ) -> None:
        super().__init__()
        self.beta, self.action_dim, self.seq_len, self.seed = beta, action_dim, seq_len, seed
        self.marginal = family.scipy()
        self.process: ColoredNoise | None = None
        self.generation = 0  # processes made so far: each is seeded (seed, generation)

    def _new_process(self, n_envs: int, seed: int | np.random.SeedSequence) -> ColoredNoise:
        return ColoredNoise(self.beta, n_envs, self.action_dim, self.seq_len, seed)

    def noise(self, location: Tensor) -> Tensor:
        """The next ``ε`` of every environment's sequence, shaped and typed as ``location``."""
        n_envs = location.shape[0]
        if self.process is None or self.process.n_envs != n_envs:
            seed = np.random.SeedSequence(self.seed, spawn_key=(self.generation,))
            self.process = self._new_process(n_envs, seed)
            self.generation += 1
        eps = gaussian_copula(self.process.sample(), self.marginal)
        return torch.as_tensor(eps, dtype=location.dtype, device=location.device)

    def restart(self, env_indices: Any = None) -> None:
        """New sequences for the environments ``env_indices`` (all if ``None``), e.g. those
        that just started an episode."""
        if self.process is not None:
            self.process.reset(env_indices)

    def restart_where(self, episode_start: Any) -> None:
        """New sequences where the boolean mask ``episode_start`` (one entry per environment)
        is true; a mask of another length than the process is left to :meth:`noise`, which
        starts a process of the new size."""
        mask = np.asarray(episode_start, dtype=bool).ravel()
        if self.process is not None and len(mask) == self.process.n_envs:
            self.process.reset(np.flatnonzero(mask))

    @contextmanager
    def fresh(self, n_envs: int, seed: int) -> Iterator[None]:
        """Inside the block, act from a new process of ``n_envs`` sequences seeded by
        ``seed``; afterwards the previous process continues as if nothing had happened."""
        saved = (self.process, self.generation)
        self.process = self._new_process(n_envs, seed)
        try:
            yield
        finally:
            self.process, self.generation = saved

    def get_extra_state(self) -> dict[str, Any]:
        """The process's state (``None`` before the first action) and how many were made."""
        return {
            "generation": self.generation,
            "process": None if self.process is None else self.process.state(),
        }

    def set_extra_state(self, state: dict[str, Any]) -> None:
        """Continue the process saved by :meth:`get_extra_state`."""
        self.generation = int(state["generation"])
        saved = state["process"]
        self.process = None if saved is None else ColoredNoise.from_state(saved)


def coloured_exploration(
    noise_color: float,
    family: Family,
    action_dim: int,
    noise_seq_len: int,
    noise_seed: int | None,
    owner: str,
) -> ColoredExploration | None:
    """The coloured noise of a policy, or ``None`` for white noise (β = 0: the family's own
    i.i.d. draws, untouched)."""
    beta = check_color(noise_color, f"{owner}: noise_color")
    if beta == 0:
        return None
    seed = int(torch.initial_seed()) if noise_seed is None else int(noise_seed)
    return ColoredExploration(beta, family, action_dim, noise_seq_len, seed)


def default_noise_seed(noise_color: float, noise_seed: int | None) -> int | None:
    """``noise_seed``, or for coloured noise without one the seed of torch's default generator
    (which SB3 sets to the algorithm's ``seed`` before it builds the policy; reading it draws
    nothing, so the networks are initialized as without colour)."""
    if noise_seed is None and check_color(noise_color) > 0:
        return int(torch.initial_seed())
    return None if noise_seed is None else int(noise_seed)


def check_seq_len(noise_seq_len: int, owner: str) -> int:
    """``noise_seq_len`` as an int, or an HtspgError naming ``owner`` unless it is >= 2."""
    if isinstance(noise_seq_len, bool) or not (
        isinstance(noise_seq_len, int | np.integer) and noise_seq_len >= 2
    ):
        raise HtspgError(
            f"{owner}: noise_seq_len={noise_seq_len!r} must be an integer >= 2 (the task's "
            "episode length)"
        )
    return int(noise_seq_len)


class ColoredNoiseCallback(BaseCallback):
    """Restarts the coloured noise of an environment when it starts an episode.

    ``model.learn(n, callback=ColoredNoiseCallback())`` with a policy whose ``noise_color``
    is above 0: after every step of the vectorized environment, the environments whose
    episode ended (SB3's ``dones``, which auto-resets them) get new sequences, so each episode
    starts its own; at the start of a fresh ``learn`` (which resets every environment) all
    sequences restart. With white noise it does nothing.
    """

    def _policy(self) -> Any:
        policy = self.model.policy
        if not hasattr(policy, "restart_noise"):
            raise HtspgError(
                f"ColoredNoiseCallback restarts the noise of htspg's HeavyTailedPolicy and "
                f"HeavyTailedSACPolicy, not of {type(policy).__name__}: leave the callback out"
            )
        return policy

    def _on_training_start(self) -> None:
        if self.model._num_timesteps_at_start == 0:  # learn() has just reset every env
            self._policy().restart_noise()

    def _on_step(self) -> bool:
        self._policy().restart_noise(np.flatnonzero(self.locals["dones"]))
        return True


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

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[Any, Any]:
        """SB3's ``predict``; with coloured noise, the environments flagged in
        ``episode_start`` (as SB3's ``evaluate_policy`` passes it) start new sequences."""
        if self.colour is not None and episode_start is not None and not deterministic:
            self.colour.restart_where(episode_start)
        return super().predict(observation, state, episode_start, deterministic)

    def restart_noise(self, env_indices: Any = None) -> None:
        """New coloured sequences for ``env_indices`` (all if ``None``); white noise: nothing."""
        if self.colour is not None:
            self.colour.restart(env_indices)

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


def check_spaces(
    owner: str, observation_space: spaces.Space, action_space: spaces.Space, kwargs: dict
) -> None:
    """What both heavy-tailed policies refuse, each with its fix: a non-Box action space,
    gSDE, and an observation space the features extractor cannot take."""
    if not isinstance(action_space, spaces.Box):
        raise HtspgError(f"{owner} needs a continuous (Box) action space, got {action_space}")
    if kwargs.get("use_sde"):
        raise HtspgError(GSDE_MESSAGE.format(owner))
    check_observation_space(
        owner, observation_space, kwargs.get("features_extractor_class", FlattenExtractor)
    )


def check_observation_space(
    policy: str, observation_space: spaces.Space, extractor: type[BaseFeaturesExtractor]
) -> None:
    """Refuse an observation space the policy's features extractor cannot take.

    SB3's ``FlattenExtractor`` and ``NatureCNN`` (the default extractors of ``MlpPolicy`` and
    ``CnnPolicy``) take one tensor, so a :class:`~gymnasium.spaces.Dict` space needs a
    dict-aware extractor such as SB3's ``CombinedExtractor`` (what its ``MultiInputPolicy``
    uses), and ``CombinedExtractor`` needs a ``Dict``. Spaces SB3 cannot preprocess at all
    (``Tuple``, ``Sequence``, ``Graph``, ``Text``) are refused whatever the extractor.

    Raises:
        HtspgError: naming the space and the fix.
    """
    if isinstance(observation_space, spaces.Dict):
        if isinstance(extractor, type) and issubclass(extractor, FlattenExtractor | NatureCNN):
            raise HtspgError(
                f"{policy} got a Dict observation space {observation_space}, which SB3's "
                f"{extractor.__name__} (the default features extractor) cannot take: pass "
                'policy_kwargs={"features_extractor_class": CombinedExtractor} (from '
                "stable_baselines3.common.torch_layers; SB3's MultiInputPolicy uses it), or "
                "flatten the observations with gymnasium.wrappers.FlattenObservation"
            )
        return
    if not isinstance(observation_space, _SB3_OBSERVATION_SPACES):
        raise HtspgError(
            f"{policy} got the observation space {observation_space}, which Stable-Baselines3 "
            "cannot preprocess (it takes Box, Discrete, MultiDiscrete, MultiBinary, or a Dict "
            "of these with features_extractor_class=CombinedExtractor): flatten the "
            "observations with gymnasium.wrappers.FlattenObservation"
        )
    if isinstance(extractor, type) and issubclass(extractor, CombinedExtractor):
        raise HtspgError(
            f"{policy} got features_extractor_class=CombinedExtractor, which needs a Dict "
            f"observation space, not {observation_space}: leave features_extractor_class at "
            "its default (FlattenExtractor)"
        )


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
GSDE_MESSAGE = (
    "{} does not support gSDE (use_sde=True): gSDE's exploration noise is Gaussian by "
    "construction; leave use_sde at False"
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


class HeavyTailedSACPolicy(SACPolicy):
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

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[Any, Any]:
        """SB3's ``predict``; with coloured noise, the environments flagged in
        ``episode_start`` (as SB3's ``evaluate_policy`` passes it) start new sequences."""
        colour = self.actor.colour
        if colour is not None and episode_start is not None and not deterministic:
            colour.restart_where(episode_start)
        return super().predict(observation, state, episode_start, deterministic)

    def restart_noise(self, env_indices: Any = None) -> None:
        """New coloured sequences for ``env_indices`` (all if ``None``); white noise: nothing."""
        self.actor.restart_noise(env_indices)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(self._settings())
        return data


__all__ = [
    "DEFAULT_SEQ_LEN",
    "LOG_STD_MAX",
    "LOG_STD_MIN",
    "NOISE_BOUND",
    "NU_MAX",
    "NU_MIN",
    "ColoredExploration",
    "ColoredNoiseCallback",
    "HeavyTailedActor",
    "HeavyTailedDistribution",
    "HeavyTailedPolicy",
    "HeavyTailedSACPolicy",
    "MissingExtraError",
    "SquashedHeavyTailedDistribution",
    "check_observation_space",
]
