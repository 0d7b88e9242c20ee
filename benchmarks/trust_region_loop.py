"""Where the time of a TRPO / LOGO iteration on Sparse Hopper goes, per policy family, in one run.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/trust_region_loop.py
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/trust_region_loop.py --algos logo \
        --families student-t

Each (algorithm, family) runs ``--iterations`` iterations (after one warm-up iteration) from
its initial parameters with ``hopper-heavy-tailed``'s settings: chunks of 5 episodes until a
seed has 5000 steps, a learned log-scale from σ = 1, an MLP 64-64 location. The phases are
timed by wrapping the library's functions (nothing in the library changes):

- simulator: ``mujoco.mj_step`` (``frame_skip`` physics steps per environment step);
- rest of the rollout: the policy's action, state copies, reward and health checks;
- GAE and value: advantages, the value networks' L-BFGS fits;
- trust region: the surrogate gradient, conjugate gradient with Fisher-vector products and
  the line search; its KL evaluations are shown on their own (a quadrature for Student-t);
- discriminator: LOGO's guidance reward and discriminator step.

The reference, measured in the same run and alternated with the loops: bare Gymnasium
Hopper-v5 stepped with random actions. The loop's steps/s against it is the ratio printed.
"""

from __future__ import annotations

import argparse
import os
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import SimpleNamespace
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from hopper_throughput import BareGymnasium  # noqa: E402  (this folder: the same reference)

import htspg.algorithms.trpo as trpo_module  # noqa: E402
import htspg.trust_region as trust_region  # noqa: E402
from htspg.advantages import ValueFunction  # noqa: E402
from htspg.algorithms import Sampler  # noqa: E402
from htspg.algorithms.trpo import TRPO  # noqa: E402
from htspg.guidance import Guidance  # noqa: E402
from htspg.runs.config import make_config  # noqa: E402
from htspg.runs.native import build  # noqa: E402

PHASES = ("simulator", "rollout, rest", "GAE and value fits", "trust region", "of which KL",
          "discriminator")  # fmt: skip


class Timers:
    """Seconds spent per phase, accumulated by wrapped functions."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)

    def wrap(self, phase: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        """``fn`` with its time added to ``phase``."""

        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds[phase] += time.perf_counter() - start

        return timed


@contextmanager
def patched(target: Any, name: str, value: Any) -> Iterator[None]:
    """``target.name`` replaced by ``value`` for the duration."""
    old = getattr(target, name)
    setattr(target, name, value)
    try:
        yield
    finally:
        setattr(target, name, old)


class Loop:
    """One (algorithm, family) on Sparse Hopper, one seed, its phases timed."""

    def __init__(self, algo: str, family: str, seed: int = 0) -> None:
        config = make_config(
            "hopper", algo, family, seeds=(seed,), batch_size=5, min_batch_steps=5000
        )
        comp = build(config)
        self.timers = Timers()
        task = comp.task
        mujoco = task._mujoco  # noqa: SLF001  (the benchmark times the simulator call itself)
        task._mujoco = SimpleNamespace(  # noqa: SLF001
            **{k: getattr(mujoco, k) for k in ("mj_setState", "mj_getState", "mj_resetData")},
            mj_step=self.timers.wrap("simulator", mujoco.mj_step),
        )
        rng = np.random.default_rng(seed)
        theta0 = comp.policy.initial_params(rng)[None]
        self.algorithm = comp.algorithm
        self.state = self.algorithm.initial_state(theta0)
        self.sampler = Sampler(
            task, comp.policy, [rng], config.batch_size, config.gamma, comp.demonstrations
        )
        self.label = f"{algo} {family}"

    def run(self, iterations: int) -> tuple[int, float]:
        """``iterations`` iterations; their env steps and seconds (phases in ``timers``)."""
        phases = [
            (Sampler, "sample", "rollout"),
            (TRPO, "advantages", "GAE and value fits"),
            (ValueFunction, "fit", "GAE and value fits"),
            (trpo_module, "trust_region_step", "trust region"),
            (trust_region, "mean_kl", "of which KL"),
            (Guidance, "reward", "discriminator"),
            (Guidance, "train_discriminator", "discriminator"),
        ]
        wraps = [(owner, name, self.timers.wrap(phase, getattr(owner, name)))
                 for owner, name, phase in phases]  # fmt: skip
        steps, start = 0, time.perf_counter()
        with _all_patched(wraps):
            for _ in range(iterations):
                self.state, stats = self.algorithm.iterate(self.state, self.sampler)
                steps += int(stats.env_steps.sum())
        return steps, time.perf_counter() - start


@contextmanager
def _all_patched(wraps: list[tuple[Any, str, Any]]) -> Iterator[None]:
    if not wraps:
        yield
        return
    target, name, value = wraps[0]
    with patched(target, name, value), _all_patched(wraps[1:]):
        yield


def report(loop: Loop, steps: int, seconds: float, iterations: int, bare: float) -> None:
    """One loop's line: s/iteration, steps/s, ratio to bare Gymnasium, and the phase shares."""
    sec = dict(loop.timers.seconds)
    sec["rollout, rest"] = sec.pop("rollout", 0.0) - sec.get("simulator", 0.0)
    shares = "  ".join(f"{100 * sec.get(p, 0.0) / seconds:5.1f}" for p in PHASES)
    rate = steps / seconds
    print(
        f"{loop.label:<18} {seconds / iterations:6.2f} {rate:8.0f} {rate / bare:6.0%}   {shares}"
    )


def main() -> None:
    """Time each (algorithm, family) and print the phase shares and the ratio."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--algos", default="trpo,logo")
    parser.add_argument("--families", default="gaussian,cauchy,student-t")
    parser.add_argument("--iterations", type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"{'loop':<18} {'s/iter':>6} {'steps/s':>8} {'ratio':>6}   % of the iteration: "
          + " | ".join(PHASES))  # fmt: skip
    bare_rates = []
    for algo in args.algos.split(","):
        for family in args.families.split(","):
            loop = Loop(algo, family)
            loop.run(1)  # warm-up: imports, the networks' first allocations, quadrature rules
            loop.timers.seconds.clear()
            steps, seconds = BareGymnasium().run(5.0)
            bare_rates.append(steps / seconds)
            steps, seconds = loop.run(args.iterations)
            report(loop, steps, seconds, args.iterations, bare_rates[-1])
    print(f"bare gymnasium Hopper-v5, random actions: {np.mean(bare_rates):.0f} steps/s "
          "(the ratio's reference, measured before each loop)")  # fmt: skip


if __name__ == "__main__":
    main()
