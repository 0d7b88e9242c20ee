"""The configuration of a training run: run-level fields, plus the chosen algorithm's and
policy family's parameters as nested values.

Each value is written once. A run-level field is a field of :class:`TrainConfig` with its
docstring under it; an algorithm's hyperparameter is a field of that algorithm's dataclass
(:mod:`htspg.algorithms`); a family's shape parameter is a keyword of its factory
(:mod:`htspg.distributions`). The ``htspg train`` flags, their help, the validation and the
``config.json`` keys all come from there.

Defaults, later ones winning: the field defaults; the task's (``defaults`` and
``algorithm_defaults`` on the task class in :mod:`htspg.envs`); where the task names a figure,
that figure's step budget and tuned values (:mod:`htspg.runs.defaults`); the values
a user sets.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from htspg.distributions import family_names, family_params, make_family
from htspg.envs import TASKS, canonical_env_name
from htspg.envs.base import BatchedTask
from htspg.errors import HtspgError
from htspg.params import (
    build,
    check_choice,
    check_integer,
    check_interval,
    check_layers,
    check_positive,
    params_of,
)
from htspg.policies import NormalizedLocation, Policy, make_location
from htspg.rollout import BACKENDS
from htspg.runs.defaults import budget_values, tuned_values
from htspg.runs.learners import learner_names, params_class, trainer_name

#: the fields that hold the nested parameters rather than a run-level value
NESTED = ("algo_params", "family_params")
#: what a checkpoint need not match to be resumed: the seeds, the budget, bookkeeping
NOT_FINGERPRINTED = ("seeds", "iterations", "checkpoint_every", "max_env_steps", "tensorboard")
#: the backend of a run folder written before htspg had a compiled rollout (no "backend" key)
EARLIER_BACKEND = "numpy"
#: run-level fields added after run folders existed, each with the value that reproduces what
#: a run written before it did: a checkpoint whose fingerprint lacks the key, or a config.json
#: without it, is read with this value (so an old run folder resumes, and reads, unchanged)
EARLIER_VALUES: dict[str, Any] = {
    "backend": EARLIER_BACKEND,
    "bc_holdout": 0.0,
    "bc_patience": 100,
    "obs_norm": False,
}
#: the same for algorithm hyperparameters (JSON form), filled in where the run's algorithm
#: has the field: HT-SPG's optimizer, guidance schedule and baseline, RPG's baseline
EARLIER_ALGO_VALUES: dict[str, Any] = {
    "optimizer": "sgd",
    "guidance_schedule": "logo",
    "baseline": False,
    "baseline_hidden": [64, 64],
}


@dataclass(frozen=True)
class TrainConfig:
    """Everything that determines a training run (``htspg train``'s flags are its fields)."""

    env: str = "mario"
    """task: mario, pmc, pendulum, hopper (or a Gymnasium id)"""
    algo: str = "htspg"
    """algorithm (see `htspg list`)"""
    policy: str = "cauchy"
    """policy family (see `htspg list`)"""
    seeds: tuple[int, ...] = (0,)
    """the seeds, e.g. 0-9 or 0,3,5; they step together, each with its own random streams"""
    iterations: int = 300
    """parameter updates per seed (given alone, it replaces a default step budget)"""
    max_env_steps: int = 0
    """stop a seed at the first iteration that brings its simulated environment steps to at
    least this many (0: no step budget, only the iterations)"""
    batch_size: int = 16
    """trajectories per batch B (HT-SPG simulates two batches an iteration)"""
    gamma: float = 0.99
    """discount factor γ in (0, 1); random horizons are Geom(1 − γ^½), mean γ^½/(1 − γ^½)"""
    sigma: float = 0.01
    """the policy scale σ (the initial value when learned)"""
    learn_sigma: bool = False
    """learn log σ with the other parameters"""
    location: str = "linear"
    """location function: linear (μ = θᵀ[s, 1]) or mlp"""
    hidden: tuple[int, ...] = (64, 64)
    """hidden layer sizes of the MLP location, e.g. 64,64"""
    eval_every: int = 10
    """evaluate the policy every this many iterations, and after the last (given alone, it
    replaces a default schedule by steps)"""
    eval_every_steps: int = 0
    """if > 0, evaluate instead whenever a seed's simulated steps cross a multiple of this"""
    eval_episodes: int = 20
    """fixed-length evaluation episodes per seed at each evaluation"""
    final_eval_episodes: int = 100
    """evaluation episodes per seed for the final policy"""
    checkpoint_every: int = 0
    """checkpoint every this many iterations (0: every 30 s of work); an SB3 peer's
    iterations are PPO's rollouts or SAC's gradient steps, its checkpoints at rollout starts"""
    tensorboard: str = ""
    """also write the progress scalars as TensorBoard events under this folder, one run per
    seed (DIR/<env>/<algo>-<policy>[-<tag>]/seed_<k>; needs htspg[tensorboard]; empty: none)"""
    demonstrations: str = ""
    """demonstrations file for LOGO, the BC warm start and HT-SPG's guidance (empty: the
    packaged Sparse Hopper demonstrations)"""
    bc_warm_start: bool = False
    """start from a behaviour-cloning fit of the demonstrations (maximum likelihood of the
    demonstrated actions, full-batch Adam)"""
    bc_steps: int = 300
    """Adam steps of the behaviour-cloning warm start (with bc_holdout > 0: the most it may
    take)"""
    bc_holdout: float = 0.0
    """fit the warm start to convergence: hold out this fraction of the demonstration episodes
    (the last ones, whole) and stop once their log-likelihood has not improved for
    bc_patience steps, keeping the best parameters (0: exactly bc_steps steps on all of them)"""
    bc_patience: int = 100
    """Adam steps without a better held-out log-likelihood before the warm start stops
    (with bc_holdout > 0)"""
    obs_norm: bool = False
    """feed the location observations standardized by running means and variances (Welford,
    from each iteration's training batch at θ_k, frozen within the iteration; kept in θ, not
    learned; htspg and rpg only; plays the numpy rollout)"""
    backend: str = "compiled"
    """how the 1-D tasks' trajectories are played: compiled (numba; where a task has no
    compiled form or numba is missing, numpy) or numpy (the reference loop)"""
    tag: str = ""
    """a name for a variant, appended to the run folder (<algo>-<policy>-<tag>)"""
    algo_params: dict[str, Any] = field(default_factory=dict)
    """the chosen algorithm's hyperparameters (all of them, defaults filled in)"""
    family_params: dict[str, Any] = field(default_factory=dict)
    """the chosen family's shape parameters (all of them, defaults filled in)"""

    def validate(self) -> TrainConfig:
        """Check every value; raise :class:`HtspgError` naming the first bad one."""
        check_choice("algorithm", self.algo, learner_names())
        check_choice("policy family", self.policy, family_names())
        check_choice("location", self.location, ["linear", "mlp"])
        check_choice("backend", self.backend, list(BACKENDS))
        _check_seeds(self.seeds)
        for name in ("iterations", "batch_size", "eval_every", "eval_episodes"):
            check_integer(name, getattr(self, name), 1)
        check_integer("final_eval_episodes", self.final_eval_episodes, 1)
        for name in ("checkpoint_every", "max_env_steps", "eval_every_steps", "bc_steps"):
            check_integer(name, getattr(self, name), 0)
        check_interval("bc_holdout", self.bc_holdout, 0.0, 1.0, "[)")
        check_integer("bc_patience", self.bc_patience, 1)
        check_positive("sigma", self.sigma)
        check_interval("gamma", self.gamma, 0.0, 1.0, "()")
        check_layers("hidden", self.hidden)
        if self.demonstrations and not Path(self.demonstrations).is_file():
            raise HtspgError(f"demonstrations file {self.demonstrations} does not exist")
        if self.tensorboard and trainer_name(self.algo) != "native":
            raise HtspgError(
                f"tensorboard: {self.algo} is a Stable-Baselines3 peer; --tensorboard writes "
                "the runs of htspg's own algorithms"
            )
        if not re.fullmatch(r"[A-Za-z0-9_.=+-]*", self.tag):
            raise HtspgError(f"tag {self.tag!r} may hold only letters, digits and _.=+-")
        learner = self.learner()
        make_family(self.policy, **self.family_params)
        if self.obs_norm and not getattr(learner, "updates_observation_stats", False):
            keeping = [a for a in learner_names() if _keeps_observation_stats(a)]
            raise HtspgError(
                f"obs_norm: {self.algo} does not keep the observation statistics up to date; "
                f"allowed with: {', '.join(keeping)}"
            )
        self._check_needs(learner)
        return self

    def _check_needs(self, learner: Any) -> None:
        """What the learner declares it needs: a step budget, one of some policy families."""
        budget = self.max_env_steps
        has_budget = isinstance(budget, int) and not isinstance(budget, bool) and budget >= 1
        if getattr(learner, "needs_step_budget", False) and not has_budget:
            raise HtspgError(f"{self.algo} needs a step budget: max_env_steps >= 1")
        limit = getattr(learner, "policy_limit", None)
        if limit is not None and self.policy not in limit.families:
            hint = f" {limit.hint}" if limit.hint else ""
            raise HtspgError(
                f"{limit.reason}, not {self.policy}; use --policy {limit.families[0]}{hint}"
            )

    def get(self, name: str) -> Any:
        """The value of a run-level field, an algorithm hyperparameter or a family parameter."""
        for values in (self.algo_params, self.family_params):
            if name in values:
                return values[name]
        if name in run_fields():
            return getattr(self, name)
        raise HtspgError(f"{self.algo}-{self.policy} has no parameter {name!r}")

    def learner(self) -> Any:
        """The algorithm (or peer) object of ``algo`` with ``algo_params``, validated."""
        return build(params_class(self.algo), dict(self.algo_params), f"algorithm {self.algo}")

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        d = asdict(self)
        d["seeds"], d["hidden"] = list(self.seeds), list(self.hidden)
        d["algo_params"] = _jsonable(self.algo_params)
        return d

    def fingerprint(self) -> dict[str, Any]:
        """What a checkpoint must match to be resumed: all but seeds, budget and bookkeeping;
        the rollout backend as it acts (``numpy`` where the compiled path does not apply)."""
        d = self.to_json()
        for key in NOT_FINGERPRINTED:
            d.pop(key)
        d["backend"] = self.rollout_backend()
        return d

    def rollout_backend(self) -> str:
        """The backend that plays this run's trajectories: ``compiled`` when asked for and the
        run has a compiled form (htspg's own trainer, a task with ``step_row``, a linear or
        MLP location, no ``obs_norm``); otherwise ``numpy`` (numba missing aside: then numpy as
        well)."""
        compiled = (
            self.backend == "compiled"
            and not self.obs_norm  # the kernel has no standardizing location
            and trainer_name(self.algo) == "native"
            and self.env in TASKS
            and TASKS[self.env].step_row is not None
        )
        return "compiled" if compiled else "numpy"


def earlier_fingerprint(old: dict[str, Any], new: dict[str, Any]) -> dict[str, Any]:
    """A checkpoint's fingerprint ``old`` with every field added since it was written (absent
    from it, present in ``new``) filled in with the value runs had before the field existed
    (:data:`EARLIER_VALUES`, :data:`EARLIER_ALGO_VALUES`)."""
    filled = {**{k: v for k, v in EARLIER_VALUES.items() if k in new}, **old}
    algo_new, algo_old = new.get("algo_params", {}), old.get("algo_params")
    if isinstance(algo_old, dict):
        earlier = {k: v for k, v in EARLIER_ALGO_VALUES.items() if k in algo_new}
        filled["algo_params"] = {**earlier, **algo_old}
    return filled


def fingerprint_diff(old: dict[str, Any], new: dict[str, Any], prefix: str = "") -> list[str]:
    """The keys where two fingerprints differ, nested ones as ``algo_params.lr``."""
    keys = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            keys.extend(fingerprint_diff(a, b, f"{prefix}{key}."))
        elif a != b:
            keys.append(prefix + key)
    return keys


def _keeps_observation_stats(algo: str) -> bool:
    return bool(getattr(params_class(algo), "updates_observation_stats", False))


def _jsonable(values: dict[str, Any]) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}


def _check_seeds(seeds: tuple[int, ...]) -> None:
    if not seeds:
        raise HtspgError("seeds must name at least one seed")
    if any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise HtspgError(f"seeds {list(seeds)} must be distinct non-negative integers")


def run_fields() -> list[str]:
    """The run-level field names (all but the nested parameters)."""
    return [f.name for f in fields(TrainConfig) if f.name not in NESTED]


def defaults_for(env: str, algo: str, policy: str, tuned: bool = True) -> dict[str, Any]:
    """The task's default values for this (env, algo, policy), before the user's own; a value
    that the algorithm does not take (e.g. a task's η for TRPO) is left out.

    Where the task names a figure, its budget and its tuned values for this (env, algo,
    policy) come on top (``tuned=False``: the task's own defaults only, as tuning needs)."""
    env = canonical_env_name(env)
    task = TASKS[env]
    values = {**task.defaults, **task.algorithm_defaults.get(algo, {})}
    if tuned and task.figure:
        values.update(budget_values(task))
        values.update(tuned_values(task.figure, f"{env}/{algo}-{policy}"))
    known = {*run_fields(), *_algo_names(algo), *_family_names(policy)}
    return {k: v for k, v in values.items() if k in known}


def _algo_names(algo: str) -> list[str]:
    return [p.name for p in params_of(params_class(algo))]


def _family_names(policy: str) -> list[str]:
    return [p.name for p in family_params(policy)]


def make_config(
    env: str, algo: str, policy: str, *, foreign: str = "error", **overrides: Any
) -> TrainConfig:
    """A validated config: field defaults, then the task's defaults, then ``overrides``.

    ``overrides`` are flat: run-level fields, the algorithm's hyperparameters and the family's
    shape parameters by name (nested dicts ``algo_params`` / ``family_params`` are also
    accepted). Values of ``None`` are ignored, so CLI flags left unset fall back. A value
    that belongs to another algorithm or family is an error, or with ``foreign="drop"`` (a
    grid whose point names, say, HT-SPG's β for every algorithm) left out.
    """
    env = canonical_env_name(env)
    check_choice("algorithm", algo, learner_names())
    check_choice("policy family", policy, family_names())
    given = {k: v for k, v in overrides.items() if v is not None}
    given = {
        **given.pop("algo_params", {}),
        **given.pop("family_params", {}),
        **given,
    }
    if foreign == "drop":
        given = {
            k: v for k, v in given.items() if k in _names_of(algo, policy) or k not in _all_names()
        }
    _check_names(algo, policy, given)
    values = {**defaults_for(env, algo, policy), **given}
    # A budget or an evaluation schedule the user gives replaces the default one of the
    # other kind: --iterations 50 alone means 50 iterations, not "or the figure's steps".
    for chosen, alternative in (
        ("iterations", "max_env_steps"),
        ("eval_every", "eval_every_steps"),
    ):
        if chosen in given and alternative not in given:
            values[alternative] = 0
    algo_names, family = _algo_names(algo), _family_names(policy)
    run = {k: v for k, v in values.items() if k in run_fields()}
    for key in ("seeds", "hidden"):
        if key in run:
            run[key] = tuple(run[key])
    algo_params = {p.name: p.default for p in params_of(params_class(algo))}
    algo_params.update({k: v for k, v in values.items() if k in algo_names})
    for p in params_of(params_class(algo)):
        if isinstance(p.default, tuple):
            algo_params[p.name] = tuple(algo_params[p.name])
    family_values = {p.name: p.default for p in family_params(policy)}
    family_values.update({k: v for k, v in values.items() if k in family})
    base = TrainConfig(env=env, algo=algo, policy=policy)
    return replace(base, **run, algo_params=algo_params, family_params=family_values).validate()


def _names_of(algo: str, policy: str) -> set[str]:
    return {*run_fields(), *_algo_names(algo), *_family_names(policy)}


def _all_names() -> set[str]:
    names = {n for a in learner_names() for n in _algo_names(a)}
    return names | {n for f in family_names() for n in _family_names(f)}


def _check_names(algo: str, policy: str, given: dict[str, Any]) -> None:
    """Every name a user gives must belong to the run, the algorithm or the family."""
    allowed = _names_of(algo, policy)
    unknown = sorted(set(given) - allowed)
    if not unknown:
        return
    owners = {
        key: [a for a in learner_names() if key in _algo_names(a)]
        + [f for f in family_names() if key in _family_names(f)]
        for key in unknown
    }
    if all(owners.values()):
        key = unknown[0]
        raise HtspgError(
            f"{key} is a parameter of {', '.join(owners[key])}, not of {algo}-{policy}"
        )
    raise HtspgError(f"unknown config keys {unknown}; allowed: {sorted(allowed)}")


def make_policy(config: TrainConfig, task: BatchedTask) -> Policy:
    """The policy a config describes for ``task``: family, location and scale (with
    ``obs_norm``, the location on standardized observations)."""
    family = make_family(config.policy, **config.family_params)
    location = make_location(config.location, task.obs_dim, task.act_dim, config.hidden)
    if config.obs_norm:
        location = NormalizedLocation(location)
    return Policy(family, location, config.sigma, config.learn_sigma)


def parse_seeds(text: str) -> tuple[int, ...]:
    """Parse ``"0-9"``, ``"0,2,5"``, ``"3"`` or combinations like ``"0-4,10"``."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if not m:
            raise HtspgError(f"seeds {text!r} must look like 0-9, 0,2,5 or 3 (non-negative)")
        lo, hi = int(m.group(1)), int(m.group(2) or m.group(1))
        if hi < lo:
            raise HtspgError(f"seed range {part!r} is empty")
        seeds.extend(range(lo, hi + 1))
    if len(set(seeds)) != len(seeds):
        raise HtspgError(f"seeds {text!r} name a seed twice")
    return tuple(seeds)


__all__ = [
    "NESTED",
    "TrainConfig",
    "defaults_for",
    "make_config",
    "make_policy",
    "parse_seeds",
    "run_fields",
]
