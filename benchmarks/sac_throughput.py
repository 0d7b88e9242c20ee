"""SAC throughput: SB3's torch SAC against SBX's JAX SAC, Gaussian and Cauchy, in one run.

    nice -n 5 .venv/bin/python benchmarks/sac_throughput.py

Measures environment steps per second of ``learn`` (one gradient step per environment step,
SAC's default) on Sparse Pendulum (``htspg/SparsePendulum-v0``, one environment), for

- SB3's SAC with its ``MlpPolicy`` (Gaussian) and ``htspg.sb3.HeavyTailedSACPolicy`` (Cauchy),
- SBX's SAC with its ``MlpPolicy`` (Gaussian) and ``htspg.sbx.HeavyTailedSACPolicy`` (Cauchy),

with 64-64 and 256-256 networks (actor and critics), batch 256, on one thread: torch's
``set_num_threads(1)`` and XLA's ``--xla_cpu_multi_thread_eigen=false
intra_op_parallelism_threads=1`` (set before JAX starts; ``--xla-threads default`` leaves XLA
its own choice, to measure what the flag changes). Every model first learns
``learning_starts + warmup`` steps, which includes SBX's JIT compilation of its update; the
timed steps come after, so **JIT compile time is excluded** (it is printed separately, as the
extra time SBX's first training steps take over its later ones). The configurations take turns
in ``--rounds`` rounds of ``--steps`` steps each, so that all see the same machine load; the
median rate over rounds is reported, with the 1-minute load average before and after, and the
ratio SBX / SB3 for each family and network.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from dataclasses import dataclass, field
from typing import Any

from htspg.threads import ONE_XLA_THREAD  # imports nothing of JAX's: set before JAX starts


def _parse() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=500, help="timed steps per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=200, help="steps after learning_starts")
    parser.add_argument("--learning-starts", type=int, default=256)
    parser.add_argument("--nets", default="64,256", help="hidden widths (two layers each)")
    parser.add_argument("--xla-threads", choices=["one", "default"], default="one")
    return parser.parse_args()


ARGS = _parse()
os.environ.setdefault("OMP_NUM_THREADS", "1")
if ARGS.xla_threads == "one":
    os.environ["XLA_FLAGS"] = ONE_XLA_THREAD

import gymnasium as gym  # noqa: E402
import sbx  # noqa: E402
import stable_baselines3 as sb3  # noqa: E402
import torch  # noqa: E402

import htspg  # noqa: E402, F401  (registers the environments)
from htspg.sb3 import HeavyTailedSACPolicy as SB3HeavyTailed  # noqa: E402
from htspg.sbx import HeavyTailedSACPolicy as SBXHeavyTailed  # noqa: E402

ENV_ID = "htspg/SparsePendulum-v0"


@dataclass
class Config:
    """One library, family and network, with its model and its timed rates."""

    library: str
    family: str
    width: int
    model: Any = None
    warmup_seconds: float = 0.0
    rates: list[float] = field(default_factory=list)

    @property
    def label(self) -> str:
        return f"{self.library} {self.family:<8} {self.width}-{self.width}"

    def build(self) -> None:
        """The model, then ``learning_starts + warmup`` steps (SBX compiles here)."""
        net = {"net_arch": [self.width, self.width]}
        policy: Any
        if self.family == "gaussian":
            policy, kwargs = "MlpPolicy", net
        else:
            policy = SB3HeavyTailed if self.library == "sb3" else SBXHeavyTailed
            kwargs = {**net, "family": self.family}
        common = {"learning_starts": ARGS.learning_starts, "seed": 0, "policy_kwargs": kwargs}
        env = gym.make(ENV_ID)
        if self.library == "sb3":
            self.model = sb3.SAC(policy, env, device="cpu", **common)
        else:
            self.model = sbx.SAC(policy, env, **common)
        start = time.perf_counter()
        self.model.learn(ARGS.learning_starts + ARGS.warmup)
        self.warmup_seconds = time.perf_counter() - start

    def timed_round(self) -> None:
        """``--steps`` more steps, timed."""
        start = time.perf_counter()
        self.model.learn(ARGS.steps, reset_num_timesteps=False)
        self.rates.append(ARGS.steps / (time.perf_counter() - start))

    @property
    def rate(self) -> float:
        return statistics.median(self.rates)

    @property
    def compile_seconds(self) -> float:
        """The warm-up's time beyond what its training steps take at the timed rate (the
        steps before learning_starts, which train nothing, are counted at that rate too)."""
        return self.warmup_seconds - (ARGS.learning_starts + ARGS.warmup) / self.rate


def main() -> None:
    """Build, warm up and time every configuration in turns; print rates and ratios."""
    torch.set_num_threads(1)
    widths = [int(w) for w in ARGS.nets.split(",")]
    configs = [
        Config(library, family, width)
        for width in widths
        for family in ("gaussian", "cauchy")
        for library in ("sb3", "sbx")
    ]
    load_before = os.getloadavg()[0]
    for config in configs:
        config.build()
    for _ in range(ARGS.rounds):
        for config in configs:
            config.timed_round()
    load_after = os.getloadavg()[0]
    print(
        f"{ENV_ID}, batch 256, 1 gradient step a step, {ARGS.rounds} rounds of {ARGS.steps} "
        f"timed steps; XLA threads: {ARGS.xla_threads}; torch threads: "
        f"{torch.get_num_threads()}; load average (1 min) {load_before:.1f} before, "
        f"{load_after:.1f} after"
    )
    print("JIT compile time excluded from the rates (warm-up first).")
    for config in configs:
        rounds = ", ".join(f"{r:.0f}" for r in config.rates)
        print(
            f"  {config.label}: {config.rate:6.1f} env-steps/s  (rounds {rounds}; "
            f"warm-up overhead {config.compile_seconds:5.1f} s)"
        )
    for width in widths:
        for family in ("gaussian", "cauchy"):
            rates = {c.library: c.rate for c in configs if (c.width, c.family) == (width, family)}
            print(f"  SBX / SB3, {family:<8} {width}-{width}: {rates['sbx'] / rates['sb3']:.2f}x")


if __name__ == "__main__":
    main()
