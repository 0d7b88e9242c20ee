"""ball_in_cup-catch: the normalization floor (random and zero actions) and the batched task's
speed against Shimmy's env, in one run.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/ball_in_cup.py

Floor: 20 episodes of 1000 steps each for two policies that learn nothing — actions drawn
uniformly from [-1, 1]² at every step, and the zero action — played by the batched task from
the states Shimmy's ``reset(seed=k)`` starts from, k = 0…19 (``dm_control_rng``), the random
actions of episode k from ``numpy.random.default_rng(k)``. The batched task replays
dm_control's step bit for bit (tests/envs/test_ball_in_cup.py), so these are the returns
Shimmy's env gives for those seeds and actions. An episode's return is its number of steps
with the ball in the cup (dm_control's reward); the success measure is that over 1000.

Speed: environment steps per second, random actions, of

- the batched task, ``task.step`` on N copies at once (N = 1 and ``--copies``);
- Shimmy's ``gymnasium.make("dm_control/ball_in_cup-catch-v0")`` (its ``Dict`` observation),
  reset at each truncation;

alternating the measurements in rounds so that all see the same machine load. One thread.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import htspg  # noqa: E402, F401  (registers the environments)
from htspg.envs import make_task  # noqa: E402
from htspg.envs.ball_in_cup import SHIMMY_ID, BallInCupCatch, dm_control_rng  # noqa: E402

EPISODES = 20


def floor_returns(task: BallInCupCatch, policy: str) -> tuple[np.ndarray, np.ndarray]:
    """The returns of ``EPISODES`` episodes of ``policy`` ("random" or "zero"), one per seed,
    and the step (1-based) at which each first had the ball in the cup (0: never)."""
    state = np.concatenate([task.initial_state(dm_control_rng(k), 1) for k in range(EPISODES)])
    rngs = [np.random.default_rng(k) for k in range(EPISODES)]
    returns, first = np.zeros(EPISODES), np.zeros(EPISODES, int)
    for t in range(task.max_episode_steps):
        if policy == "random":
            action = np.stack([rng.uniform(-1.0, 1.0, task.act_dim) for rng in rngs])
        else:
            action = np.zeros((EPISODES, task.act_dim))
        tr = task.step(state, action)
        state = tr.next_state
        returns += tr.reward
        first[(first == 0) & (tr.reward > 0)] = t + 1
    return returns, first


class Batched:
    """``task.step`` on ``copies`` copies with uniform random actions, restarted every
    episode length."""

    def __init__(self, task: BallInCupCatch, copies: int, seed: int = 0) -> None:
        self.task, self.copies = task, copies
        self.rng = np.random.default_rng(seed)
        self.state = task.initial_state(self.rng, copies)
        self.t = 0

    def run(self, seconds: float) -> tuple[int, float]:
        """Step for about ``seconds``; return env steps and elapsed time."""
        task, steps, start = self.task, 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            for _ in range(20):
                action = self.rng.uniform(-1.0, 1.0, (self.copies, task.act_dim))
                self.state = task.step(self.state, action).next_state
                self.t += 1
                if self.t == task.max_episode_steps:
                    self.state, self.t = task.initial_state(self.rng, self.copies), 0
            steps += 20 * self.copies
        return steps, time.perf_counter() - start


class Shimmy:
    """Shimmy's dm_control env with ``action_space.sample()`` actions."""

    def __init__(self, seed: int = 0) -> None:
        self.env = gym.make(SHIMMY_ID)
        self.env.reset(seed=seed)
        self.env.action_space.seed(seed)

    def run(self, seconds: float) -> tuple[int, float]:
        """Step for about ``seconds``; return env steps and elapsed time."""
        env, steps, start = self.env, 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            for _ in range(20):
                _, _, terminated, truncated, _ = env.step(env.action_space.sample())
                if terminated or truncated:
                    env.reset()
            steps += 20
        return steps, time.perf_counter() - start


def main() -> None:
    """Print the floor returns, then alternate the speed measurements and print steps/s."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--copies", type=int, default=16, help="copies of the batched step")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=5.0, help="per measurement per round")
    args = parser.parse_args()
    task = make_task("ball-in-cup")
    assert isinstance(task, BallInCupCatch)
    print(f"floor: {EPISODES} episodes of {task.max_episode_steps} steps, Shimmy seeds 0-19")
    print(f"{'policy':<24} {'mean return':>11} {'sd':>6} {'min':>4} {'max':>4}  seeds > 0")
    for policy, label in (("random", "uniform random actions"), ("zero", "zero action")):
        r, first = floor_returns(task, policy)
        scored = ", ".join(
            f"{k} ({r[k]:.0f}, in the cup from step {first[k]})" for k in np.flatnonzero(r)
        )
        print(
            f"{label:<24} {r.mean():>11.1f} {r.std(ddof=1):>6.1f} {r.min():>4.0f} "
            f"{r.max():>4.0f}  {scored or 'none'}"
        )
    runners = {
        "batched task, 1 copy": Batched(task, 1),
        f"batched task, {args.copies} copies": Batched(task, args.copies),
        "shimmy dm_control env": Shimmy(),
    }
    for runner in runners.values():
        runner.run(0.5)  # warm-up: first allocations
    totals = {name: [0, 0.0] for name in runners}
    for _ in range(args.rounds):
        for name, runner in runners.items():
            steps, seconds = runner.run(args.seconds)
            totals[name][0] += steps
            totals[name][1] += seconds
    rate = {name: steps / seconds for name, (steps, seconds) in totals.items()}
    print(f"\n{'speed (random actions)':<34} {'env steps':>10} {'seconds':>8} {'steps/s':>9}")
    for name, (steps, seconds) in totals.items():
        print(f"{name:<34} {steps:>10d} {seconds:>8.1f} {rate[name]:>9.0f}")
    shimmy = rate["shimmy dm_control env"]
    for name in list(runners)[:2]:
        print(f"ratio {name} / shimmy: {rate[name] / shimmy:.1f}x")


if __name__ == "__main__":
    main()
