"""Every learner a run can name, with the class of its hyperparameters and its trainer.

htspg's own algorithms (:data:`htspg.algorithms.ALGORITHMS`) are trained by the native runner;
the Stable-Baselines3 peers (``sb3-ppo``, ``sb3-sac``, with SB3's default hyperparameters) by
:mod:`htspg.experiments.peers`. The trainers themselves are looked up by name in
:mod:`htspg.experiments.training`, so nothing here imports them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

from htspg.algorithms import ALGORITHMS
from htspg.colored_noise import check_color
from htspg.errors import HtspgError, choice_error
from htspg.params import check_layers

if TYPE_CHECKING:
    from htspg.experiments.config import TrainConfig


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

    def __post_init__(self) -> None:
        self.noise_color = check_color(self.noise_color)

    def check_run(self, config: TrainConfig) -> None:
        """SB3 trains to a step budget; rl-zoo3's settings are of its Gaussian policy; one
        kind of exploration noise at a time."""
        _check_budget(config)
        _check_zoo(self.zoo, config)
        _check_exploration(self, config)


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

    def __post_init__(self) -> None:
        check_layers("net_arch", self.net_arch)
        self.noise_color = check_color(self.noise_color)

    def check_run(self, config: TrainConfig) -> None:
        """SB3 trains to a step budget; rl-zoo3's settings are of its Gaussian policy; one
        kind of exploration noise at a time."""
        _check_budget(config)
        _check_zoo(self.zoo, config)
        _check_exploration(self, config)


def _check_zoo(zoo: bool, config: TrainConfig) -> None:
    if zoo and config.policy != "gaussian":
        raise HtspgError(
            f"zoo: rl-zoo3's tuned hyperparameters are of SB3's Gaussian policy, not "
            f"{config.policy}; use --policy gaussian"
        )


def _check_exploration(learner: SB3PPO | SB3SAC, config: TrainConfig) -> None:
    """Coloured noise, gSDE, pink-noise-rl and rl-zoo3's settings exclude one another, and
    gSDE and pink-noise-rl are Gaussian."""
    chosen = [
        name
        for name, on in (
            ("noise_color", learner.noise_color > 0),
            ("use_sde", learner.use_sde),
            ("pink_noise", getattr(learner, "pink_noise", False)),
            ("zoo", learner.zoo),
        )
        if on
    ]
    if len(chosen) > 1:
        raise HtspgError(
            f"{config.algo}: {' and '.join(chosen)} are different exploration noises; "
            "choose one of them"
        )
    if chosen and chosen[0] in ("use_sde", "pink_noise") and config.policy != "gaussian":
        raise HtspgError(
            f"{config.algo}: {chosen[0]} is a Gaussian exploration noise, not {config.policy}; "
            "use --policy gaussian (noise_color colours every family)"
        )


def _check_budget(config: TrainConfig) -> None:
    budget = config.max_env_steps
    if isinstance(budget, bool) or not (isinstance(budget, int) and budget >= 1):
        raise HtspgError(f"{config.algo} needs a step budget: max_env_steps >= 1")


#: the Stable-Baselines3 peers by name (trainer ``sb3``; the optional extra ``htspg[sb3]``)
PEERS: dict[str, type] = {cls.name: cls for cls in (SB3PPO, SB3SAC)}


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
    """``native`` for htspg's algorithms, ``sb3`` for the peers."""
    params_class(algo)
    return "sb3" if algo in PEERS else "native"


__all__ = ["PEERS", "SB3PPO", "SB3SAC", "learner_names", "params_class", "trainer_name"]
