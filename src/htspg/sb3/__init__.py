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

# ruff: noqa: E402 (the imports follow the check that Stable-Baselines3 is installed)
from __future__ import annotations

from htspg.errors import HtspgError


class MissingExtraError(HtspgError, ImportError):
    """An optional dependency is not installed (both an :class:`ImportError` and a user error)."""


try:
    import stable_baselines3  # noqa: F401
except ImportError as exc:
    raise MissingExtraError(
        "htspg.sb3 needs Stable-Baselines3, which is not installed: "
        'install htspg[sb3] (pip install "htspg[sb3]")',
        name="stable_baselines3",
    ) from exc

from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN

from htspg.colored_noise import DEFAULT_SEQ_LEN
from htspg.sb3.actor_critic import HeavyTailedPolicy

# the helpers imported ``as`` themselves are shared with htspg.sbx (importable here as before the
# split, not public)
from htspg.sb3.checks import GSDE_MESSAGE as GSDE_MESSAGE
from htspg.sb3.checks import check_observation_space
from htspg.sb3.checks import check_spaces as check_spaces
from htspg.sb3.colour import (
    ColoredExploration,
    ColoredNoiseCallback,
)
from htspg.sb3.colour import ColouredPredict as ColouredPredict
from htspg.sb3.colour import NoiseSource as NoiseSource
from htspg.sb3.colour import check_seq_len as check_seq_len
from htspg.sb3.colour import coloured_exploration as coloured_exploration
from htspg.sb3.colour import default_noise_seed as default_noise_seed
from htspg.sb3.distribution import HeavyTailedDistribution
from htspg.sb3.sac import HeavyTailedActor, HeavyTailedSACPolicy
from htspg.sb3.squashed import (
    NOISE_BOUND,
    NU_MAX,
    NU_MIN,
    SquashedHeavyTailedDistribution,
)
from htspg.sb3.squashed import check_colour_and_nu as check_colour_and_nu
from htspg.sb3.squashed import check_squash_epsilon as check_squash_epsilon
from htspg.sb3.squashed import family_from_kwargs as family_from_kwargs
from htspg.sb3.squashed import squashed_family_settings as squashed_family_settings

# SB3's save pickles the policy class by its module path, and models saved before this package
# was split name ``htspg.sb3.HeavyTailedSACPolicy``: the classes keep that path, so old and new
# models name the same class.
for _cls in (
    ColoredExploration,
    ColoredNoiseCallback,
    HeavyTailedActor,
    HeavyTailedDistribution,
    HeavyTailedPolicy,
    HeavyTailedSACPolicy,
    SquashedHeavyTailedDistribution,
):
    _cls.__module__ = __name__
del _cls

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
