"""What Sparse Pendulum's "fraction of steps upright" means: reference policies measured.

    OMP_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python benchmarks/pendulum_references.py

Plays fixed-length evaluation episodes (200 steps, Pendulum-v1's reset distribution, the
batched task of :mod:`htspg.envs.pendulum`) of

- the initial policy of ``sparse-1d``'s HT-SPG (Cauchy) — MLP 64-64 location, σ = 0.5 — at
  the initial parameters of several seeds (the stochastic policy, as the figures evaluate it);
- zero torque (the pole swings freely);
- bang-bang ``u = 2·sign(θ̇)`` (full torque along the motion: the pole spins up to the speed
  limit and keeps turning);
- the final policies of short HT-SPG (Cauchy) runs with ``sparse-1d``'s tuned values
  (``--budgets``, default 2.5·10⁵ steps a seed, the quick budget, and 10⁶, the figure's),

and prints, per reference, the fraction of steps within ±2° of upright (the task's success
measure; a mean over episodes, with its spread across seeds where there are seeds) and the
revolutions per episode, |θ_end − θ_start| / 2π (the step never wraps θ). A pole that spins
passes upright once a revolution, for a step or two at up to 8 rad/s (±2° is 0.07 rad), so
spinning scores above a random policy without balancing anything.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from collections.abc import Callable

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from htspg.envs import make_task  # noqa: E402
from htspg.envs.pendulum import MAX_TORQUE, SparsePendulum  # noqa: E402
from htspg.runs.config import make_config, make_policy  # noqa: E402
from htspg.runs.folder import STREAMS, config_dir, final_params  # noqa: E402
from htspg.runs.train import train  # noqa: E402

Array = np.ndarray
#: ``(obs[N, 3], rng) -> torque[N, 1]``
Controller = Callable[[Array, np.random.Generator], Array]


def play(task: SparsePendulum, act: Controller, episodes: int, seed: int) -> tuple[Array, Array]:
    """Per episode: the fraction of its steps upright, and its revolutions."""
    rng = np.random.default_rng(seed)
    state = task.initial_state(rng, episodes)
    start = state[:, 0].copy()
    upright = np.zeros(episodes)
    for _ in range(task.max_episode_steps):
        step = task.step(state, act(task.observe(state), rng))
        upright += step.events["upright"]
        state = step.next_state
    revolutions = np.abs(state[:, 0] - start) / (2 * np.pi)  # θ is never wrapped by the step
    return upright / task.max_episode_steps, revolutions


def policy_controller(config_env: str, theta: Array) -> Controller:
    """The stochastic policy ``μ_θ(s) + σε`` of ``sparse-1d``'s HT-SPG (Cauchy) at ``theta``."""
    config = make_config(config_env, "htspg", "cauchy")
    policy = make_policy(config, make_task(config_env))
    actor = policy.numpy_actor(theta[None])

    def act(obs: Array, rng: np.random.Generator) -> Array:
        seed = np.zeros(len(obs), dtype=np.int64)
        return actor(obs, seed, policy.family.standard_noise(rng, (len(obs), 1)))

    return act


def zero_torque(obs: Array, rng: np.random.Generator) -> Array:
    """No torque: the pole swings from where it starts."""
    return np.zeros((len(obs), 1))


def bang_bang(obs: Array, rng: np.random.Generator) -> Array:
    """Full torque along the motion, ``u = 2·sign(θ̇)``: the pole spins."""
    return MAX_TORQUE * np.sign(obs[:, 2:3])


def row(name: str, per_seed: list[tuple[Array, Array]]) -> str:
    """A table row: mean (and range across seeds) of upright fraction and revolutions."""
    up = np.array([u.mean() for u, _ in per_seed])
    rev = np.array([r.mean() for _, r in per_seed])
    several = len(per_seed) > 1
    spread = f" ({100 * up.min():.2f}–{100 * up.max():.2f}%)" if several else ""
    rev_spread = f" ({rev.min():.1f}–{rev.max():.1f})" if several else ""
    return (
        f"| {name} | {len(per_seed)} | {100 * up.mean():.2f}%{spread} "
        f"| {rev.mean():.1f}{rev_spread} |"
    )


def short_run(
    task: SparsePendulum, seeds: tuple[int, ...], budget: int, episodes: int
) -> list[tuple[Array, Array]]:
    """HT-SPG (Cauchy) with ``sparse-1d``'s tuned values for ``budget`` steps a seed, in a
    temporary folder; each seed's final policy played."""
    config = make_config("pendulum", "htspg", "cauchy", seeds=seeds, max_env_steps=budget)
    with tempfile.TemporaryDirectory() as out:
        train(config, out, progress=False)
        folder = config_dir(out, config)
        thetas = [final_params(folder / f"seed_{s}").ravel() for s in seeds]
    return [
        play(task, policy_controller("pendulum", theta), episodes, 1000 + s)
        for s, theta in zip(seeds, thetas, strict=True)
    ]


def main() -> None:
    """Measure every reference and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000, help="episodes per policy")
    parser.add_argument("--seeds", type=int, default=5, help="initial parameters / run seeds")
    parser.add_argument(
        "--budgets",
        type=lambda text: [int(float(b)) for b in text.split(",")],
        default=[250_000, 1_000_000],
        help="the short runs' step budgets a seed, comma-separated (default: 2.5e5,1e6)",
    )
    args = parser.parse_args()
    task = make_task("pendulum")
    assert isinstance(task, SparsePendulum)
    seeds = tuple(range(args.seeds))

    config = make_config("pendulum", "htspg", "cauchy", seeds=seeds)
    policy = make_policy(config, task)
    initial = []
    for s in seeds:  # θ0 drawn as the runner draws it: the seed's "init" stream
        theta0 = policy.initial_params(_init_rng(s))
        initial.append(play(task, policy_controller("pendulum", theta0), args.episodes, 1000 + s))

    trained = {budget: short_run(task, seeds, budget, args.episodes) for budget in args.budgets}

    print(
        f"Sparse Pendulum, {args.episodes} episodes of 200 steps per policy; "
        "upright: |θ| ≤ 2° (4°/360° ≈ 1.1% of a uniformly spread angle)\n"
    )
    print("| policy | seeds | steps upright (range over seeds) | revolutions / episode |")
    print("|---|---|---|---|")
    print(row("initial HT-SPG (Cauchy) policy, θ0 of seeds " + f"0–{seeds[-1]}", initial))
    print(row("zero torque", [play(task, zero_torque, args.episodes, 1000)]))
    print(row("bang-bang u = 2·sign(θ̇)", [play(task, bang_bang, args.episodes, 1000)]))
    for budget, runs in trained.items():
        print(row(f"HT-SPG (Cauchy), tuned, after {budget:.3g} steps a seed", runs))


def _init_rng(seed: int) -> np.random.Generator:
    """The generator the runner draws seed ``seed``'s θ0 from: the first of the streams
    ``SeedSequence(seed)`` spawns (``init``, :data:`htspg.runs.folder.STREAMS`)."""
    streams = np.random.SeedSequence(seed).spawn(len(STREAMS))
    return np.random.Generator(np.random.PCG64(streams[STREAMS.index("init")]))


if __name__ == "__main__":
    main()
