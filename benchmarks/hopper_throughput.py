"""Throughput of the training loop on Sparse Hopper against bare Gymnasium Hopper-v5, in one run.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/hopper_throughput.py

Measures environment steps simulated per second of

- the training loop: RPG iterations through the library (batched rollout of B copies with an
  MLP 64-64 Cauchy policy with learned log-scale, then the eq. 9 gradient by one autograd pass
  and the parameter update), all steps counted;
- the reference: ``gymnasium.make("Hopper-v5")`` stepped with ``action_space.sample()``
  actions, reset on termination or truncation (no policy, no learning);

alternating the two in rounds so that both see the same machine load, and prints the ratio
(the bar: the training loop reaches at least 70% of the reference). It also times
MuJoCo's ``mj_step`` inside the training loop (Hopper-v5 integrates with RK4, four substeps an
environment step): the rate the loop would reach if everything but the physics took no time,
and so how much any change to htspg's own code could still gain. Single core: torch and BLAS
use one thread.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/hopper_throughput.py --count runs/reproduce

``--count DIR ...`` adds the environment steps the finished runs under each folder simulated
(training, and every evaluation episode of both modes, from their progress.csv, summary.json
and config.json) and the hours that many steps take at the physics-only rate on 2 cores: the
floor under those runs' wall time on this machine.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

import htspg  # noqa: E402, F401  (registers the environments)
from htspg.algorithms import RPG, Sampler  # noqa: E402
from htspg.distributions import make_family  # noqa: E402
from htspg.envs import make_task  # noqa: E402
from htspg.policies import MLPLocation, Policy  # noqa: E402


class TrainingLoop:
    """RPG on Sparse Hopper with an MLP Cauchy policy, B trajectories per iteration."""

    def __init__(self, batch_size: int, seed: int = 0) -> None:
        task = make_task("hopper")
        location = MLPLocation(task.obs_dim, task.act_dim, (64, 64))
        self.policy = Policy(make_family("cauchy"), location, 0.3, learn_scale=True)
        rng = np.random.default_rng(seed)
        self.state = {"theta": self.policy.initial_params(rng)[None]}
        self.sampler = Sampler(task, self.policy, [rng], batch_size, 0.99)
        self.algo = RPG(lr=1e-5)

    def run(self, seconds: float) -> tuple[int, float]:
        """Iterate for about ``seconds``; return env steps and elapsed time."""
        steps, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            self.state, stats = self.algo.iterate(self.state, self.sampler)
            steps += int(stats.env_steps.sum())
        return steps, time.perf_counter() - start


class PhysicsClock:
    """Times every ``mujoco.mj_step`` call while it is installed (the task looks the function
    up on the module at each step, so the wrapper sees all of them)."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._step = mujoco.mj_step

    def __enter__(self) -> PhysicsClock:
        step, clock = self._step, time.perf_counter

        def timed(*args: object) -> None:
            start = clock()
            step(*args)
            self.seconds += clock() - start

        mujoco.mj_step = timed
        return self

    def __exit__(self, *exc: object) -> None:
        mujoco.mj_step = self._step


def simulated_steps(folder: Path) -> tuple[int, int, float]:
    """(seed-runs, environment steps, worker-seconds) of the finished runs under ``folder``:
    training steps plus every evaluation episode's length, in both modes."""
    runs = steps = 0
    wall = 0.0
    for summary_path in sorted(folder.rglob("summary.json")):
        seed = summary_path.parent
        summary = json.loads(summary_path.read_text())
        per_eval = json.loads((seed / "config.json").read_text()).get("eval_episodes", 0)
        evaluated = 0.0
        with open(seed / "progress.csv", newline="") as f:
            for row in csv.DictReader(f):
                for key in ("eval_episode_length", "eval_det_episode_length"):
                    evaluated += float(row.get(key) or 0.0) * per_eval
        finals = summary.get("final_episode_length", 0.0) + summary.get(
            "final_det_episode_length", 0.0
        )
        evaluated += finals * summary.get("final_eval_episodes", 0)
        runs, steps = runs + 1, steps + summary["env_steps"] + round(evaluated)
        wall += summary.get("wall_s", 0.0)
    return runs, steps, wall


class BareGymnasium:
    """``gymnasium.make("Hopper-v5")`` with random actions."""

    def __init__(self, seed: int = 0) -> None:
        self.env = gym.make("Hopper-v5")
        self.env.reset(seed=seed)
        self.env.action_space.seed(seed)

    def run(self, seconds: float) -> tuple[int, float]:
        """Step for about ``seconds``; return env steps and elapsed time."""
        env, steps, start = self.env, 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            for _ in range(100):
                _, _, terminated, truncated, _ = env.step(env.action_space.sample())
                if terminated or truncated:
                    env.reset()
            steps += 100
        return steps, time.perf_counter() - start


def main() -> None:
    """Alternate the two measurements for a few rounds and print steps/s and the ratio."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--batch-size", type=int, default=16, help="trajectories per iteration")
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--seconds", type=float, default=10.0, help="per measurement per round")
    parser.add_argument(
        "--count", type=Path, nargs="*", default=[], metavar="DIR",
        help="run folders whose simulated steps to add up and put at the physics-only rate",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    loop, bare = TrainingLoop(args.batch_size), BareGymnasium()
    loop.run(1.0)  # warm-up: imports, first allocations
    bare.run(1.0)
    totals = {"loop": [0, 0.0], "bare": [0, 0.0], "physics": [0, 0.0]}
    for _ in range(args.rounds):
        with PhysicsClock() as physics:
            steps, dt = loop.run(args.seconds)
        totals["loop"][0] += steps
        totals["loop"][1] += dt
        totals["physics"][0] += steps
        totals["physics"][1] += physics.seconds
        steps, dt = bare.run(args.seconds)
        totals["bare"][0] += steps
        totals["bare"][1] += dt
    rate = {name: steps / dt for name, (steps, dt) in totals.items()}
    labels = {
        "loop": f"training loop (RPG, MLP Cauchy, B={args.batch_size})",
        "bare": "bare gymnasium Hopper-v5, random actions",
        "physics": "  of which inside mujoco.mj_step (4 RK4 substeps)",
    }
    print(f"{'measurement':<50} {'env steps':>10} {'seconds':>8} {'steps/s':>9}")
    for name, (steps, dt) in totals.items():
        print(f"{labels[name]:<50} {steps:>10d} {dt:>8.1f} {rate[name]:>9.0f}")
    print(f"ratio training loop / bare gymnasium: {rate['loop'] / rate['bare']:.0%} (bar: 70%)")
    share = totals["physics"][1] / totals["loop"][1]
    print(f"share of the loop's time in mj_step: {share:.0%} (the rest is all htspg could gain)")
    for folder in args.count:
        runs, steps, wall = simulated_steps(folder)
        floor = steps / rate["physics"] / 2 / 3600
        print(
            f"{folder}: {runs} seed-runs, {steps / 1e6:.1f}M steps simulated, "
            f"{wall:.0f} worker-s; at the physics-only rate on 2 cores: {floor:.2f} h"
        )


if __name__ == "__main__":
    main()
