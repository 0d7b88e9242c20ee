"""The configuration of a training run, its validation and its defaults.

Defaults depend on the task, the algorithm and the policy family (SPEC §4: on the 1-D tasks
the scale σ decides most, and gradients scale like 1/σ², so the step size does too). Values
come from :data:`DEFAULTS` — the most specific entry wins — and whatever the user sets on top.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

from htspg.algorithms import ALGORITHMS, PEER_ALGORITHMS
from htspg.distributions import family_names
from htspg.envs import canonical_env_name
from htspg.errors import HtspgError, choice_error


@dataclass(frozen=True)
class TrainConfig:
    """Everything that determines a training run.

    Attributes:
        env: task name (``mario``, ``pmc``, ``pendulum``, ``hopper``) or Gymnasium id.
        algo: algorithm (``htspg``, ``rpg``, ``momentum``, ``storm-pg``, ``trpo``, ``logo``).
        policy: policy family (``gaussian``, ``cauchy``, ``laplace``, ``student-t``,
            ``logistic``, ``gen-gaussian``, ``gumbel``).
        seeds: the seeds; they step together, each with its own random streams.
        iterations: parameter updates per seed.
        batch_size: trajectories per batch (HT-SPG simulates two batches an iteration).
        lr: step size η.
        beta: momentum / tracking parameter β (HT-SPG, momentum).
        gamma: discount factor γ ∈ (0, 1); horizons are Geom(1 - γ^½), mean γ^½/(1-γ^½).
        sigma: the policy scale σ (initial value when learned).
        learn_sigma: learn log σ with the other parameters.
        location: ``linear`` (μ = θᵀ[s, 1]) or ``mlp``.
        hidden: hidden layer sizes of the MLP location.
        nu: degrees of freedom of the Student-t family.
        shape: shape β of the generalized Gaussian family (β < 2: heavier than Gaussian).
        independent_batches: HT-SPG draws the batch at θ_{k-1} independently (ablation).
        eval_every: evaluate the policy every this many iterations (and after the last).
        eval_every_steps: if > 0, evaluate instead whenever a seed's simulated steps cross a
            multiple of this (and after the last iteration).
        eval_episodes: fixed-length evaluation episodes per seed at each evaluation.
        final_eval_episodes: evaluation episodes per seed for the final policy.
        checkpoint_every: checkpoint every this many iterations; 0 means every 30 s of work.
        alpha: STORM-PG's momentum parameter α (1: plain SGD, 0: SARAH).
        initial_batch_size: STORM-PG's initial batch S0 (0: 4 × batch_size).
        horizon: STORM-PG's fixed GPOMDP horizon H (0: round(E[T]) = 198 at γ = 0.99).
        weight_clip: STORM-PG's cap on importance weights (0: no clipping).
        tag: a name for a variant, appended to the run folder (``<algo>-<policy>-<tag>``).
        max_env_steps: stop a seed at the first iteration that brings its simulated
            environment steps to at least this many (0: no step budget, only ``iterations``).
        max_kl: TRPO's and LOGO's trust-region bound on the mean KL of an improvement step.
        delta0: LOGO's initial guidance KL bound δ_0.
        demos: the demonstrations file for LOGO, the BC warm start and the guidance term
            (empty: the packaged Sparse Hopper demonstrations).
        min_batch_steps: TRPO and LOGO keep drawing chunks of ``batch_size`` trajectories an
            iteration until the seed has simulated at least this many steps (0: one chunk).
        bc_warm_start: start from a behaviour-cloning fit of the demonstrations (maximum
            likelihood of the demonstrated actions, full-batch Adam).
        bc_steps: Adam steps of the behaviour-cloning warm start.
        guidance: HT-SPG's initial weight of the discriminator reward −log D(s, a) added to
            the environment reward, decayed by LOGO's δ schedule (0: no guidance term).
    """

    env: str = "mario"
    algo: str = "htspg"
    policy: str = "cauchy"
    seeds: tuple[int, ...] = (0,)
    iterations: int = 300
    batch_size: int = 16
    lr: float = 1e-5
    beta: float = 0.2
    gamma: float = 0.99
    sigma: float = 0.01
    learn_sigma: bool = False
    location: str = "linear"
    hidden: tuple[int, ...] = (64, 64)
    nu: float = 2.0
    shape: float = 1.5
    independent_batches: bool = False
    eval_every: int = 10
    eval_every_steps: int = 0
    eval_episodes: int = 20
    final_eval_episodes: int = 100
    checkpoint_every: int = 0
    alpha: float = 0.9
    initial_batch_size: int = 0
    horizon: int = 0
    weight_clip: float = 0.0
    max_env_steps: int = 0
    max_kl: float = 0.01
    delta0: float = 0.01
    demos: str = ""
    min_batch_steps: int = 0
    bc_warm_start: bool = False
    bc_steps: int = 300
    guidance: float = 0.0
    tag: str = ""

    def validate(self) -> TrainConfig:
        """Check every value; raise :class:`HtspgError` naming the first bad one."""
        if self.algo not in ALGORITHMS and self.algo not in PEER_ALGORITHMS:
            raise choice_error("algorithm", self.algo, [*ALGORITHMS, *PEER_ALGORITHMS])
        if self.policy not in family_names():
            raise choice_error("policy family", self.policy, family_names())
        if self.algo in PEER_ALGORITHMS:  # SB3's agents, run to a step budget
            if self.algo == "sb3-sac" and self.policy != "gaussian":
                raise HtspgError(
                    f"sb3-sac has a (tanh-squashed) Gaussian policy only, not {self.policy!r}; "
                    "sb3-ppo takes every family"
                )
            if isinstance(self.max_env_steps, bool) or not (
                isinstance(self.max_env_steps, int) and self.max_env_steps >= 1
            ):
                raise HtspgError(f"{self.algo} needs a step budget: max_env_steps >= 1")
        if self.location not in ("linear", "mlp"):
            raise choice_error("location", self.location, ["linear", "mlp"])
        if not self.seeds:
            raise HtspgError("seeds must name at least one seed")
        if any(s < 0 for s in self.seeds) or len(set(self.seeds)) != len(self.seeds):
            raise HtspgError(f"seeds {list(self.seeds)} must be distinct non-negative integers")
        for name in (
            "iterations",
            "batch_size",
            "eval_every",
            "eval_episodes",
            "final_eval_episodes",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, int) and value >= 1):
                raise HtspgError(f"{name}={value} must be an integer >= 1")
        for name in (
            "checkpoint_every",
            "max_env_steps",
            "initial_batch_size",
            "horizon",
            "eval_every_steps",
            "min_batch_steps",
            "bc_steps",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, int) and value >= 0):
                raise HtspgError(f"{name}={value} must be an integer >= 0")
        _positive("lr", self.lr)
        _positive("sigma", self.sigma)
        _positive("nu", self.nu)
        _positive("shape", self.shape)
        _positive("max_kl", self.max_kl)
        _positive("delta0", self.delta0)
        if not (math.isfinite(self.guidance) and self.guidance >= 0):
            raise HtspgError(f"guidance={self.guidance} must be >= 0 (0: no guidance term)")
        if self.guidance and self.algo != "htspg":
            raise HtspgError("guidance applies to algo htspg only (LOGO has its own δ_0)")
        if self.demos and not Path(self.demos).is_file():
            raise HtspgError(f"demonstrations file {self.demos} does not exist")
        if not (0.0 < self.gamma < 1.0):
            raise HtspgError(f"gamma={self.gamma} must lie in the open interval (0, 1)")
        if not (0.0 < self.beta <= 1.0):
            raise HtspgError(f"beta={self.beta} must lie in (0, 1]")
        if not (0.0 <= self.alpha <= 1.0):
            raise HtspgError(f"alpha={self.alpha} must lie in [0, 1]")
        if not (math.isfinite(self.weight_clip) and self.weight_clip >= 0):
            raise HtspgError(f"weight_clip={self.weight_clip} must be >= 0 (0: no clipping)")
        if not re.fullmatch(r"[A-Za-z0-9_.=+-]*", self.tag):
            raise HtspgError(f"tag {self.tag!r} may hold only letters, digits and _.=+-")
        if any(h < 1 for h in self.hidden):
            raise HtspgError(f"hidden={list(self.hidden)} must be positive layer sizes")
        return self

    def family_params(self) -> dict[str, float]:
        """Shape parameters of the chosen family."""
        return {"student-t": {"nu": self.nu}, "gen-gaussian": {"beta": self.shape}}.get(
            self.policy, {}
        )

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        d = asdict(self)
        d["seeds"], d["hidden"] = list(self.seeds), list(self.hidden)
        return d

    def fingerprint(self) -> dict[str, Any]:
        """What a checkpoint must match to be resumed: all but seeds, budget and bookkeeping."""
        d = self.to_json()
        for key in ("seeds", "iterations", "checkpoint_every", "max_env_steps"):
            d.pop(key)
        return d


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise HtspgError(f"{name}={value} must be a finite number > 0")


#: Defaults by (env, algo, policy); ``None`` matches anything. Later, more specific entries win.
#: The step sizes were tuned on seeds 100–104, never on the reported seeds 0–9
#: (``benchmarks/tune_defaults.py`` reproduces the choice).
DEFAULTS: list[tuple[tuple[str | None, str | None, str | None], dict[str, Any]]] = [
    (("mario", None, None), {"sigma": 0.01, "batch_size": 16, "iterations": 300, "lr": 1e-5}),
    (("pmc", None, None), {"sigma": 0.5, "batch_size": 8, "iterations": 300, "lr": 2e-5}),
    (
        ("pendulum", None, None),
        {"sigma": 0.5, "batch_size": 16, "iterations": 200, "lr": 1e-3, "location": "mlp"},
    ),
    # Hopper: an MLP 64-64 location (SPEC §2); TRPO and LOGO as in LOGO's code: a learned
    # state-independent log-scale starting at σ = 1, and up to 20 000 steps an iteration
    # (20 episodes of at most 1000 steps).
    (("hopper", None, None), {"location": "mlp"}),
    (("hopper", "trpo", None), {"learn_sigma": True, "sigma": 1.0, "batch_size": 20}),
    (("hopper", "logo", None), {"learn_sigma": True, "sigma": 1.0, "batch_size": 20}),
]


def defaults_for(env: str, algo: str, policy: str) -> dict[str, Any]:
    """The default values for this (env, algo, policy), before the user's own."""
    merged: dict[str, Any] = {}
    for (e, a, p), values in DEFAULTS:
        if e in (None, env) and a in (None, algo) and p in (None, policy):
            merged.update(values)
    return merged


def make_config(env: str, algo: str, policy: str, **overrides: Any) -> TrainConfig:
    """A validated config: class defaults, then :data:`DEFAULTS`, then ``overrides``.

    ``overrides`` whose value is ``None`` are ignored, so CLI flags left unset fall back.
    """
    env = canonical_env_name(env)
    if algo not in ALGORITHMS and algo not in PEER_ALGORITHMS:
        raise choice_error("algorithm", algo, [*ALGORITHMS, *PEER_ALGORITHMS])
    if policy not in family_names():
        raise choice_error("policy family", policy, family_names())
    known = {f.name for f in fields(TrainConfig)}
    unknown = set(overrides) - known
    if unknown:
        raise HtspgError(f"unknown config keys {sorted(unknown)}; allowed: {sorted(known)}")
    values = defaults_for(env, algo, policy)
    values.update({k: v for k, v in overrides.items() if v is not None})
    for key in ("seeds", "hidden"):
        if key in values:
            values[key] = tuple(values[key])
    return replace(TrainConfig(env=env, algo=algo, policy=policy), **values).validate()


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


__all__ = ["DEFAULTS", "TrainConfig", "defaults_for", "make_config", "parse_seeds"]
