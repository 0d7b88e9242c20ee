"""Env steps per second of the native vector env against Gymnasium's ``SyncVectorEnv``.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/vector_env.py

For each 1-D task with a vector entry point and each ``num_envs`` (8, 64, 256), steps
``gym.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point")`` (one batched
``task.step`` a step) and ``gym.make_vec(..., vectorization_mode="sync")`` (one Gymnasium env
per copy, behind ``TimeLimit`` and the other wrappers of ``gym.make``) with the same uniformly
random actions, default autoreset (``NEXT_STEP``), alternating the two in rounds so that both
see the same machine load, and prints steps/s and the ratio. Actions are drawn beforehand, so
neither side pays for them. Single core.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

from htspg.envs import ENV_IDS  # noqa: E402

NUM_ENVS = (8, 64, 256)
#: actions drawn in advance and cycled through
ACTION_BATCHES = 64


def native_ids() -> list[str]:
    """The htspg ids registered with a vector entry point."""
    return [i for i in ENV_IDS.values() if gym.spec(i).vector_entry_point is not None]


class Stepper:
    """One vector env stepped with pre-drawn random actions."""

    def __init__(self, env_id: str, num_envs: int, mode: str, seed: int = 0) -> None:
        self.env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode=mode)
        self.env.reset(seed=seed)
        space = self.env.action_space
        rng = np.random.default_rng(seed)
        actions = rng.uniform(space.low, space.high, (ACTION_BATCHES, *space.shape))
        self.actions = actions.astype(np.float32)
        self.num_envs, self.k = num_envs, 0

    def run(self, seconds: float) -> tuple[int, float]:
        """Step for about ``seconds``; env steps (copies × vector steps) and elapsed time."""
        steps, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            for _ in range(8):
                self.env.step(self.actions[self.k % ACTION_BATCHES])
                self.k += 1
            steps += 8 * self.num_envs
        return steps, time.perf_counter() - start


def measure(env_id: str, num_envs: int, rounds: int, seconds: float) -> dict[str, float]:
    """Steps/s of both envs, alternated over ``rounds`` rounds of ``seconds`` each."""
    steppers = {m: Stepper(env_id, num_envs, m) for m in ("vector_entry_point", "sync")}
    totals = {m: [0, 0.0] for m in steppers}
    for _ in range(rounds):
        for mode, stepper in steppers.items():
            steps, dt = stepper.run(seconds)
            totals[mode][0] += steps
            totals[mode][1] += dt
    return {m: steps / dt for m, (steps, dt) in totals.items()}


def main() -> None:
    """Measure every (task, num_envs) and print a table with the ratios."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", action="append", help="a Gymnasium id (default: all native)")
    parser.add_argument("--num-envs", type=int, action="append", help="default: 8, 64, 256")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=1.0, help="per round and env")
    args = parser.parse_args()
    header = f"{'env':<34} {'num_envs':>8} {'native steps/s':>15} {'sync steps/s':>13} {'ratio':>7}"
    print(header)
    for env_id in args.env or native_ids():
        for n in args.num_envs or NUM_ENVS:
            rate = measure(env_id, n, args.rounds, args.seconds)
            native, sync = rate["vector_entry_point"], rate["sync"]
            print(f"{env_id:<34} {n:>8d} {native:>15.3g} {sync:>13.3g} {native / sync:>7.0f}")


if __name__ == "__main__":
    main()
