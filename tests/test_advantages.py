"""GAE, advantage standardization and the value network's fit."""

from __future__ import annotations

import numpy as np
import pytest

from htspg.advantages import ValueFunction, gae, standardize


def test_gae_matches_a_hand_computation() -> None:
    """Two trajectories (lengths 3 and 2), γ = 0.9, λ = 0.8, computed by hand."""
    reward = np.array([1.0, 0.0, 2.0, 3.0, -1.0])
    value = np.array([0.5, 1.0, -0.5, 2.0, 0.0])
    advantage, returns = gae(reward, value, np.array([3, 2]), gamma=0.9, lam=0.8)
    # δ = [1 + 0.9·1 − 0.5, 0 + 0.9·(−0.5) − 1, 2 + 0.5 | 3 + 0.9·0 − 2, −1 − 0]
    #   = [1.4, −1.45, 2.5 | 1, −1];  A_t = δ_t + 0.72 A_{t+1} within a trajectory
    expected = np.array([1.4 + 0.72 * 0.35, -1.45 + 0.72 * 2.5, 2.5, 1.0 - 0.72, -1.0])
    np.testing.assert_allclose(advantage, expected, atol=1e-12)
    np.testing.assert_allclose(returns, expected + value, atol=1e-12)


def test_gae_limits() -> None:
    """λ = 1: returns are the discounted reward-to-go; λ = 0: advantages are the TD errors."""
    rng = np.random.default_rng(0)
    reward, value = rng.normal(size=7), rng.normal(size=7)
    lengths = np.array([4, 3])
    _, returns = gae(reward, value, lengths, gamma=0.95, lam=1.0)
    expected = []
    for start, n in ((0, 4), (4, 3)):
        r = reward[start : start + n]
        expected += [sum(0.95**k * x for k, x in enumerate(r[t:])) for t in range(n)]
    np.testing.assert_allclose(returns, expected, atol=1e-12)
    advantage, _ = gae(reward, value, lengths, gamma=0.95, lam=0.0)
    next_value = np.array([value[1], value[2], value[3], 0.0, value[5], value[6], 0.0])
    np.testing.assert_allclose(advantage, reward + 0.95 * next_value - value, atol=1e-12)


def test_gae_checks_its_inputs() -> None:
    """Lengths that do not add up to the steps are an error."""
    with pytest.raises(ValueError, match="same steps"):
        gae(np.zeros(4), np.zeros(4), np.array([2, 1]), 0.99, 0.95)


def test_standardize_handles_constant_values() -> None:
    """Standardized values have mean 0 and std 1; constant ones (no reward) become zeros."""
    x = standardize(np.array([1.0, 2.0, 4.0]))
    assert x.mean() == pytest.approx(0.0, abs=1e-12) and x.std() == pytest.approx(1.0)
    np.testing.assert_array_equal(standardize(np.full(5, 3.0)), np.zeros(5))


def test_value_fit_reduces_the_error_and_is_deterministic() -> None:
    """L-BFGS fits V_w to a smooth target; the same inputs give the same weights."""
    rng = np.random.default_rng(1)
    obs = rng.uniform(-1, 1, size=(500, 2))
    target = np.sin(2 * obs[:, 0]) + obs[:, 1] ** 2
    vf = ValueFunction(2, (16, 16))
    w0 = vf.initial_params(np.random.default_rng(2))
    assert w0.shape == (vf.num_params,)
    before = np.mean((vf.predict(w0, obs) - target) ** 2)
    w1 = vf.fit(w0, obs, target, iterations=100, l2=1e-6)
    after = np.mean((vf.predict(w1, obs) - target) ** 2)
    assert after < 0.05 * before
    np.testing.assert_array_equal(w1, vf.fit(w0, obs, target, iterations=100, l2=1e-6))
