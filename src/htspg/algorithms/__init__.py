"""The algorithms, registered by CLI name.

An algorithm is one module: a dataclass whose fields are its hyperparameters (each with a
docstring, checked in ``__post_init__``) and whose ``iterate`` is its update rule. Adding one
is that module plus one :func:`register_algorithm` call; its fields become ``htspg train``
flags, config values and checkpoint fingerprints with nothing else written.
"""

from __future__ import annotations

from typing import Any

from htspg.algorithms.base import Algorithm, IterationStats, Sampler, State
from htspg.algorithms.htspg import HTSPG, htspg_direction
from htspg.algorithms.logo import LOGO
from htspg.algorithms.momentum import Momentum, momentum_direction
from htspg.algorithms.rpg import RPG, rpg_update
from htspg.algorithms.storm_pg import StormPG, storm_direction
from htspg.algorithms.trpo import TRPO
from htspg.errors import choice_error
from htspg.params import build

ALGORITHMS: dict[str, type[Algorithm]] = {}


def register_algorithm(cls: type[Algorithm]) -> type[Algorithm]:
    """Register an algorithm class under its ``name`` (usable as a class decorator)."""
    ALGORITHMS[cls.name] = cls
    return cls


for _cls in (HTSPG, RPG, Momentum, StormPG, TRPO, LOGO):
    register_algorithm(_cls)


def make_algorithm(name: str, params: dict[str, Any] | None = None) -> Algorithm:
    """The algorithm ``name`` with hyperparameters ``params`` (the rest at their defaults)."""
    if name not in ALGORITHMS:
        raise choice_error("algorithm", name, list(ALGORITHMS))
    return build(ALGORITHMS[name], dict(params or {}), f"algorithm {name}")  # type: ignore[no-any-return]


__all__ = [
    "ALGORITHMS",
    "HTSPG",
    "LOGO",
    "RPG",
    "TRPO",
    "Algorithm",
    "IterationStats",
    "Momentum",
    "Sampler",
    "State",
    "StormPG",
    "htspg_direction",
    "make_algorithm",
    "momentum_direction",
    "register_algorithm",
    "rpg_update",
    "storm_direction",
]
