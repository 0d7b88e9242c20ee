"""HT-SPG, momentum and RPG: the update rules on hand-made gradients, and their iterations
driven by a scripted sampler (state transitions, coupling, sample accounting)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from htspg.advantages import StateBaseline
from htspg.algorithms import (
    HTSPG,
    RPG,
    Momentum,
    Sampler,
    htspg_direction,
    make_algorithm,
    momentum_direction,
    rpg_update,
)
from htspg.algorithms.base import check_finite
from htspg.distributions import make_family
from htspg.envs import make_task
from htspg.errors import HtspgError
from htspg.estimators import GradientEstimate, random_horizon_gradient
from htspg.policies import NormalizedLocation, Policy, make_location
from htspg.rollout import Batch

BETA = 0.2
# Hand-made estimates ĝ(θ_k) and ĝ(θ_{k-1}), k = 1..4 (scalars, one seed, one parameter).
NOW = [1.0, 2.0, -1.0, 0.5]
PREV = [0.5, 1.5, 0.0, 1.0]
# g_k = 0.8 g_{k-1} + 0.2 ĝ_now + 0.8 (ĝ_now - ĝ_prev), g_0 = 0, worked out by hand:
#   g1 = 0 + 0.2 + 0.4 = 0.6;  g2 = 0.48 + 0.4 + 0.4 = 1.28;
#   g3 = 1.024 - 0.2 - 0.8 = 0.024;  g4 = 0.0192 + 0.1 - 0.4 = -0.2808
HTSPG_G = [0.6, 1.28, 0.024, -0.2808]
# m_k = 0.8 m_{k-1} + 0.2 ĝ_now: 0.2, 0.56, 0.248, 0.2984
MOMENTUM_G = [0.2, 0.56, 0.248, 0.2984]

finite = st.floats(-1e3, 1e3)


def test_htspg_direction_on_a_hand_computed_sequence() -> None:
    """Eq. 13 from g_0 = 0 reproduces g_1..g_4 worked out by hand for β = 0.2."""
    g = np.zeros(1)
    for now, prev, expected in zip(NOW, PREV, HTSPG_G, strict=True):
        g = htspg_direction(g, np.array([now]), np.array([prev]), BETA)
        assert g[0] == pytest.approx(expected, abs=1e-12)


def test_momentum_direction_on_a_hand_computed_sequence() -> None:
    """Eq. 11 from m_0 = 0 reproduces m_1..m_4 worked out by hand for β = 0.2."""
    m = np.zeros(1)
    for now, expected in zip(NOW, MOMENTUM_G, strict=True):
        m = momentum_direction(m, np.array([now]), BETA)
        assert m[0] == pytest.approx(expected, abs=1e-12)


@settings(max_examples=50, deadline=None)
@given(
    arrays(np.float64, (2, 3), elements=finite),
    arrays(np.float64, (2, 3), elements=finite),
    st.floats(0.01, 1.0),
)
def test_htspg_without_difference_is_momentum(
    g_prev: np.ndarray, grad: np.ndarray, beta: float
) -> None:
    """With ĝ(θ_{k-1}) = ĝ(θ_k) the correction vanishes and HT-SPG is plain momentum."""
    np.testing.assert_allclose(
        htspg_direction(g_prev, grad, grad, beta), momentum_direction(g_prev, grad, beta), atol=1e-9
    )


@settings(max_examples=50, deadline=None)
@given(
    arrays(np.float64, (2, 3), elements=finite),
    arrays(np.float64, (2, 3), elements=finite),
    arrays(np.float64, (2, 3), elements=finite),
)
def test_beta_one_is_plain_sgd(g_prev: np.ndarray, now: np.ndarray, prev: np.ndarray) -> None:
    """β = 1 forgets the past: HT-SPG and momentum both step along the fresh estimate."""
    np.testing.assert_array_equal(htspg_direction(g_prev, now, prev, 1.0), now)
    np.testing.assert_array_equal(momentum_direction(g_prev, now, 1.0), now)


def test_rpg_update_is_a_gradient_ascent_step() -> None:
    """θ_{k+1} = θ_k + η ĝ."""
    theta = np.array([[1.0, -2.0], [0.5, 0.0]])
    grad = np.array([[10.0, 20.0], [-4.0, 1.0]])
    np.testing.assert_allclose(rpg_update(theta, grad, 0.1), [[2.0, 0.0], [0.1, 0.1]])


def _batch(lengths: list[int], num_seeds: int) -> Batch:
    """A hand-made batch whose trajectories have the given lengths (reward 1 on the last step)."""
    length = np.array(lengths, dtype=np.int64)
    n = len(length)
    traj = np.repeat(np.arange(n), length)
    steps = int(length.sum())
    reward = np.zeros(steps)
    reward[np.cumsum(length) - 1] = 1.0
    return Batch(
        num_seeds=num_seeds,
        batch_size=n // num_seeds,
        obs=np.zeros((steps, 1)),
        action=np.zeros((steps, 1)),
        reward=reward,
        t=np.concatenate([np.arange(k) for k in length]),
        trajectory=traj,
        seed=traj // (n // num_seeds),
        length=length,
        episode_return=np.ones(n),
        terminated=np.ones(n, dtype=bool),
        events={"coin": np.ones(n)},
    )


class ScriptedSampler:
    """Stands in for :class:`~htspg.algorithms.Sampler`: hands out scripted estimates and
    records every call, so an algorithm's use of its sampler can be checked exactly."""

    def __init__(self, grads: list[np.ndarray], batches: list[Batch], batch_size: int) -> None:
        self.grads, self.batches = list(grads), list(batches)
        self.batch_size = batch_size
        self.draws: list[object] = []
        self.calls: list[tuple[np.ndarray, object]] = []

    def draw(self, *args: Any, **kwargs: Any) -> object:
        """A fresh, distinguishable stand-in for ξ."""
        xi = object()
        self.draws.append(xi)
        return xi

    def redraw(self, xi: object) -> object:
        """A fresh stand-in for ξ's reset states and noise under xi's horizons."""
        return self.draw()

    def estimate(self, theta: np.ndarray, xi: object, baseline: object = None) -> GradientEstimate:
        """The next scripted estimate; records θ (copied) and ξ."""
        assert baseline is None  # the scripted estimates are of the plain eq. 9
        self.calls.append((theta.copy(), xi))
        return GradientEstimate(self.grads.pop(0), self.batches.pop(0))

    def observe(self, theta: np.ndarray, batch: Batch) -> np.ndarray:
        """θ unchanged: the scripted policy keeps no observation statistics."""
        return theta


S, B = 2, 2
THETA0 = np.array([[1.0, 2.0], [-1.0, 0.0]])
# Per-seed estimates (two seeds, two parameters) for calls 1..6.
GRADS = [np.array([[k, -k], [2 * k, 0.5]], dtype=np.float64) for k in range(1, 7)]
# Batch lengths per call: seed 0 has trajectories 0-1, seed 1 has 2-3.
LENGTHS = [[1, 2, 3, 4], [5, 6, 7, 8], [2, 2, 1, 1], [3, 1, 4, 1], [5, 9, 2, 6], [5, 3, 5, 8]]


def _sampler() -> ScriptedSampler:
    return ScriptedSampler(GRADS, [_batch(lengths, S) for lengths in LENGTHS], B)


def test_htspg_iterations_are_pinned() -> None:
    """θ_{k+1} = θ_k + η g_k with eq. 13, θ_{k-1} bookkeeping, g_0 = 0, one shared ξ per pair,
    and both batches counted."""
    lr, beta = 0.5, 0.2
    algo = HTSPG(lr=lr, beta=beta)
    state = algo.initial_state(THETA0)
    np.testing.assert_array_equal(state["theta_prev"], THETA0)
    np.testing.assert_array_equal(state["tracking"], 0.0)
    sampler = _sampler()
    theta, theta_prev, g = THETA0.copy(), THETA0.copy(), np.zeros_like(THETA0)
    for k in range(3):
        state, stats = algo.iterate(state, sampler)  # type: ignore[arg-type]
        now, prev = GRADS[2 * k], GRADS[2 * k + 1]
        # the calls of this iteration: ĝ(θ_k, ξ_k), then ĝ(θ_{k-1}, ξ_k) with the same ξ_k
        (theta_now_call, xi_now), (theta_prev_call, xi_prev) = sampler.calls[2 * k : 2 * k + 2]
        np.testing.assert_array_equal(theta_now_call, theta)
        np.testing.assert_array_equal(theta_prev_call, theta_prev)
        assert xi_now is xi_prev is sampler.draws[k]
        g = (1 - beta) * g + beta * now + (1 - beta) * (now - prev)
        theta_prev, theta = theta, theta + lr * g
        np.testing.assert_allclose(state["tracking"], g, rtol=1e-12)
        np.testing.assert_allclose(state["theta"], theta, rtol=1e-12)
        np.testing.assert_array_equal(state["theta_prev"], theta_prev)
        lengths = np.array(LENGTHS[2 * k]) + np.array(LENGTHS[2 * k + 1])
        np.testing.assert_array_equal(stats.env_steps, lengths.reshape(S, B).sum(1))
        np.testing.assert_array_equal(stats.trajectories, [2 * B, 2 * B])
        np.testing.assert_array_equal(stats.batch.length, LENGTHS[2 * k])  # on-policy batch
        np.testing.assert_allclose(stats.estimate_norm, np.linalg.norm(now, axis=1))
        np.testing.assert_allclose(stats.direction_norm, np.linalg.norm(g, axis=1))
    assert len(sampler.draws) == 3
    # First iteration by hand: θ_{-1} = θ_0 and g_0 = 0, so g_1 = 0.2 ĝ1 + 0.8 (ĝ1 - ĝ2).
    np.testing.assert_allclose(
        htspg_direction(np.zeros((2, 2)), GRADS[0], GRADS[1], beta),
        [[0.2 - 0.8, -0.2 + 0.8], [0.4 - 1.6, 0.1]],
    )


def test_independent_batches_share_the_horizons_and_redraw_the_rest() -> None:
    """Algorithm 1 line 2: both batches of a pair have the same lengths T_k; the ablation
    redraws only their reset states and action noise, from each seed's own stream."""
    task = make_task("pendulum")  # random reset states, so a redraw shows in them
    policy = Policy(make_family("cauchy"), make_location("mlp", 3, 1, (4,)), 0.5)
    sampler = Sampler(task, policy, [np.random.default_rng(s) for s in (0, 1)], 8, 0.99)
    xi = sampler.draw()
    other = sampler.redraw(xi)
    np.testing.assert_array_equal(other.horizon, xi.horizon)
    np.testing.assert_array_equal(other.offset, xi.offset)
    assert not np.array_equal(other.initial_state, xi.initial_state)
    assert other.noise.shape == xi.noise.shape and not np.array_equal(other.noise, xi.noise)
    alone = Sampler(task, policy, [np.random.default_rng(1)], 8, 0.99)
    xi1 = alone.draw()
    np.testing.assert_array_equal(alone.redraw(xi1).initial_state, other.initial_state[8:])


def test_htspg_independent_batches_draws_twice() -> None:
    """With independent_batches the batch at θ_{k-1} gets its own ξ."""
    algo = HTSPG(lr=0.1, independent_batches=True)
    sampler = _sampler()
    state = algo.initial_state(THETA0)
    for k in range(2):
        state, _ = algo.iterate(state, sampler)  # type: ignore[arg-type]
        (_, xi_now), (_, xi_prev) = sampler.calls[2 * k : 2 * k + 2]
        assert xi_now is not xi_prev
        assert (xi_now, xi_prev) == tuple(sampler.draws[2 * k : 2 * k + 2])


def test_initial_states_do_not_alias_theta0() -> None:
    """initial_state copies θ0, so updates never write into the caller's array."""
    for algo in (HTSPG(lr=1.0), Momentum(lr=1.0), RPG(lr=1.0)):
        theta0 = THETA0.copy()
        state = algo.initial_state(theta0)
        algo.iterate(state, _sampler())  # type: ignore[arg-type]
        for value in state.values():
            assert not np.shares_memory(value, theta0)
        np.testing.assert_array_equal(theta0, THETA0)


def test_momentum_iterations_are_pinned() -> None:
    """One batch an iteration; m_k = (1-β) m_{k-1} + β ĝ(θ_k), θ_{k+1} = θ_k + η m_k."""
    lr, beta = 0.25, 0.2
    algo = Momentum(lr=lr, beta=beta)
    state = algo.initial_state(THETA0)
    np.testing.assert_array_equal(state["momentum"], 0.0)
    sampler = _sampler()
    theta, m = THETA0.copy(), np.zeros_like(THETA0)
    for k in range(4):
        state, stats = algo.iterate(state, sampler)  # type: ignore[arg-type]
        theta_call, xi = sampler.calls[k]
        np.testing.assert_array_equal(theta_call, theta)
        assert xi is sampler.draws[k]
        m = (1 - beta) * m + beta * GRADS[k]
        theta = theta + lr * m
        np.testing.assert_allclose(state["momentum"], m, rtol=1e-12)
        np.testing.assert_allclose(state["theta"], theta, rtol=1e-12)
        np.testing.assert_array_equal(stats.env_steps, np.reshape(LENGTHS[k], (S, B)).sum(1))
        np.testing.assert_array_equal(stats.trajectories, [B, B])
        np.testing.assert_allclose(stats.direction_norm, np.linalg.norm(m, axis=1))


def test_rpg_iterations_are_pinned() -> None:
    """One batch an iteration; θ_{k+1} = θ_k + η ĝ(θ_k)."""
    lr = 0.1
    algo = RPG(lr=lr)
    state = algo.initial_state(THETA0)
    assert set(state) == {"theta"}
    sampler = _sampler()
    theta = THETA0.copy()
    for k in range(3):
        state, stats = algo.iterate(state, sampler)  # type: ignore[arg-type]
        np.testing.assert_array_equal(sampler.calls[k][0], theta)
        theta = theta + lr * GRADS[k]
        np.testing.assert_allclose(state["theta"], theta, rtol=1e-12)
        np.testing.assert_array_equal(stats.env_steps, np.reshape(LENGTHS[k], (S, B)).sum(1))
        np.testing.assert_array_equal(stats.trajectories, [B, B])
        np.testing.assert_allclose(stats.estimate_norm, stats.direction_norm)


def test_make_algorithm_takes_its_own_hyperparameters_only() -> None:
    """make_algorithm builds each algorithm from its own fields; another's is an error naming
    what the algorithm takes."""
    htspg = make_algorithm("htspg", {"lr": 0.3, "beta": 0.5, "independent_batches": True})
    assert isinstance(htspg, HTSPG) and (htspg.lr, htspg.beta, htspg.independent_batches) == (
        0.3,
        0.5,
        True,
    )
    momentum = make_algorithm("momentum", {"lr": 0.3, "beta": 0.5})
    assert isinstance(momentum, Momentum) and (momentum.lr, momentum.beta) == (0.3, 0.5)
    rpg = make_algorithm("rpg", {"lr": 0.3})
    assert isinstance(rpg, RPG) and rpg.lr == 0.3
    with pytest.raises(HtspgError, match="rpg takes no parameter beta; allowed: lr"):
        make_algorithm("rpg", {"lr": 0.3, "beta": 0.5})
    with pytest.raises(HtspgError, match="allowed: htspg, logo, momentum"):
        make_algorithm("adam", {"lr": 1.0})


@pytest.mark.parametrize(
    ("algo", "values", "message"),
    [
        ("htspg", {"lr": 0.0}, "lr=0.0 must be a finite number > 0"),
        ("htspg", {"beta": 1.5}, r"beta=1.5 must lie in \(0, 1\]"),
        ("htspg", {"guidance": -1.0}, "guidance=-1.0 must be >= 0"),
        ("storm-pg", {"alpha": 2.0}, r"alpha=2.0 must lie in \[0, 1\]"),
        ("storm-pg", {"horizon": -1}, "horizon=-1 must be an integer >= 0"),
        ("trpo", {"max_kl": 0.0}, "max_kl=0.0"),
        ("logo", {"discriminator_hidden": (8, 0)}, "discriminator_hidden"),
    ],
)
def test_each_algorithm_checks_its_own_values(algo: str, values: dict, message: str) -> None:
    """Validation lives in the algorithm's class: one error naming the value."""
    with pytest.raises(HtspgError, match=message):
        make_algorithm(algo, values)


def test_check_finite_names_the_bad_seeds() -> None:
    """A NaN or infinite estimate raises, naming the seed indexes and the way out."""
    check_finite("g", np.ones((3, 2)))
    values = np.ones((3, 2))
    values[1, 0], values[2, 1] = np.nan, np.inf
    with pytest.raises(HtspgError, match=r"\[1, 2\].*--lr"):
        check_finite("gradient estimate", values)


def test_htspg_adam_variant_steps_as_torch_adam_on_the_tracked_direction() -> None:
    """``optimizer="adam"``: eq. 13's g_k unchanged, and θ moved by torch's Adam (maximizing,
    its default β and ε) fed g_k as the gradient; the moments live in the checkpointed state."""
    import torch

    lr, beta = 0.05, 0.2
    algo = HTSPG(lr=lr, beta=beta, optimizer="adam")
    state = algo.initial_state(THETA0)
    sampler = _sampler()
    theta_t = torch.tensor(THETA0, requires_grad=True)
    adam = torch.optim.Adam([theta_t], lr=lr, maximize=True)
    g = np.zeros_like(THETA0)
    for k in range(3):
        state, _ = algo.iterate(state, sampler)  # type: ignore[arg-type]
        g = htspg_direction(g, GRADS[2 * k], GRADS[2 * k + 1], beta)
        theta_t.grad = torch.tensor(g)
        adam.step()
        np.testing.assert_allclose(state["tracking"], g, rtol=1e-12)
        np.testing.assert_allclose(state["theta"], theta_t.detach().numpy(), rtol=1e-12)
        np.testing.assert_array_equal(state["adam_t"], [k + 1, k + 1])
    with pytest.raises(HtspgError, match="unknown optimizer 'rmsprop'; allowed: adam, sgd"):
        HTSPG(optimizer="rmsprop")


# --- the labelled variants: a learned baseline, observation normalization --------------


def _reach_sampler(policy: Policy, rngs: list[np.random.Generator]) -> Sampler:
    from dense_tasks import DenseReach

    return Sampler(DenseReach(), policy, rngs, 4, 0.99)


def _reach_policy(normalized: bool = False) -> Policy:
    location = make_location("mlp", 2, 2, (8,))
    if normalized:
        location = NormalizedLocation(location)
    return Policy(make_family("cauchy"), location, 0.5)


@pytest.mark.parametrize("algo", [HTSPG(lr=1e-2, baseline=True, baseline_hidden=(8,)),
                                  RPG(lr=1e-2, baseline=True, baseline_hidden=(8,))])  # fmt: skip
def test_the_baseline_an_iteration_uses_was_fitted_before_its_batches(algo: Any) -> None:
    """Iteration 2 subtracts b = V_w with the weights in the state before it (fitted on
    iteration 1's batch), from the reward-to-go of every batch it draws, and only then refits
    V_w on its θ_k batch (:class:`StateBaseline`): the weights it leaves are the next
    iteration's. The first iteration draws V_w's weights from each seed's training stream."""
    import copy

    policy = _reach_policy()
    theta0 = np.stack([policy.initial_params(np.random.default_rng(s)) for s in (0, 1)])
    sampler = _reach_sampler(policy, [np.random.default_rng(s) for s in (10, 11)])
    state = algo.initial_state(theta0)
    assert state["baseline"].shape == (2, 0)
    state, _ = algo.iterate(state, sampler)
    network = StateBaseline(2, (8,))
    weights = state["baseline"]
    assert weights.shape == (2, network.value.num_params)
    replay = _reach_sampler(policy, copy.deepcopy(sampler.rngs))
    after, _ = algo.iterate(state, sampler)

    xi = replay.draw()
    now = replay.sample(state["theta"], xi)
    values = network.values(weights, now)
    grad_now = random_horizon_gradient(policy, state["theta"], now, 0.99, values)
    assert not np.allclose(grad_now, random_horizon_gradient(policy, state["theta"], now, 0.99))
    if isinstance(algo, HTSPG):
        prev = replay.sample(state["theta_prev"], xi)
        grad_prev = random_horizon_gradient(
            policy, state["theta_prev"], prev, 0.99, network.values(weights, prev)
        )
        g = htspg_direction(state["tracking"], grad_now, grad_prev, algo.beta)
        np.testing.assert_allclose(after["tracking"], g, rtol=1e-12)
        np.testing.assert_allclose(after["theta"], state["theta"] + algo.lr * g, rtol=1e-12)
    else:
        np.testing.assert_allclose(after["theta"], state["theta"] + algo.lr * grad_now, rtol=1e-12)
    np.testing.assert_array_equal(after["baseline"], network.fit(weights, now, 0.99))


@pytest.mark.parametrize("algo", [HTSPG(lr=1e-2), RPG(lr=1e-2)])
def test_obs_norm_statistics_follow_the_training_batch_and_are_shared_by_the_pair(
    algo: Any,
) -> None:
    """With a standardizing location, each iteration's θ_k batch is merged into the
    statistics after the step; the next pair (θ_{k+1} and θ_k) shares them; the learned
    weights move as the gradient says, the statistics never by it."""
    policy = _reach_policy(normalized=True)
    location = policy.location
    assert isinstance(location, NormalizedLocation)
    theta0 = np.stack([policy.initial_params(np.random.default_rng(s)) for s in (0, 1)])
    sampler = _reach_sampler(policy, [np.random.default_rng(s) for s in (10, 11)])
    state = algo.initial_state(theta0)
    seen: list[np.ndarray] = []
    for _ in range(3):
        before = state
        state, stats = algo.iterate(state, sampler)
        seen.append(stats.batch)
        mean, var, count = location.statistics(state["theta"])
        for s in (0, 1):
            obs = np.concatenate([b.obs[b.seed == s] for b in seen])
            np.testing.assert_allclose(mean[s], obs.mean(0), rtol=1e-10)
            np.testing.assert_allclose(var[s], obs.var(0), rtol=1e-8)
            assert count[s] == len(obs)
        n = location.inner.num_params
        moved = state["theta"][:, :n] - before["theta"][:, :n]
        assert np.abs(moved).sum() > 0
        if isinstance(algo, HTSPG):
            np.testing.assert_array_equal(state["theta_prev"][:, n:], state["theta"][:, n:])
            np.testing.assert_array_equal(state["theta_prev"][:, :n], before["theta"][:, :n])
            np.testing.assert_array_equal(state["tracking"][:, n:], 0.0)
            np.testing.assert_allclose(moved, algo.lr * state["tracking"][:, :n], atol=1e-15)
