"""How closely htspg's batched MountainCarContinuous follows Gymnasium's own.

    OMP_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python benchmarks/mcc_parity.py [--episodes 300]

Plays the same seeds and the same actions through ``htspg/MountainCarContinuous-v0`` and
Gymnasium's ``MountainCarContinuous-v0``, each keeping its own state, under two action streams
(the parity test's velocity pump with noise, which reaches the flag, and uniform random actions
in [−1, 1], which mostly run to the 999-step limit), and prints the largest difference of the
states over all steps and the steps where termination or truncation differ. The dynamics are
the same equations; the two round differently (Gymnasium steps in float64 from a float32
state and stores float32; the batched task does the same arithmetic in numpy), so the states
agree to float32 rounding, not bit for bit.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import htspg  # noqa: E402, F401  (registers the htspg ids)
from htspg.envs.gym_mountain_car import GYMNASIUM_ID, GymMountainCar  # noqa: E402


def pump(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Push along the velocity, with noise (tests/envs/test_gym_mountain_car.py's policy)."""
    push = np.sign(obs[1]) if obs[1] != 0 else 1.0
    return np.array([push + rng.normal(0.0, 0.5)], np.float32).clip(-1.0, 1.0)


def uniform(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A uniformly random push in [−1, 1]."""
    return rng.uniform(-1.0, 1.0, 1).astype(np.float32)


def compare(
    policy: Callable[[np.ndarray, np.random.Generator], np.ndarray], episodes: int
) -> tuple[int, float, int]:
    """(steps, largest state difference, steps whose episode ends differ)."""
    steps, worst, mismatches = 0, 0.0, 0
    for seed in range(episodes):
        ours, ref = gym.make(GymMountainCar.env_id), gym.make(GYMNASIUM_ID)
        obs, _ = ours.reset(seed=seed)
        ref_obs, _ = ref.reset(seed=seed)
        rng = np.random.default_rng(seed + 100)
        while True:
            action = policy(ref_obs, rng)
            obs, _, term, trunc, _ = ours.step(action)
            ref_obs, _, ref_term, ref_trunc, _ = ref.step(action)
            steps += 1
            worst = max(worst, float(np.max(np.abs(obs - ref_obs))))
            mismatches += (term, trunc) != (ref_term, ref_trunc)
            if term or trunc or ref_term or ref_trunc:
                break
    return steps, worst, mismatches


def main() -> None:
    """Print both comparisons."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=300)
    args = parser.parse_args()
    for name, policy in (("pump", pump), ("uniform", uniform)):
        steps, worst, mismatches = compare(policy, args.episodes)
        print(
            f"{name}: {args.episodes} episodes, {steps} steps; largest state difference "
            f"{worst:.2g}; steps whose termination or truncation differ: {mismatches}"
        )


if __name__ == "__main__":
    main()
