"""Throughput of the training loop on 1D Mario, against a naive per-step loop, in one run.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/throughput.py

Measures environment steps simulated per second (all batches counted) of HT-SPG (Cauchy,
σ = 0.01, the task's default step size) over full training runs, for B = 16 × 10 seeds
stepped together and for B = 256 × 1 seed; then the same algorithm written the way a typical
paper script is — a Python loop over trajectories and steps, one Gymnasium ``step`` per action
(with the score in numpy, so the reference is a fast naive loop) — and prints the ratios.
Single core: torch and BLAS use one thread.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

import htspg  # noqa: E402, F401  (registers the environments)
from htspg.algorithms import Sampler  # noqa: E402
from htspg.runs.config import make_config  # noqa: E402
from htspg.runs.native import build  # noqa: E402


def batched(batch_size: int, seeds: int, iterations: int) -> tuple[int, float]:
    """Env steps and seconds of ``iterations`` HT-SPG iterations through the library."""
    config = make_config(
        "mario", "htspg", "cauchy", seeds=tuple(range(seeds)), batch_size=batch_size
    )
    comp = build(config)
    rngs = [np.random.default_rng(s) for s in range(seeds)]
    theta0 = np.stack([comp.policy.initial_params(r) for r in rngs])
    state = comp.algorithm.initial_state(theta0)
    sampler = Sampler(comp.task, comp.policy, rngs, batch_size, config.gamma)
    steps, start = 0, time.perf_counter()
    for _ in range(iterations):
        state, stats = comp.algorithm.iterate(state, sampler)
        steps += int(stats.env_steps.sum())
    return steps, time.perf_counter() - start


def naive(batch_size: int, seconds: float) -> tuple[int, float]:
    """The same HT-SPG one action at a time: a Gymnasium ``step`` per action, the Cauchy
    score computed per step in numpy (no torch overhead: a fast naive loop)."""
    config = make_config("mario", "htspg", "cauchy")
    env = gym.make("htspg/Mario1D-v0").unwrapped
    rng = np.random.default_rng(0)
    sqrt_gamma, sigma = np.sqrt(config.gamma), config.sigma

    def estimate(theta: np.ndarray, horizons: np.ndarray, noises: list) -> tuple:
        grad, steps = np.zeros(2), 0
        for horizon, noise in zip(horizons, noises, strict=True):
            obs, _ = env.reset(seed=0)
            score = np.zeros(2)
            for t in range(horizon + 1):
                phi = np.array([float(obs[0]), 1.0])
                z = noise[t]
                action = theta @ phi + sigma * z
                score += 2.0 * z / (sigma * (1.0 + z * z)) * phi  # ∇θ log Cauchy(a; θᵀφ, σ)
                obs, r, term, _, _ = env.step(np.array([action], dtype=np.float32))
                grad += sqrt_gamma**t * r * score
                steps += 1
                if term:
                    break
        return grad / len(horizons), steps

    theta = theta_prev = tracking = np.zeros(2)
    total, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        horizons = rng.geometric(1 - sqrt_gamma, batch_size) - 1
        noises = [rng.standard_cauchy(h + 1) for h in horizons]
        now, n1 = estimate(theta, horizons, noises)
        prev, n2 = estimate(theta_prev, horizons, noises)
        beta = config.beta
        tracking = (1 - beta) * tracking + beta * now + (1 - beta) * (now - prev)
        theta_prev, theta = theta, theta + config.lr * tracking
        total += n1 + n2
    return total, time.perf_counter() - start


def main() -> None:
    """Run the three measurements and print steps/s and ratios."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--iterations", type=int, default=300)
    parser.add_argument("--naive-seconds", type=float, default=20.0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = []
    for label, b, s in (("B=16 x 10 seeds", 16, 10), ("B=256 x 1 seed", 256, 1)):
        steps, dt = batched(b, s, args.iterations)
        rows.append((f"htspg training loop, {label}", steps, dt))
    steps, dt = naive(16, args.naive_seconds)
    rows.append(("naive per-step loop, B=16 (reference)", steps, dt))
    ref = rows[-1][1] / rows[-1][2]
    print(f"{'measurement':<46} {'env steps':>11} {'seconds':>8} {'steps/s':>11} {'x naive':>8}")
    for label, steps, dt in rows:
        rate = steps / dt
        print(f"{label:<46} {steps:>11d} {dt:>8.2f} {rate:>11.3g} {rate / ref:>8.1f}")


if __name__ == "__main__":
    main()
