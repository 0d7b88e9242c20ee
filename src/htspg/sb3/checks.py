"""What the heavy-tailed SB3 policies refuse, each with its fix: a non-Box action space, gSDE,
an observation space the features extractor cannot take.
"""

from __future__ import annotations

from gymnasium import spaces
from stable_baselines3.common.torch_layers import (
    BaseFeaturesExtractor,
    CombinedExtractor,
    FlattenExtractor,
    NatureCNN,
)

from htspg.errors import HtspgError

GSDE_MESSAGE = (
    "{} does not support gSDE (use_sde=True): gSDE's exploration noise is Gaussian by "
    "construction; leave use_sde at False"
)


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
