"""Heavy-tailed SAC and TQC policies for SBX, the JAX sibling of SB3 (extra ``htspg[sbx]``).

``sbx.SAC(HeavyTailedSACPolicy, env, policy_kwargs={"family": "cauchy"})`` trains SBX's own
jit-compiled SAC with a tanh-squashed action distribution from any registered htspg family
(:func:`htspg.distributions.family_names`), as :class:`htspg.sb3.HeavyTailedSACPolicy` does for
SB3's torch SAC; ``sbx.TQC(HeavyTailedTQCPolicy, ...)`` does the same for SBX's TQC, whose actor
is SAC's. An action is ``a = tanh(μ(s) + σ(s) ε)`` with ``ε`` from the family's standard form
(:mod:`htspg.jax_families`), the log-scale a state-dependent head clamped to
``[LOG_STD_MIN, LOG_STD_MAX] = [-20, 2]``, ``deterministic=True`` gives ``tanh(μ(s))``, and
samples are reparameterized, so the actor loss reaches ``μ``, ``σ`` (and a learnable Student-t
``ν``) through the action.

The log-probability is the change of variables ``log π(a) = Σ_d [log p(u_d) - log(1 - tanh(u_d)²
+ ε_sq)]``. SBX's own squashed Gaussian uses the exact correction (TensorFlow Probability's
``Tanh`` bijector), so ``squash_epsilon=0`` is the default here, computed as
``2 (log 2 - |u| - softplus(-2|u|))``, finite for every finite ``u``; ``squash_epsilon=1e-6`` is
SB3's expression ``log(1 - a² + ε)``. The log-probability of the array a sample just returned is
taken at its ``u`` (as TFP's bijector cache does for SBX's Gaussian): heavy tails saturate
``tanh`` often, and ``atanh`` of a saturated float32 action cannot recover ``u``.

``noise_color=β`` > 0 colours the noise of the actions taken in an environment as
:class:`htspg.sb3.HeavyTailedSACPolicy` does, with the same process
(:class:`htspg.sb3.ColoredExploration`: one Gaussian 1/f^β sequence per environment through the
family's Gaussian copula, seeded from the algorithm's ``seed``); train with
``callback=htspg.sb3.ColoredNoiseCallback()`` so that each episode restarts its environment's
sequence. Training's reparameterized samples stay i.i.d. from the marginal, and ``β = 0`` is the
white policy bit for bit.

With the ``gaussian`` family, the default ``squash_epsilon=0`` and white noise the policy acts as
SBX's own ``MlpPolicy``: the same networks and initialization, the same random draws, the same
losses. CrossQ is not covered: its actor interleaves batch renormalization and takes a
``train`` flag.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import torch
from gymnasium import spaces

from htspg.colored_noise import DEFAULT_SEQ_LEN, check_color
from htspg.distributions import Family
from htspg.errors import HtspgError
from htspg.jax_families import JaxFamily, jax_family, shape_param
from htspg.sb3 import (
    GSDE_MESSAGE,
    LOG_STD_MAX,
    LOG_STD_MIN,
    NOISE_BOUND,
    NU_MAX,
    NU_MIN,
    ColoredExploration,
    ColouredPredict,
    MissingExtraError,
    check_colour_and_nu,
    check_seq_len,
    coloured_exploration,
    default_noise_seed,
    family_from_kwargs,
    squashed_family_settings,
)

try:
    from sbx.common.policies import Flatten
    from sbx.sac.policies import SACPolicy
    from sbx.tqc.policies import TQCPolicy
except ImportError as exc:
    raise MissingExtraError(
        "htspg.sbx needs SBX (sbx-rl), which is not installed: "
        'install htspg[sbx] (pip install "htspg[sbx]")',
        name="sbx",
    ) from exc


@jax.tree_util.register_pytree_node_class
class SquashedFamilyDistribution:
    """An htspg family squashed by ``tanh``, with SBX's distribution interface (``sample(seed=)``,
    ``log_prob``, ``mode``) and registered as a JAX pytree, so a jitted actor can return it.

    Args:
        loc: the location ``μ``, ``[batch, action_dim]``.
        scale: the scale ``σ``, ``[batch, action_dim]``.
        param: the shape parameter (ν, β; an array ``[action_dim]`` for a learnable ν; unused
            by families without one).
        family: the JAX form of the family.
        epsilon: ``ε_sq`` of the squashing correction, ``0`` for the exact one.
    """

    def __init__(
        self,
        loc: jax.Array,
        scale: jax.Array,
        param: jax.Array | float,
        family: JaxFamily,
        epsilon: float = 0.0,
    ) -> None:
        self.loc, self.scale, self.param = loc, scale, param
        self.family, self.epsilon = family, epsilon
        # the last sample and its u (a trace-time cache: the same tracer object inside one jit)
        self._last: tuple[jax.Array, jax.Array] | None = None

    def tree_flatten(self) -> tuple[tuple[Any, ...], tuple[JaxFamily, float]]:
        """Arrays as children, the family and ε as static data."""
        return (self.loc, self.scale, self.param), (self.family, self.epsilon)

    @classmethod
    def tree_unflatten(
        cls, aux: tuple[JaxFamily, float], children: tuple[Any, ...]
    ) -> SquashedFamilyDistribution:
        """Rebuild from :meth:`tree_flatten`'s output."""
        return cls(*children, *aux)

    def pre_tanh_sample(self, seed: jax.Array) -> jax.Array:
        """``u = μ + σ ε`` with ``ε`` drawn from the family's standard form."""
        return self.pre_tanh(self.family.sample(seed, self.loc.shape, self.param))

    def pre_tanh(self, noise: jax.Array) -> jax.Array:
        """``u = μ + σ ε`` for the standard noise ``ε``, clipped to ``±NOISE_BOUND`` (only a
        Student-t with ν < 1 gets there; beyond it the log-density overflows float32)."""
        return self.loc + self.scale * jnp.clip(noise, -NOISE_BOUND, NOISE_BOUND)

    def sample(self, seed: jax.Array) -> jax.Array:
        """A reparameterized ``tanh(μ + σ ε)``."""
        pre_tanh = self.pre_tanh_sample(seed)
        action = jnp.tanh(pre_tanh)
        self._last = (action, pre_tanh)
        return action

    def log_prob(self, actions: jax.Array) -> jax.Array:
        """``log π(actions)`` summed over action dimensions, ``[batch]``.

        At the array :meth:`sample` just returned, from its ``u``; otherwise from
        ``u = atanh(a)`` with ``a`` clipped inside ``(-1, 1)`` as SB3 does.
        """
        if self._last is not None and actions is self._last[0]:
            pre_tanh = self._last[1]
        else:
            eps = jnp.finfo(actions.dtype).eps
            pre_tanh = jnp.arctanh(jnp.clip(actions, -1.0 + eps, 1.0 - eps))
        log_p = self.family.log_prob(pre_tanh, self.loc, self.scale, self.param)
        return jnp.sum(log_p - self.log_det_jacobian(pre_tanh, actions), axis=-1)

    def log_det_jacobian(self, pre_tanh: jax.Array, actions: jax.Array) -> jax.Array:
        """``log(1 - tanh(u)² + ε_sq)`` per dimension (exact and stable at ``ε_sq = 0``)."""
        if self.epsilon > 0:
            return jnp.log(1.0 - actions**2 + self.epsilon)
        u = jnp.abs(pre_tanh)
        return 2.0 * (math.log(2.0) - u - jax.nn.softplus(-2.0 * u))

    def mode(self) -> jax.Array:
        """``tanh(μ)``: the squashed mode of the location, SBX's deterministic action."""
        return jnp.tanh(self.loc)


class HeavyTailedActor(nn.Module):
    """SBX's ``SquashedGaussianActor`` with an htspg family: the same MLP, ``μ`` and ``log σ``
    heads and clamp (so the same parameters under the same key), a
    :class:`SquashedFamilyDistribution` in place of the squashed Gaussian, and with
    ``learn_nu`` a state-independent Student-t ``log ν`` per action dimension (``ν`` clamped to
    ``[NU_MIN, NU_MAX]``), trained by the actor's optimizer.

    Attributes:
        net_arch: the hidden layer sizes.
        action_dim: the number of action dimensions.
        family: the htspg family (:func:`htspg.distributions.make_family`).
        learn_nu: learn the Student-t ``ν``, starting at ``family.params["nu"]``.
        squash_epsilon: ``ε_sq`` of :class:`SquashedFamilyDistribution`.
        log_std_min: the lower clamp of ``log σ``.
        log_std_max: the upper clamp of ``log σ``.
        activation_fn: the hidden activation.
    """

    net_arch: Sequence[int]
    action_dim: int
    family: Family
    learn_nu: bool = False
    squash_epsilon: float = 0.0
    log_std_min: float = LOG_STD_MIN
    log_std_max: float = LOG_STD_MAX
    activation_fn: Callable[[jax.Array], jax.Array] = nn.relu

    def get_std(self) -> jax.Array:
        """SBX's gSDE hook (unused: gSDE is refused)."""
        return jnp.array(0.0)

    @nn.compact
    def __call__(self, x: jax.Array) -> SquashedFamilyDistribution:
        """The action distribution at observations ``x`` ``[batch, ...]``."""
        x = Flatten()(x)
        for n_units in self.net_arch:
            x = nn.Dense(n_units)(x)
            x = self.activation_fn(x)
        mean = nn.Dense(self.action_dim)(x)
        log_std = nn.Dense(self.action_dim)(x)
        log_std = jnp.clip(log_std, self.log_std_min, self.log_std_max)
        param: jax.Array | float = shape_param(self.family)
        if self.learn_nu:
            log_nu = self.param(
                "log_nu", lambda _key: jnp.full((self.action_dim,), math.log(param))
            )
            param = self.nu_from_log(log_nu)
        return SquashedFamilyDistribution(
            mean, jnp.exp(log_std), param, jax_family(self.family), self.squash_epsilon
        )

    @staticmethod
    def nu_from_log(log_nu: jax.Array) -> jax.Array:
        """``ν = exp(clamp(log ν, log NU_MIN, log NU_MAX))``."""
        return jnp.exp(jnp.clip(log_nu, math.log(NU_MIN), math.log(NU_MAX)))


def learned_nu(model: Any) -> jax.Array | None:
    """The learned Student-t ``ν`` per action dimension of an SBX model (``None`` unless its
    policy has ``learn_nu``)."""
    if not getattr(model.policy, "learn_nu", False):
        return None
    return HeavyTailedActor.nu_from_log(model.policy.actor_state.params["params"]["log_nu"])


@jax.jit
def _coloured_action(actor_state: Any, observations: jax.Array, noise: jax.Array) -> jax.Array:
    """``tanh(μ + σ ε)`` at ``observations`` for the given standard noise ``ε``."""
    dist = actor_state.apply_fn(actor_state.params, observations)
    return jnp.tanh(dist.pre_tanh(noise))


class _HeavyTailedPolicyMixin(ColouredPredict):
    """What the SAC and TQC policies share: the family and colour settings, the actor class,
    and acting with coloured noise."""

    colour: ColoredExploration | None
    actor_state: Any
    #: the policy's name in error messages
    _owner: str

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Callable[[float], float],
        *,
        family: str = "cauchy",
        family_kwargs: dict[str, float] | None = None,
        learn_nu: bool = False,
        squash_epsilon: float = 0.0,
        noise_color: float = 0.0,
        noise_seq_len: int = DEFAULT_SEQ_LEN,
        noise_seed: int | None = None,
        **kwargs: Any,
    ) -> None:
        """Check and keep the family and colour keywords (the class docstring), then build
        the framework's policy with the others."""
        colour = (noise_color, noise_seq_len, noise_seed)
        self._family_settings(
            self._owner,
            action_space,
            family,
            family_kwargs,
            learn_nu,
            squash_epsilon,
            colour,
            kwargs,
        )
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)
        self._make_colour(self._owner, action_space)  # type: ignore[arg-type]

    def _family_settings(
        self,
        owner: str,
        action_space: spaces.Space,
        family: str,
        family_kwargs: dict[str, float] | None,
        learn_nu: bool,
        squash_epsilon: float,
        colour: tuple[float, int, int | None],
        kwargs: dict[str, Any],
    ) -> None:
        if not isinstance(action_space, spaces.Box):
            raise HtspgError(f"{owner} needs a continuous (Box) action space, got {action_space}")
        if kwargs.get("use_sde"):
            raise HtspgError(GSDE_MESSAGE.format(owner))
        if "actor_class" in kwargs:
            raise HtspgError(f"{owner} makes its own actor: leave actor_class out")
        if not squash_epsilon >= 0:
            raise HtspgError(f"squash_epsilon={squash_epsilon} must be >= 0")
        self.family = family_from_kwargs(family, family_kwargs, learn_nu, owner)
        jax_family(self.family)
        self.learn_nu = bool(learn_nu)
        self.squash_epsilon = float(squash_epsilon)
        noise_color, noise_seq_len, noise_seed = colour
        color = check_color(noise_color, f"{owner}: noise_color")
        check_colour_and_nu(color, learn_nu, owner)
        self.colour_settings = {
            "noise_color": color,
            "noise_seq_len": check_seq_len(noise_seq_len, owner),
            "noise_seed": default_noise_seed(color, noise_seed),
        }
        kwargs["actor_class"] = partial(
            HeavyTailedActor,
            family=self.family,
            learn_nu=self.learn_nu,
            squash_epsilon=self.squash_epsilon,
        )

    def _make_colour(self, owner: str, action_space: spaces.Box) -> None:
        # after the torch Module's __init__ (SB3's BasePolicy is one), which must hold it
        settings = self.colour_settings
        self.colour = coloured_exploration(
            settings["noise_color"],
            self.family,
            int(np.prod(action_space.shape)),
            settings["noise_seq_len"],
            settings["noise_seed"],
            owner,
        )

    def family_settings(self) -> dict[str, Any]:
        """The keywords that rebuild the policy's family and colour (written to run folders)."""
        return squashed_family_settings(
            self.family, self.learn_nu, self.squash_epsilon, self.colour_settings
        )

    def _predict(self, observation: np.ndarray, deterministic: bool = False) -> jax.Array:
        """SBX's acting step; with coloured noise, ``ε`` is each environment's next value."""
        if deterministic or self.colour is None:
            return super()._predict(observation, deterministic)  # type: ignore[misc]
        rows = torch.empty(observation.shape[0], self.colour.action_dim, dtype=torch.float32)
        noise = self.colour.noise(rows).numpy()
        return _coloured_action(self.actor_state, observation, noise)


class HeavyTailedSACPolicy(_HeavyTailedPolicyMixin, SACPolicy):
    """SBX's SAC policy (actor and vectorized twin critics) with a tanh-squashed htspg family as
    the actor's action distribution.

    Use it as ``sbx.SAC(HeavyTailedSACPolicy, env, policy_kwargs={"family": "student-t"})``.
    Every other keyword is SBX's ``SACPolicy``'s (``net_arch``, ``activation_fn``,
    ``n_critics``, ``dropout_rate``, ``layer_norm``, ...), except gSDE (``use_sde``), which is
    specific to the Gaussian, and ``actor_class``, which this policy sets.

    Args:
        observation_space: the observation space.
        action_space: a :class:`gymnasium.spaces.Box` (SBX rescales ``[-1, 1]`` to its bounds).
        lr_schedule: the learning-rate schedule (given by the algorithm).
        family: a registered family name (:func:`htspg.distributions.family_names`).
        family_kwargs: the family's shape parameters, e.g. ``{"nu": 3.0}`` for ``student-t``.
        learn_nu: learn the Student-t ``ν`` (starting at ``family_kwargs["nu"]``, default 2).
        squash_epsilon: the ``ε`` in the squashing correction ``log(1 - a² + ε)``; ``0`` (the
            default, SBX's) for the exact correction.
        noise_color: the exploration noise's colour β ≥ 0: 0 white (i.i.d.), 1 pink, 2 red.
            Above 0, each environment's ``ε`` follows its own Gaussian 1/f^β sequence mapped to
            the family's marginal (train with ``callback=ColoredNoiseCallback()``).
        noise_seq_len: the length of one block of the coloured process (the task's episode
            length).
        noise_seed: the coloured process's seed (default: the algorithm's ``seed``).
        **kwargs: passed to SBX's ``SACPolicy``.
    """

    _owner = "HeavyTailedSACPolicy"


class HeavyTailedTQCPolicy(_HeavyTailedPolicyMixin, TQCPolicy):
    """SBX's TQC policy with a tanh-squashed htspg family as the actor's action distribution:
    ``sbx.TQC(HeavyTailedTQCPolicy, env, policy_kwargs={"family": "cauchy"})``. The arguments
    are :class:`HeavyTailedSACPolicy`'s; every other keyword is SBX's ``TQCPolicy``'s."""

    _owner = "HeavyTailedTQCPolicy"


__all__ = [
    "HeavyTailedActor",
    "HeavyTailedSACPolicy",
    "HeavyTailedTQCPolicy",
    "SquashedFamilyDistribution",
    "learned_nu",
]
