"""Every learner a run can name, with the class of its hyperparameters and its trainer.

A learner says what it needs of a run as data — ``needs_step_budget``, ``policy_limit``
(the families it trains), ``updates_observation_stats`` — and the run's configuration
checks it (:meth:`htspg.runs.config.TrainConfig.validate`): nothing here reads a config.

htspg's own algorithms (:data:`htspg.algorithms.ALGORITHMS`) are trained by the native runner;
the peers — Stable-Baselines3's ``sb3-ppo`` and ``sb3-sac`` and SBX's ``sbx-sac`` (SB3's JAX
sibling), with their libraries' default hyperparameters — by :mod:`htspg.runs.sb3_trainer`.
The trainers themselves are looked up by name in :mod:`htspg.runs.train`, so nothing here
imports them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, NamedTuple

from htspg.algorithms import ALGORITHMS
from htspg.colored_noise import check_color
from htspg.errors import HtspgError, choice_error
from htspg.params import check_layers


class PolicyLimit(NamedTuple):
    """The policy families a learner trains with its settings, and why only those."""

    families: tuple[str, ...]
    reason: str
    hint: str = ""
    """said after the way out, in parentheses"""


#: rl-zoo3's tuned hyperparameters are of SB3's Gaussian policy
ZOO_LIMIT = PolicyLimit(
    ("gaussian",), "zoo: rl-zoo3's tuned hyperparameters are of SB3's Gaussian policy"
)


def _exploration_limit(learner: SB3PPO | SB3SAC | SBXSAC) -> PolicyLimit | None:
    """The families a peer trains with its exploration settings (None: every one). Coloured
    noise, gSDE, pink-noise-rl and rl-zoo3's settings exclude one another (an error at
    validation); gSDE and pink-noise-rl are Gaussian."""
    chosen = [
        name
        for name, on in (
            ("noise_color", learner.noise_color > 0),
            ("use_sde", getattr(learner, "use_sde", False)),
            ("pink_noise", getattr(learner, "pink_noise", False)),
            ("zoo", getattr(learner, "zoo", False)),
        )
        if on
    ]
    if len(chosen) > 1:
        raise HtspgError(
            f"{learner.name}: {' and '.join(chosen)} are different exploration noises; "
            "choose one of them"
        )
    if chosen == ["zoo"]:
        return ZOO_LIMIT
    if chosen and chosen[0] in ("use_sde", "pink_noise"):
        reason = f"{learner.name}: {chosen[0]} is a Gaussian exploration noise"
        return PolicyLimit(("gaussian",), reason, "(noise_color colours every family)")
    return None


@dataclass
class SB3PPO:
    """Stable-Baselines3's PPO with its default hyperparameters: SB3's ``MlpPolicy`` for the
    Gaussian, :class:`htspg.sb3.HeavyTailedPolicy` for every other family, 2048-step rollouts
    spread over 8 environment copies; or, with ``zoo``, rl-zoo3's tuned hyperparameters."""

    zoo: bool = False
    """train with rl-zoo3's tuned hyperparameters for the task's Gymnasium id, read from
    rl-zoo3's own hyperparameter file (needs htspg[zoo]; the Gaussian policy only)"""
    noise_color: float = 0.0
    """colour β of the exploration noise (0 white, 1 pink, 2 red): each environment's noise
    a Gaussian 1/f^β sequence through the family's marginal, restarted at episode starts
    (htspg.sb3.HeavyTailedPolicy, any family)"""
    use_sde: bool = False
    """SB3's gSDE (use_sde=True with SB3's other defaults; the Gaussian policy only)"""

    name: ClassVar[str] = "sb3-ppo"
    #: the optional extra that installs its library
    extra: ClassVar[str] = "sb3"
    #: SB3 trains to a step budget (``max_env_steps``), not to a number of iterations
    needs_step_budget: ClassVar[bool] = True

    def __post_init__(self) -> None:
        self.noise_color = check_color(self.noise_color)

    @property
    def policy_limit(self) -> PolicyLimit | None:
        """The families it trains with these settings (None: every one)."""
        return _exploration_limit(self)


@dataclass
class SB3SAC:
    """Stable-Baselines3's SAC with its default hyperparameters: SB3's tanh-squashed Gaussian
    ``MlpPolicy`` for the Gaussian, :class:`htspg.sb3.HeavyTailedSACPolicy` (the family squashed
    by tanh) for every other family, one environment copy; or, with ``zoo``, rl-zoo3's tuned
    hyperparameters."""

    net_arch: tuple[int, ...] = (256, 256)
    """hidden layers of SAC's actor and of each critic (SB3's default 256,256; rl-zoo3 uses
    64,64 for MountainCarContinuous)"""
    zoo: bool = False
    """train with rl-zoo3's tuned hyperparameters for the task's Gymnasium id, read from
    rl-zoo3's own hyperparameter file (needs htspg[zoo]; the Gaussian policy only; its
    net_arch replaces this one)"""
    noise_color: float = 0.0
    """colour β of the exploration noise (0 white, 1 pink, 2 red): each environment's noise
    a Gaussian 1/f^β sequence through the family's marginal, restarted at episode starts
    (htspg.sb3.HeavyTailedSACPolicy, any family)"""
    use_sde: bool = False
    """SB3's gSDE (use_sde=True with SB3's other defaults; the Gaussian policy only)"""
    pink_noise: bool = False
    """pink-noise-rl's PinkNoiseDist as its README installs it in SB3's SAC, unmodified (needs
    htspg[pink]; the Gaussian policy only)"""

    name: ClassVar[str] = "sb3-sac"
    #: the optional extra that installs its library
    extra: ClassVar[str] = "sb3"
    #: SB3 trains to a step budget (``max_env_steps``), not to a number of iterations
    needs_step_budget: ClassVar[bool] = True

    def __post_init__(self) -> None:
        check_layers("net_arch", self.net_arch)
        self.noise_color = check_color(self.noise_color)

    @property
    def policy_limit(self) -> PolicyLimit | None:
        """The families it trains with these settings (None: every one)."""
        return _exploration_limit(self)


@dataclass
class SBXSAC:
    """SBX's SAC (``sbx.SAC``, SB3's JAX sibling) with its default hyperparameters, which are
    SB3's: SBX's tanh-squashed Gaussian ``MlpPolicy`` for the white Gaussian with the exact
    squashing correction, :class:`htspg.sbx.HeavyTailedSACPolicy` (the family squashed by tanh,
    SBX's networks) otherwise; one environment copy."""

    net_arch: tuple[int, ...] = (256, 256)
    """hidden layers of SAC's actor and of each critic (SBX's default 256,256)"""
    noise_color: float = 0.0
    """colour β of the exploration noise (0 white, 1 pink, 2 red): each environment's noise
    a Gaussian 1/f^β sequence through the family's marginal, restarted at episode starts
    (htspg.sbx.HeavyTailedSACPolicy, any family)"""
    squash_epsilon: float = 0.0
    """ε of the squashing correction log(1 - a² + ε): 0 the exact one (SBX's), 1e-6 SB3's
    (bounds the log-density of a saturated action, as in SB3's SAC)"""

    name: ClassVar[str] = "sbx-sac"
    #: the optional extra that installs its library
    extra: ClassVar[str] = "sbx"
    #: SBX trains to a step budget (``max_env_steps``), not to a number of iterations
    needs_step_budget: ClassVar[bool] = True

    def __post_init__(self) -> None:
        check_layers("net_arch", self.net_arch)
        self.noise_color = check_color(self.noise_color)
        if not self.squash_epsilon >= 0:
            raise HtspgError(
                f"squash_epsilon={self.squash_epsilon} must be >= 0 (0: the exact correction)"
            )

    @property
    def policy_limit(self) -> PolicyLimit | None:
        """Every family trains (None)."""
        return _exploration_limit(self)


#: the peers by name, trained by the trainer ``sb3``: Stable-Baselines3's (extra
#: ``htspg[sb3]``) and SBX's (``htspg[sbx]``)
PEERS: dict[str, type] = {cls.name: cls for cls in (SB3PPO, SB3SAC, SBXSAC)}


def peers_by_extra() -> dict[str, list[str]]:
    """The peers' names by the optional extra that installs their library."""
    grouped: dict[str, list[str]] = {}
    for name, learner in PEERS.items():
        grouped.setdefault(learner.extra, []).append(name)
    return grouped


def learner_names() -> list[str]:
    """Every algorithm name a config may give: htspg's own, then the peers."""
    return [*ALGORITHMS, *PEERS]


def params_class(algo: str) -> type:
    """The dataclass of ``algo``'s hyperparameters (an htspg algorithm is its own)."""
    if algo in ALGORITHMS:
        return ALGORITHMS[algo]
    if algo in PEERS:
        return PEERS[algo]
    raise choice_error("algorithm", algo, learner_names())


def trainer_name(algo: str) -> str:
    """``native`` for htspg's algorithms, ``sb3`` for the peers (SBX's too: SB3's API)."""
    params_class(algo)
    return "sb3" if algo in PEERS else "native"


__all__ = [
    "PEERS",
    "SB3PPO",
    "SB3SAC",
    "SBXSAC",
    "ZOO_LIMIT",
    "PolicyLimit",
    "learner_names",
    "params_class",
    "peers_by_extra",
    "trainer_name",
]
