"""Tests of the location functions and of Policy (numpy and torch forms, per-seed parameters)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from htspg.distributions import make_family
from htspg.errors import HtspgError
from htspg.policies import (
    NORMALIZED_CLIP,
    NORMALIZED_EPS,
    LinearLocation,
    Location,
    MLPLocation,
    NormalizedLocation,
    Policy,
    make_location,
)

#: numpy and torch sum the same products in different orders (BLAS kernels differ between
#: CPUs), so outputs near zero differ in the last bits: a relative bound alone fails there
MLP_CLOSE = {"rtol": 1e-12, "atol": 1e-14}


def _theta(location: Location, seeds: int, rng: np.random.Generator) -> np.ndarray:
    return np.stack(
        [
            location.initial_params(rng) + rng.normal(0, 0.5, location.num_params)
            for _ in range(seeds)
        ]
    )


def _torch_mu(
    location: Location, theta: np.ndarray, obs: np.ndarray, seed: np.ndarray
) -> np.ndarray:
    with torch.no_grad():
        return location.torch_location(torch.from_numpy(theta), torch.from_numpy(obs), seed).numpy()


@pytest.mark.parametrize(("obs_dim", "act_dim"), [(1, 1), (3, 2)])
def test_linear_numpy_and_torch_agree_with_formula(obs_dim: int, act_dim: int) -> None:
    """Both forms give μ = W[seed] s + b[seed] with θ laid out as [act_dim, obs_dim + 1]."""
    rng = np.random.default_rng(0)
    location = LinearLocation(obs_dim, act_dim)
    assert location.num_params == (obs_dim + 1) * act_dim
    theta = rng.normal(size=(3, location.num_params))
    obs = rng.normal(size=(20, obs_dim))
    seed = rng.integers(0, 3, 20)
    w = theta.reshape(3, act_dim, obs_dim + 1)
    expected = np.einsum("nad,nd->na", w[seed, :, :-1], obs) + w[seed, :, -1]
    np.testing.assert_allclose(location.numpy_location(theta)(obs, seed), expected, rtol=1e-12)
    np.testing.assert_allclose(_torch_mu(location, theta, obs, seed), expected, rtol=1e-12)


def test_linear_initial_params_are_zero() -> None:
    """θ0 = 0: the initial linear policy is centred on the zero action."""
    location = LinearLocation(2, 1)
    np.testing.assert_array_equal(location.initial_params(np.random.default_rng(0)), np.zeros(3))


def test_mlp_numpy_and_torch_agree() -> None:
    """The MLP's numpy form equals its torch form on rows of mixed seeds."""
    rng = np.random.default_rng(1)
    location = MLPLocation(3, 2, (16, 8))
    assert location.num_params == 3 * 16 + 16 + 16 * 8 + 8 + 8 * 2 + 2
    theta = _theta(location, 3, rng)
    obs = rng.normal(size=(25, 3))
    seed = rng.integers(0, 3, 25)
    got = location.numpy_location(theta)(obs, seed)
    np.testing.assert_allclose(got, _torch_mu(location, theta, obs, seed), **MLP_CLOSE)


def test_mlp_rows_use_their_own_seed_parameters() -> None:
    """Interleaved rows of seeds 0 and 1 give each seed's network evaluated alone."""
    rng = np.random.default_rng(2)
    location = MLPLocation(3, 1, (8, 8))
    theta = _theta(location, 2, rng)
    obs = rng.normal(size=(10, 3))
    seed = np.tile([0, 1], 5)
    mixed = _torch_mu(location, theta, obs, seed)
    for s in (0, 1):
        rows = seed == s
        alone = _torch_mu(location, theta[s : s + 1], obs[rows], np.zeros(rows.sum(), np.int64))
        np.testing.assert_allclose(mixed[rows], alone, **MLP_CLOSE)
        # Reference: the network written out by hand.
        flat, x, offset = theta[s], obs[rows], 0
        for k, (i, o) in enumerate(location.layers):
            w = flat[offset : offset + i * o].reshape(i, o)
            b = flat[offset + i * o : offset + i * o + o]
            offset += i * o + o
            x = x @ w + b
            if k < len(location.layers) - 1:
                x = np.tanh(x)
        np.testing.assert_allclose(mixed[rows], x, rtol=1e-10)
    assert not np.allclose(
        mixed[seed == 0], _torch_mu(location, theta[1:], obs[seed == 0], np.zeros(5, np.int64))
    )


def test_mlp_initial_output_is_near_zero() -> None:
    """The output layer starts at ±0.01/√fan_in, so the initial actions are close to 0."""
    location = MLPLocation(3, 1)
    theta = location.initial_params(np.random.default_rng(0))[None]
    obs = np.random.default_rng(1).uniform(-8, 8, (100, 3))
    mu = location.numpy_location(theta)(obs, np.zeros(100, np.int64))
    assert np.abs(mu).max() < 0.1
    out = theta[0, -(64 + 1) :]
    assert np.abs(out).max() <= 0.01 / np.sqrt(64)


def test_mlp_rejects_bad_hidden_sizes() -> None:
    """Empty or non-positive hidden layers are an HtspgError."""
    for hidden in ((), (8, 0)):
        with pytest.raises(HtspgError):
            MLPLocation(3, 1, hidden)


def test_make_location_by_name() -> None:
    """``linear`` and ``mlp`` build their classes; anything else lists the allowed names."""
    assert isinstance(make_location("linear", 1, 1), LinearLocation)
    assert isinstance(make_location("mlp", 3, 1, (4,)), MLPLocation)
    with pytest.raises(HtspgError, match="linear, mlp"):
        make_location("conv", 1, 1)


def test_learned_scale_parameters() -> None:
    """With learn_scale, θ has act_dim extra entries log σ, and numpy_scale = exp of them."""
    location = LinearLocation(3, 2)
    policy = Policy(make_family("cauchy"), location, 0.3, learn_scale=True)
    assert policy.num_params == location.num_params + 2
    theta0 = policy.initial_params(np.random.default_rng(0))
    np.testing.assert_allclose(theta0[-2:], np.log(0.3))
    theta = np.stack([theta0, theta0])
    theta[1, -2:] = [np.log(2.0), np.log(0.5)]
    np.testing.assert_allclose(policy.numpy_scale(theta), [[0.3, 0.3], [2.0, 0.5]])
    fixed = Policy(make_family("cauchy"), location, 0.3)
    assert fixed.num_params == location.num_params
    np.testing.assert_allclose(fixed.numpy_scale(np.zeros((2, 8))), 0.3)


def test_numpy_actor_is_location_plus_scaled_noise() -> None:
    """a = μ_θ(s) + σ[seed] ε, with each seed's own learned σ."""
    rng = np.random.default_rng(3)
    policy = Policy(make_family("gaussian"), LinearLocation(1, 1), 0.2, learn_scale=True)
    theta = np.array([[0.5, -0.1, np.log(0.2)], [-1.0, 0.3, np.log(3.0)]])
    obs = rng.normal(size=(6, 1))
    seed = np.array([0, 1, 1, 0, 1, 0])
    noise = rng.normal(size=(6, 1))
    mu = policy.numpy_mean_action(theta, obs, seed)
    np.testing.assert_allclose(mu[:, 0], theta[seed, 0] * obs[:, 0] + theta[seed, 1])
    sigma = np.array([0.2, 3.0])[seed][:, None]
    np.testing.assert_allclose(policy.numpy_actor(theta)(obs, seed, noise), mu + sigma * noise)


def test_log_prob_gradient_flows_into_log_scale() -> None:
    """For a Gaussian, ∂ log π / ∂ log σ = z² - 1 per action dimension."""
    policy = Policy(make_family("gaussian"), LinearLocation(1, 2), 0.5, learn_scale=True)
    theta_np = np.array([[0.1, 0.2, -0.3, 0.4, np.log(0.5), np.log(1.5)]])
    theta = torch.from_numpy(theta_np).requires_grad_(True)
    obs = torch.tensor([[0.7]], dtype=torch.float64)
    action = torch.tensor([[1.0, -2.0]], dtype=torch.float64)
    seed = np.zeros(1, np.int64)
    policy.log_prob(theta, obs, action, seed).sum().backward()
    assert theta.grad is not None
    mu = np.array([0.1 * 0.7 + 0.2, -0.3 * 0.7 + 0.4])
    z = (action.numpy()[0] - mu) / np.array([0.5, 1.5])
    np.testing.assert_allclose(theta.grad.numpy()[0, -2:], z**2 - 1, rtol=1e-10)
    dist = policy.distribution(theta.detach(), obs, seed)
    np.testing.assert_allclose(dist.scale.numpy(), [[0.5, 1.5]])


def test_log_prob_sums_over_action_dimensions() -> None:
    """log π(a|s) is the sum of the per-dimension log-densities of the family."""
    policy = Policy(make_family("cauchy"), LinearLocation(2, 2), 0.4)
    theta = torch.tensor([[1.0, 0.0, 0.5, -1.0, 2.0, 0.1]], dtype=torch.float64)
    obs = torch.tensor([[0.2, -0.3], [1.0, 1.0]], dtype=torch.float64)
    action = torch.tensor([[0.0, 1.0], [3.0, -2.0]], dtype=torch.float64)
    seed = np.zeros(2, np.int64)
    lp = policy.log_prob(theta, obs, action, seed).numpy()
    mu = policy.numpy_mean_action(theta.numpy(), obs.numpy(), seed)
    reference = make_family("cauchy").scipy(mu, 0.4).logpdf(action.numpy()).sum(1)
    np.testing.assert_allclose(lp, reference, rtol=1e-10)


@pytest.mark.parametrize("sigma", [0.0, -0.1, float("nan"), float("inf")])
def test_policy_rejects_bad_sigma(sigma: float) -> None:
    """σ must be a finite number > 0."""
    with pytest.raises(HtspgError, match="sigma"):
        Policy(make_family("gaussian"), LinearLocation(1, 1), sigma)


# --- obs_norm: a location on standardized observations ---------------------------------


def _normalized(rng: np.random.Generator, seeds: int = 2) -> tuple[NormalizedLocation, np.ndarray]:
    """A standardizing MLP location and parameters whose statistics are non-trivial."""
    location = NormalizedLocation(MLPLocation(3, 2, (8,)))
    theta = np.stack([location.initial_params(rng) for _ in range(seeds)])
    data = [
        rng.normal([1.0, -2.0, 0.0], [0.5, 3.0, 0.01], size=(40 + 10 * s, 3)) for s in range(seeds)
    ]
    obs = np.concatenate(data)
    seed = np.repeat(np.arange(seeds), [len(d) for d in data])
    return location, location.observe(theta, obs, seed)


def test_normalized_location_starts_as_its_inner_draw_with_empty_statistics() -> None:
    """θ0 = the inner location's θ0 from the same draws, then m = 0, v = 1, n = 0."""
    inner = MLPLocation(3, 2, (8,))
    location = NormalizedLocation(inner)
    assert location.num_params == inner.num_params + 2 * 3 + 1
    theta = location.initial_params(np.random.default_rng(5))
    np.testing.assert_array_equal(
        theta[: inner.num_params], inner.initial_params(np.random.default_rng(5))
    )
    np.testing.assert_array_equal(theta[inner.num_params :], [0, 0, 0, 1, 1, 1, 0])


def test_merged_statistics_are_those_of_all_the_observations() -> None:
    """Welford's merge (Chan et al.), batch by batch, gives each seed's mean, population
    variance and count of all its rows, whatever the split."""
    rng = np.random.default_rng(2)
    location = NormalizedLocation(LinearLocation(3, 1))
    theta = np.stack([location.initial_params(rng) for _ in range(2)])
    obs = rng.normal(5.0, 2.0, size=(90, 3))
    seed = np.repeat([0, 1], [60, 30])
    merged = theta
    for part in (slice(0, 7), slice(7, 50), slice(50, 90)):
        merged = location.observe(merged, obs[part], seed[part])
    mean, var, count = location.statistics(merged)
    for s in (0, 1):
        np.testing.assert_allclose(mean[s], obs[seed == s].mean(0), rtol=1e-12)
        np.testing.assert_allclose(var[s], obs[seed == s].var(0), rtol=1e-10)
    np.testing.assert_array_equal(count, [60, 30])
    np.testing.assert_array_equal(merged[:, :4], theta[:, :4])  # the weights are untouched


def test_normalized_location_is_the_inner_one_on_standardized_clipped_rows() -> None:
    """μ(s) = inner(clip((s − m)/√(v + 1e-8), ±10)), numpy and torch alike; an entry of
    variance ~1e-4 pushes rows beyond the clip."""
    rng = np.random.default_rng(3)
    location, theta = _normalized(rng)
    obs = rng.normal([1.0, -2.0, 0.0], [1.0, 3.0, 0.5], size=(30, 3))
    seed = rng.integers(0, 2, 30)
    mean, var, _ = location.statistics(theta)
    standard = (obs - mean[seed]) / np.sqrt(var[seed] + NORMALIZED_EPS)
    assert np.abs(standard).max() > NORMALIZED_CLIP
    inner_theta = theta[:, : location.inner.num_params]
    expected = location.inner.numpy_location(inner_theta)(np.clip(standard, -10, 10), seed)
    np.testing.assert_allclose(location.numpy_location(theta)(obs, seed), expected, **MLP_CLOSE)
    np.testing.assert_allclose(_torch_mu(location, theta, obs, seed), expected, **MLP_CLOSE)


def test_the_statistics_are_not_learned() -> None:
    """The score has no component along the statistics (they are read detached), so no
    update rule moves them; learned_params leaves them out, and observe is a no-op for a
    policy without them."""
    rng = np.random.default_rng(4)
    location, theta = _normalized(rng)
    policy = Policy(make_family("cauchy"), location, 0.3, learn_scale=True)
    theta = np.concatenate([theta, np.full((2, 2), np.log(0.3))], axis=1)
    obs, action = rng.normal(size=(12, 3)), rng.normal(size=(12, 2))
    theta_t = torch.from_numpy(theta).requires_grad_(True)
    policy.log_prob(
        theta_t, torch.from_numpy(obs), torch.from_numpy(action), np.zeros(12, dtype=np.int64)
    ).sum().backward()
    grad = theta_t.grad.numpy()
    inner, n = location.inner.num_params, location.num_params
    np.testing.assert_array_equal(grad[:, inner:n], 0.0)
    assert np.abs(grad[0, :inner]).sum() > 0 and np.abs(grad[0, n:]).sum() > 0  # weights, log σ
    learned = policy.learned_params(theta)
    np.testing.assert_array_equal(learned, np.concatenate([theta[:, :inner], theta[:, n:]], 1))
    plain = Policy(make_family("cauchy"), MLPLocation(3, 2, (8,)), 0.3)
    assert plain.observe(theta, obs, np.zeros(12, dtype=np.int64)) is theta
    assert plain.learned_params(theta) is theta
