"""TRPO (docs/design.md §4): its state, seed independence, the KL bound per iteration, and
learning."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from dense_tasks import DenseReach

from htspg.algorithms import TRPO, Sampler, make_algorithm
from htspg.distributions import make_family
from htspg.policies import MLPLocation, Policy
from htspg.runs.config import make_config
from htspg.runs.files import load_checkpoint
from htspg.runs.train import train
from htspg.trust_region import mean_kl


def _setup(
    seeds: tuple[int, ...], family: str = "gaussian", batch_size: int = 4, sigma: float = 1.0
) -> tuple[TRPO, Sampler, dict]:
    task = DenseReach()
    location = MLPLocation(task.obs_dim, task.act_dim, (16, 16))
    policy = Policy(make_family(family), location, sigma, learn_scale=True)
    inits = [np.random.default_rng(1000 + s) for s in seeds]
    theta0 = np.stack([policy.initial_params(r) for r in inits])
    sampler = Sampler(task, policy, [np.random.default_rng(s) for s in seeds], batch_size, 0.99)
    algo = TRPO(value_hidden=(16, 16))
    return algo, sampler, algo.initial_state(theta0)


def _run(algo: TRPO, sampler: Sampler, state: dict, iterations: int) -> tuple[dict, list]:
    returns = []
    for _ in range(iterations):
        state, stats = algo.iterate(state, sampler)
        returns.append(stats.batch.per_seed(stats.batch.episode_return))
    return state, returns


def test_registered_with_spec_defaults() -> None:
    """`trpo` is registered; its defaults are docs/design.md §4's (λ 0.95, CG 10, damping 0.01,
    max KL 0.01; γ is the run's, 0.99 by default)."""
    algo = make_algorithm("trpo")
    assert isinstance(algo, TRPO)
    assert (0.99, algo.lam, algo.cg_iterations, algo.damping, algo.max_kl) == (
        0.99,
        0.95,
        10,
        0.01,
        0.01,
    )


def test_first_iteration_initializes_the_value_network() -> None:
    """The value weights are an array per seed in the state, drawn on the first iteration."""
    algo, sampler, state = _setup((0, 1))
    assert state["value"].shape == (2, 0)
    state, stats = algo.iterate(state, sampler)
    vf = algo.value_function(sampler)
    assert state["value"].shape == (2, vf.num_params)
    assert state["theta"].shape == (2, sampler.policy.num_params)
    np.testing.assert_array_equal(stats.env_steps, [4 * 50, 4 * 50])
    np.testing.assert_array_equal(stats.trajectories, [4, 4])
    assert (stats.direction_norm > 0).all() and (stats.estimate_norm > 0).all()


@pytest.mark.parametrize("family", ["gaussian", "cauchy", "student-t"])
def test_each_iteration_stays_in_the_trust_region(family: str) -> None:
    """The mean KL between consecutive policies, on the batch's states, is at most max_kl."""
    algo, sampler, state = _setup((0,), family)
    for _ in range(3):
        theta = state["theta"].copy()
        state, stats = algo.iterate(state, sampler)
        kl = mean_kl(
            sampler.policy,
            torch.from_numpy(theta[0]),
            torch.from_numpy(state["theta"][0]),
            torch.from_numpy(stats.batch.obs),
        )
        assert 0 < float(kl) <= algo.max_kl


def test_seed_alone_equals_seed_in_a_group() -> None:
    """Seed 1's parameters and value weights do not depend on which seeds share the run."""
    algo, sampler, state = _setup((0, 1, 2))
    group, _ = _run(algo, sampler, state, 3)
    algo, sampler, state = _setup((1,))
    alone, _ = _run(algo, sampler, state, 3)
    np.testing.assert_array_equal(group["theta"][1], alone["theta"][0])
    np.testing.assert_array_equal(group["value"][1], alone["value"][0])


def test_same_seeds_same_run() -> None:
    """Two runs with the same seeds are identical."""
    first, _ = _run(*_setup((3,)), 2)
    second, _ = _run(*_setup((3,)), 2)
    for key in first:
        np.testing.assert_array_equal(first[key], second[key])


def test_trains_through_the_runner_and_checkpoints_the_value_network(tmp_path: Path) -> None:
    """`train` runs TRPO on Sparse Hopper; the checkpoint holds θ and the value weights, and a
    resumed run equals an uninterrupted one."""
    common = {
        "batch_size": 2,
        "eval_every": 2,
        "eval_episodes": 1,
        "final_eval_episodes": 1,
        "location": "mlp",
        "hidden": (8,),
        "learn_sigma": True,
        "sigma": 0.5,
        "checkpoint_every": 1,
    }
    whole = train(
        make_config("hopper", "trpo", "cauchy", iterations=3, **common),
        tmp_path / "whole",
        progress=False,
    )
    train(
        make_config("hopper", "trpo", "cauchy", iterations=2, **common),
        tmp_path / "parts",
        progress=False,
    )
    parts = train(
        make_config("hopper", "trpo", "cauchy", iterations=3, **common),
        tmp_path / "parts",
        progress=False,
    )
    assert whole.summaries[0]["theta"] == parts.summaries[0]["theta"]
    ckpt = next((tmp_path / "parts").rglob("checkpoint*"))
    arrays, _ = load_checkpoint(ckpt)
    assert arrays["state_value"].size > 0


@pytest.mark.slow
def test_learns_the_dense_reach_task() -> None:
    """Learning threshold: from about −40, TRPO's mean return passes −12 within 40 iterations
    of 20 trajectories (40 k steps), for each of 3 seeds."""
    algo, sampler, state = _setup((0, 1, 2), batch_size=20, sigma=0.5)
    _, returns = _run(algo, sampler, state, 40)
    assert np.all(returns[0] < -25)
    assert np.all(np.max(returns[-5:], axis=0) > -12), returns[-1]
