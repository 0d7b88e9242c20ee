"""STORM-PG: importance weights and the recursion, on hand-made data."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from htspg.algorithms import Sampler, StormPG, storm_direction
from htspg.algorithms.storm_pg import default_horizon
from htspg.distributions import make_family
from htspg.envs import make_task
from htspg.estimators import (
    gpomdp_gradient,
    importance_weights,
    log_likelihoods,
    off_policy_gpomdp_gradient,
)
from htspg.policies import Policy, make_location
from htspg.rollout import Batch

SIGMA = 0.5


def _policy(family: str = "gaussian") -> Policy:
    return Policy(make_family(family), make_location("linear", 1, 1), SIGMA)


def _batch() -> Batch:
    """Two trajectories of one seed, lengths 2 and 3, laid out trajectory by trajectory."""
    obs = np.array([[0.5], [0.2], [1.0], [0.7], [0.1]])
    action = np.array([[0.3], [-0.4], [1.2], [0.0], [0.6]])
    reward = np.array([0.0, 1.0, 0.5, 0.0, 2.0])
    return Batch(
        num_seeds=1,
        batch_size=2,
        obs=obs,
        action=action,
        reward=reward,
        t=np.array([0, 1, 0, 1, 2]),
        trajectory=np.array([0, 0, 1, 1, 1]),
        seed=np.zeros(5, dtype=np.int64),
        length=np.array([2, 3]),
        episode_return=np.array([1.0, 2.5]),
        terminated=np.array([True, False]),
        events={},
    )


def _density(theta: np.ndarray, batch: Batch) -> np.ndarray:
    mu = theta[0] * batch.obs[:, 0] + theta[1]
    return scipy.stats.norm(mu, SIGMA).pdf(batch.action[:, 0])


def test_importance_weights_are_per_step_products_within_each_trajectory() -> None:
    """w_h = Π_{t≤h} π_target / π_behaviour, restarting at each trajectory."""
    batch, policy = _batch(), _policy()
    target, behaviour = np.array([0.3, -0.2]), np.array([0.1, 0.4])
    ratio = _density(target, batch) / _density(behaviour, batch)
    expected = np.array(
        [ratio[0], ratio[0] * ratio[1], ratio[2], ratio[2] * ratio[3], np.prod(ratio[2:])]
    )
    got = importance_weights(policy, target[None], behaviour[None], batch)
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    clipped = importance_weights(policy, target[None], behaviour[None], batch, clip=1.0)
    np.testing.assert_allclose(clipped, np.minimum(expected, 1.0), rtol=1e-12)


def test_log_likelihoods_match_scipy() -> None:
    """log π_θ(a|s) per step equals scipy's log-density."""
    batch, theta = _batch(), np.array([0.3, -0.2])
    np.testing.assert_allclose(
        log_likelihoods(_policy(), theta[None], batch), np.log(_density(theta, batch)), rtol=1e-12
    )


def test_off_policy_gpomdp_with_unit_weights_is_gpomdp() -> None:
    """With w = 1 the off-policy estimate reduces to the on-policy GPOMDP."""
    batch, theta = _batch(), np.array([[0.3, -0.2]])
    on = gpomdp_gradient(_policy(), theta, batch, 0.9)
    off = off_policy_gpomdp_gradient(_policy(), theta, batch, 0.9, np.ones(batch.env_steps))
    np.testing.assert_allclose(off, on, rtol=1e-12)


def test_off_policy_gpomdp_by_hand() -> None:
    """Σ_h w_h (Σ_{t≤h} ∇log π) γ^h r_h, averaged over the batch, computed by hand."""
    batch, policy, gamma = _batch(), _policy(), 0.9
    theta = np.array([0.3, -0.2])
    weights = np.array([1.5, 0.5, 2.0, 1.0, 0.25])
    mu = theta[0] * batch.obs[:, 0] + theta[1]
    score = ((batch.action[:, 0] - mu) / SIGMA**2)[:, None] * np.stack(
        [batch.obs[:, 0], np.ones(5)], axis=1
    )
    expected = np.zeros(2)
    for start, length in ((0, 2), (2, 3)):
        for h in range(length):
            cum = score[start : start + h + 1].sum(0)
            expected += weights[start + h] * gamma**h * batch.reward[start + h] * cum
    expected /= batch.batch_size
    got = off_policy_gpomdp_gradient(policy, theta[None], batch, gamma, weights)
    np.testing.assert_allclose(got[0], expected, rtol=1e-10)


def test_storm_direction_recursion() -> None:
    """g_{k+1} = d_now + (1 − α)(g_k − d_prev_is); α = 1 is SGD, α = 0 is SARAH."""
    g, now, prev = np.array([1.0, -2.0]), np.array([0.5, 0.5]), np.array([0.25, 1.0])
    np.testing.assert_allclose(storm_direction(g, now, prev, 0.9), now + 0.1 * (g - prev))
    np.testing.assert_allclose(storm_direction(g, now, prev, 1.0), now)
    np.testing.assert_allclose(storm_direction(g, now, prev, 0.0), now + g - prev)
    now_seq, prev_seq = [3.0, -1.0], [2.5, 0.0]
    state, hand = np.array([1.0]), [3.0 + 0.5 * (1.0 - 2.5), -1.0 + 0.5 * (2.25 - 0.0)]
    for d, d_prev, expected in zip(now_seq, prev_seq, hand, strict=True):
        state = storm_direction(state, np.array([d]), np.array([d_prev]), 0.5)
        assert state[0] == pytest.approx(expected)


def test_default_horizon_is_rounded_mean_of_geometric() -> None:
    """round(γ^½ / (1 − γ^½)): 198 at γ = 0.99."""
    assert default_horizon(0.99) == 198
    assert default_horizon(0.5) == round(np.sqrt(0.5) / (1 - np.sqrt(0.5)))


def test_storm_pg_iterations_initial_batch_then_reuse() -> None:
    """Iteration 1 samples S0 trajectories; iteration 2 samples B and reuses them at θ_k."""
    task = make_task("pmc")
    policy = _policy("gaussian")
    algo = StormPG(lr=1e-3, alpha=0.5, initial_batch_size=6, horizon=20)
    sampler = Sampler(task, policy, [np.random.default_rng(0)], batch_size=3, gamma=0.99)
    state = algo.initial_state(np.zeros((1, 2)))
    state, stats = algo.iterate(state, sampler)
    assert stats.trajectories[0] == 6
    assert stats.batch.batch_size == 6 and (stats.batch.length <= 20).all()
    np.testing.assert_allclose(state["theta"], 1e-3 * state["tracking"])
    g0, theta1 = state["tracking"].copy(), state["theta"].copy()

    replay = Sampler(task, policy, [np.random.default_rng(0)], batch_size=3, gamma=0.99)
    replay.sample(np.zeros((1, 2)), replay.draw(6, 20))  # consume iteration 1's draws
    batch = replay.sample(theta1, replay.draw(3, 20))
    d_now = gpomdp_gradient(policy, theta1, batch, 0.99)
    w = importance_weights(policy, np.zeros((1, 2)), theta1, batch)
    d_prev = off_policy_gpomdp_gradient(policy, np.zeros((1, 2)), batch, 0.99, w)

    state, stats = algo.iterate(state, sampler)
    assert stats.trajectories[0] == 3
    np.testing.assert_allclose(state["tracking"], d_now + 0.5 * (g0 - d_prev), rtol=1e-10)
    np.testing.assert_allclose(state["theta_prev"], theta1)
