"""The algorithms, registered by CLI name."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from htspg.algorithms.base import Algorithm, IterationStats, Sampler, State
from htspg.algorithms.htspg import HTSPG, htspg_direction
from htspg.algorithms.logo import LOGO, delta_schedule
from htspg.algorithms.momentum import Momentum, momentum_direction
from htspg.algorithms.rpg import RPG, rpg_update
from htspg.algorithms.storm_pg import StormPG, storm_direction
from htspg.algorithms.trpo import TRPO
from htspg.errors import choice_error

ALGORITHMS: dict[str, Callable[..., Algorithm]] = {
    "htspg": HTSPG,
    "rpg": RPG,
    "momentum": Momentum,
    "storm-pg": StormPG,
    "trpo": TRPO,
    "logo": LOGO,
}

#: the hyperparameters each algorithm takes from a training config
HYPERPARAMETERS: dict[str, tuple[str, ...]] = {
    "htspg": ("lr", "beta", "independent_batches", "guidance", "demos"),
    "rpg": ("lr",),
    "momentum": ("lr", "beta"),
    "storm-pg": ("lr", "alpha", "initial_batch_size", "horizon", "weight_clip", "gamma"),
    # TRPO's other trust-region settings (damping, λ, …) keep their SPEC §4 defaults; its
    # horizon defaults to the task's episode length, not the random-horizon mean.
    "trpo": ("gamma", "max_kl", "min_batch_steps"),
    "logo": ("gamma", "max_kl", "min_batch_steps", "delta0", "demos"),
}

#: Stable-Baselines3 peers with their default hyperparameters: not :class:`Algorithm` s, trained
#: by their own loop (:mod:`htspg.experiments.peers`, the optional extra ``htspg[peers]``)
PEER_ALGORITHMS: tuple[str, ...] = ("sb3-ppo", "sb3-sac")


def make_algorithm(name: str, **hyper: Any) -> Algorithm:
    """The algorithm ``name`` with the hyperparameters it takes, picked out of ``hyper``."""
    if name not in ALGORITHMS:
        raise choice_error("algorithm", name, list(ALGORITHMS))
    return ALGORITHMS[name](**{k: hyper[k] for k in HYPERPARAMETERS[name] if k in hyper})


__all__ = [
    "ALGORITHMS",
    "HTSPG",
    "HYPERPARAMETERS",
    "RPG",
    "Algorithm",
    "IterationStats",
    "LOGO",
    "Momentum",
    "PEER_ALGORITHMS",
    "Sampler",
    "StormPG",
    "State",
    "TRPO",
    "delta_schedule",
    "htspg_direction",
    "make_algorithm",
    "momentum_direction",
    "rpg_update",
    "storm_direction",
]
