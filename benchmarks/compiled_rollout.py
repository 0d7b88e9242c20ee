"""The compiled rollout against the numpy path, and numba against JAX, in one run.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/compiled_rollout.py [--jax]

Part 1, the training loop: environment steps simulated per second (all batches counted) of
HT-SPG (Cauchy, each task's train defaults) stepping 10 seeds together — Sparse Pendulum with
its MLP 64-64 at B = 16, 1D Mario at B = 16, Pathological Mountain Car at B = 8 — three ways:
``compiled`` (the default), ``numpy`` (``--backend numpy``: the reference rollout, with
today's estimator) and ``0.2 loop`` (the numpy rollout with the estimator of htspg 0.2, one
autograd pass over every step, as main ran before the compiled path). Ratios are against the
``0.2 loop``, measured in the same run.

Part 2 (``--jax``, needs ``pip install jax``): the rollout alone of Sparse Pendulum with the
MLP, 10 seeds, at B = 8, 16 and 256 per seed, numba (htspg.compiled) against the same rollout
written in JAX (``jit`` of a ``lax.scan`` over time, ``vmap`` over trajectories, float64; a
trajectory that has ended is masked, since a scan cannot shrink its batch), with the seconds
of each one's first call (numba: loading its disk cache, or compiling on a new machine; JAX:
tracing and compiling for each new padded shape), the largest difference from the numpy path
and whether two calls agree bit for bit. Single core: torch, BLAS and XLA use one thread.
"""

from __future__ import annotations

import argparse
import os
import time
from importlib import metadata
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
XLA_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
os.environ.setdefault("XLA_FLAGS", XLA_ONE_THREAD)

import numpy as np  # noqa: E402
import torch  # noqa: E402

from htspg import estimators  # noqa: E402
from htspg.algorithms import Sampler  # noqa: E402
from htspg.envs import make_task  # noqa: E402
from htspg.policies import Policy  # noqa: E402
from htspg.rollout import Batch, RolloutNoise, draw_noise, rollout  # noqa: E402
from htspg.runs.config import make_config  # noqa: E402
from htspg.runs.native import build  # noqa: E402

LOOPS = (("pendulum", 16, 10), ("mario", 16, 120), ("pmc", 8, 120))


def every_step_score_sum(policy: Policy, theta: np.ndarray, batch: Batch, weight: np.ndarray):
    """htspg 0.2's estimator: one autograd pass per seed over all of its steps."""
    grad = np.zeros_like(theta)
    obs, action, weight_t = (torch.from_numpy(x) for x in (batch.obs, batch.action, weight))
    for s, steps in enumerate(batch.seed_slices()):
        theta_s = torch.from_numpy(np.ascontiguousarray(theta[s : s + 1])).requires_grad_(True)
        rows = np.zeros(steps.stop - steps.start, dtype=np.int64)
        log_prob = policy.log_prob(theta_s, obs[steps], action[steps], rows)
        surrogate = torch.dot(log_prob, weight_t[steps]) / batch.batch_size
        (g,) = torch.autograd.grad(surrogate, theta_s)
        grad[s] = g[0].numpy()
    return grad


def training_loop(env: str, batch_size: int, iterations: int, mode: str) -> tuple[int, float]:
    """Env steps and seconds of ``iterations`` HT-SPG iterations, 10 seeds together."""
    backend = "compiled" if mode == "compiled" else "numpy"
    config = make_config(
        env, "htspg", "cauchy", seeds=tuple(range(10)), batch_size=batch_size, backend=backend
    )
    comp = build(config)
    rngs = [np.random.default_rng(s) for s in range(10)]
    theta0 = np.stack([comp.policy.initial_params(r) for r in rngs])
    state = comp.algorithm.initial_state(theta0)
    sampler = Sampler(comp.task, comp.policy, rngs, batch_size, config.gamma, backend=backend)
    original = estimators.score_weighted_sum
    if mode == "0.2 loop":
        estimators.score_weighted_sum = every_step_score_sum
    try:
        state, _ = comp.algorithm.iterate(state, sampler)  # compiles (compiled mode)
        steps, start = 0, time.perf_counter()
        for _ in range(iterations):
            state, stats = comp.algorithm.iterate(state, sampler)
            steps += int(stats.env_steps.sum())
        return steps, time.perf_counter() - start
    finally:
        estimators.score_weighted_sum = original


def part_training_loops() -> None:
    """Print the training-loop table."""
    print(f"{'HT-SPG training loop, 10 seeds':<44} {'env steps':>10} {'s':>6} {'steps/s':>9} "
          f"{'x 0.2':>6}")  # fmt: skip
    for env, batch_size, iterations in LOOPS:
        rates = {}
        for mode in ("0.2 loop", "numpy", "compiled"):
            steps, seconds = training_loop(env, batch_size, iterations, mode)
            rates[mode] = steps / seconds
            label = f"{env} B={batch_size}, {mode}"
            print(f"{label:<44} {steps:>10d} {seconds:>6.2f} {rates[mode]:>9.3g} "
                  f"{rates[mode] / rates['0.2 loop']:>6.1f}")  # fmt: skip


def jax_rollout(task_name: str):  # type: ignore[no-untyped-def]
    """Sparse Pendulum with an MLP location in JAX: (params, noise) -> (obs, reward)."""
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    task = make_task(task_name)
    g, angle_limit, max_speed = task.row_params()

    def mlp(layers, x):  # type: ignore[no-untyped-def]
        for k, (w, b) in enumerate(layers):
            x = x @ w + b
            if k < len(layers) - 1:
                x = jnp.tanh(x)
        return x

    def one(layers, sigma, state0, noise, steps):  # type: ignore[no-untyped-def]
        def body(state, inputs):  # type: ignore[no-untyped-def]
            eps, t = inputs
            th, thdot = state
            obs = jnp.stack([jnp.cos(th), jnp.sin(th), thdot])
            u = jnp.clip(mlp(layers, obs)[0] + sigma * eps[0], -2.0, 2.0)
            upright = (jnp.abs((th + jnp.pi) % (2 * jnp.pi) - jnp.pi) <= angle_limit) & (
                jnp.abs(thdot) <= max_speed
            )
            new_thdot = jnp.clip(thdot + (3 * g / 2 * jnp.sin(th) + 3.0 * u) * 0.05, -8.0, 8.0)
            live = t < steps  # a finished trajectory keeps its state and earns nothing
            new = (jnp.where(live, th + new_thdot * 0.05, th), jnp.where(live, new_thdot, thdot))
            return new, (obs, jnp.where(live, 1.0 * upright, 0.0))

        ts = jnp.arange(noise.shape[0])
        _, out = jax.lax.scan(body, (state0[0], state0[1]), (noise, ts))
        return out

    per_seed = jax.vmap(one, in_axes=(None, None, 0, 0, 0))  # trajectories of one seed
    return jax.jit(jax.vmap(per_seed, in_axes=(0, None, 0, 0, 0)))  # seeds


def padded(xi: RolloutNoise, seeds: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The noise as [seeds, B, T_max, 1] (zeros past each horizon), states, lengths."""
    longest = int(xi.horizon.max()) + 1
    noise = np.zeros((len(xi.horizon), longest, xi.noise.shape[1]))
    for j, (start, last) in enumerate(zip(xi.offset, xi.horizon, strict=True)):
        noise[j, : last + 1] = xi.noise[start : start + last + 1]
    shape = (seeds, xi.batch_size)
    return (
        noise.reshape(*shape, longest, -1),
        xi.initial_state.reshape(*shape, -1),
        (xi.horizon + 1).reshape(shape),
    )


def part_jax() -> None:
    """Print the numba-vs-JAX rollout table."""
    import jax

    print(f"\n{'Sparse Pendulum rollout, MLP 64-64, 10 seeds':<46} {'1st call':>9} "
          f"{'steps/s':>9} {'max |Δ| vs numpy':>17} {'repeatable':>10}")  # fmt: skip
    task = make_task("pendulum")
    config = make_config("pendulum", "htspg", "cauchy", seeds=tuple(range(10)))
    policy = build(config).policy
    rngs = [np.random.default_rng(s) for s in range(10)]
    theta = np.stack([policy.initial_params(r) + r.normal(0, 0.3, policy.num_params) for r in rngs])
    layers = []
    offset = 0
    for fan_in, fan_out in policy.location.layers:
        w = theta[:, offset : offset + fan_in * fan_out].reshape(10, fan_in, fan_out)
        offset += fan_in * fan_out
        layers.append((w, theta[:, offset : offset + fan_out]))
        offset += fan_out
    jitted = None
    for batch_size in (8, 16, 256):
        xi = draw_noise(task, policy.family, rngs, batch_size, gamma=config.gamma)
        reference = rollout(task, policy, theta, xi, "numpy")
        start = time.perf_counter()
        first = rollout(task, policy, theta, xi, "compiled")
        compile_numba = time.perf_counter() - start
        start, n = time.perf_counter(), 0
        while time.perf_counter() - start < 2.0:
            again = rollout(task, policy, theta, xi, "compiled")
            n += 1
        rate = first.env_steps * n / (time.perf_counter() - start)
        delta = np.abs(first.obs - reference.obs).max()
        same = np.array_equal(first.obs, again.obs)
        print(f"{f'numba, B={batch_size}':<46} {compile_numba:>9.2f} {rate:>9.3g} {delta:>17.2g} "
              f"{str(same):>10}")  # fmt: skip
        noise, state0, steps = padded(xi, 10)
        start = time.perf_counter()
        jitted = jitted or jax_rollout("pendulum")
        obs, reward = jax.block_until_ready(jitted(layers, policy.sigma, state0, noise, steps))
        compile_jax = time.perf_counter() - start
        start, n = time.perf_counter(), 0
        while time.perf_counter() - start < 2.0:
            obs2, _ = jax.block_until_ready(jitted(layers, policy.sigma, state0, noise, steps))
            n += 1
        rate = first.env_steps * n / (time.perf_counter() - start)  # steps simulated for real
        obs = np.asarray(obs).reshape(-1, obs.shape[-2], 3)
        live = np.arange(obs.shape[1]) < steps.reshape(-1, 1)
        delta = np.abs(obs[live] - reference.obs).max()
        same = np.array_equal(np.asarray(obs2).reshape(obs.shape), obs)
        print(f"{f'JAX (scan over T_max = {noise.shape[2]}), B={batch_size}':<46} "
              f"{compile_jax:>9.2f} {rate:>9.3g} {delta:>17.2g} {str(same):>10}")  # fmt: skip
    sizes = {name: installed_mb(name) for name in ("numba", "llvmlite", "jax", "jaxlib")}
    print(f"\ninstalled size: numba + llvmlite {sizes['numba'] + sizes['llvmlite']:.0f} MB, "
          f"jax + jaxlib {sizes['jax'] + sizes['jaxlib']:.0f} MB")


def installed_mb(distribution: str) -> float:
    """The size on disk of an installed distribution's files, in MB."""
    files = metadata.distribution(distribution).files or []
    located = (Path(str(f.locate())) for f in files)
    return sum(p.stat().st_size for p in located if p.is_file()) / 1e6


def main() -> None:
    """Run the measurements and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jax", action="store_true", help="also compare numba with JAX")
    parser.add_argument("--skip-loops", action="store_true", help="only the JAX comparison")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if not args.skip_loops:
        part_training_loops()
    if args.jax:
        part_jax()


if __name__ == "__main__":
    main()
