"""Tests of batched sampling: random horizons, noise, rollouts, reward-to-go, coupling."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from htspg.distributions import make_family
from htspg.envs import make_task
from htspg.envs.base import BatchedTask
from htspg.policies import LinearLocation, MLPLocation, Policy
from htspg.rollout import Batch, RolloutNoise, draw_horizons, draw_noise, rollout

BATCH_FIELDS = ("obs", "action", "reward", "t", "trajectory", "seed", "length")
BATCH_FIELDS += ("episode_return", "terminated")


def _rngs(*seeds: int) -> list[np.random.Generator]:
    return [np.random.default_rng(s) for s in seeds]


def _linear_policy(task: BatchedTask, family: str, sigma: float) -> Policy:
    return Policy(make_family(family), LinearLocation(task.obs_dim, task.act_dim), sigma)


def _assert_batches_equal(a: Batch, b: Batch) -> None:
    for name in BATCH_FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.events.keys() == b.events.keys()
    for name in a.events:
        np.testing.assert_array_equal(a.events[name], b.events[name], err_msg=name)


def _reference_rollout(
    task: BatchedTask, policy: Policy, theta: np.ndarray, xi: RolloutNoise
) -> list[dict[str, np.ndarray]]:
    """One trajectory at a time, one step at a time: stop at the horizon or at termination."""
    actor = policy.numpy_actor(theta)
    out = []
    for j in range(xi.num_seeds * xi.batch_size):
        state = xi.initial_state[j : j + 1]
        seed = np.array([j // xi.batch_size])
        obs, actions, rewards, terminated = [], [], [], False
        for t in range(int(xi.horizon[j]) + 1):
            o = task.observe(state)
            a = actor(o, seed, xi.noise[xi.offset[j] + t][None])
            tr = task.step(state, a)
            obs.append(o[0])
            actions.append(a[0])
            rewards.append(tr.reward[0])
            if tr.terminated[0]:
                terminated = True
                break
            state = tr.next_state
        out.append(
            {
                "obs": np.array(obs),
                "action": np.array(actions),
                "reward": np.array(rewards),
                "terminated": np.array(terminated),
            }
        )
    return out


@pytest.mark.parametrize("gamma", [0.5, 0.9, 0.99])
def test_horizons_follow_geometric_law(gamma: float) -> None:
    """T ~ Geom(1-γ^½) on {0,1,…}: chi-square fit, mean γ^½/(1-γ^½), P(T ≥ t) = γ^{t/2}."""
    n = 200_000
    q = np.sqrt(gamma)
    horizon = draw_horizons(np.random.default_rng(2024), gamma, n)
    assert horizon.dtype == np.int64 and horizon.shape == (n,)
    assert horizon.min() == 0
    # Bins 0..K-1 and a tail bin T >= K, with K chosen so every bin expects >= 50 counts.
    k = int(np.floor(np.log(50 / (n * (1 - q))) / np.log(q)))
    observed = np.append(np.bincount(np.minimum(horizon, k), minlength=k + 1)[:k], 0)
    observed[k] = n - observed[:k].sum()
    expected = n * np.append(q ** np.arange(k) * (1 - q), q**k)
    assert expected.min() >= 50
    assert scipy.stats.chisquare(observed, expected).pvalue > 1e-3
    mean, var = q / (1 - q), q / (1 - q) ** 2
    assert abs(horizon.mean() - mean) < 4 * np.sqrt(var / n)
    for t in (1, 2, 5, 20):
        p = q**t
        assert abs((horizon >= t).mean() - p) < 4 * np.sqrt(p * (1 - p) / n) + 1e-12


def test_draw_noise_needs_exactly_one_of_gamma_and_horizon() -> None:
    """Neither or both of gamma and horizon is a ValueError."""
    task = make_task("mario")
    family = make_family("gaussian")
    with pytest.raises(ValueError):
        draw_noise(task, family, _rngs(0), 2)
    with pytest.raises(ValueError):
        draw_noise(task, family, _rngs(0), 2, gamma=0.9, horizon=5)


def test_fixed_horizon_gives_every_trajectory_exactly_h_steps() -> None:
    """With horizon=H on the never-terminating pendulum, every trajectory runs H steps."""
    task = make_task("pendulum")
    policy = Policy(make_family("cauchy"), MLPLocation(3, 1, (8,)), 0.5)
    rngs = _rngs(0, 1, 2)
    theta = np.stack([policy.initial_params(r) for r in rngs])
    xi = draw_noise(task, policy.family, rngs, 5, horizon=7)
    np.testing.assert_array_equal(xi.horizon, np.full(15, 6))
    assert xi.noise.shape == (15 * 7, 1)
    batch = rollout(task, policy, theta, xi)
    np.testing.assert_array_equal(batch.length, np.full(15, 7))
    assert batch.env_steps == 15 * 7
    np.testing.assert_array_equal(batch.steps_per_seed(), [35, 35, 35])
    assert not batch.terminated.any()


def test_rollout_matches_step_by_step_reference() -> None:
    """Each trajectory runs min(T+1, steps to termination) steps, exactly as a one-by-one loop."""
    task = make_task("mario")
    policy = _linear_policy(task, "gaussian", 0.05)
    theta = np.array([[0.0, -0.03], [0.01, -0.02], [0.0, -0.05]])
    xi = draw_noise(task, policy.family, _rngs(3, 4, 5), 20, gamma=0.95)
    batch = rollout(task, policy, theta, xi)
    reference = _reference_rollout(task, policy, theta, xi)

    lengths = np.array([len(r["reward"]) for r in reference])
    np.testing.assert_array_equal(batch.length, lengths)
    np.testing.assert_array_equal(batch.length, np.minimum(batch.length, xi.horizon + 1))
    np.testing.assert_array_equal(batch.terminated, [bool(r["terminated"]) for r in reference])
    # Both ways of ending occur in this batch: by termination and by the horizon.
    assert batch.terminated.any() and not batch.terminated.all()
    assert (batch.length[batch.terminated] <= xi.horizon[batch.terminated]).any()
    np.testing.assert_array_equal(
        batch.length[~batch.terminated], xi.horizon[~batch.terminated] + 1
    )

    assert batch.env_steps == lengths.sum() == len(batch.reward) == len(batch.obs)
    np.testing.assert_array_equal(batch.steps_per_seed(), lengths.reshape(3, 20).sum(1))
    np.testing.assert_allclose(batch.obs, np.concatenate([r["obs"] for r in reference]))
    np.testing.assert_allclose(batch.action, np.concatenate([r["action"] for r in reference]))
    np.testing.assert_array_equal(batch.reward, np.concatenate([r["reward"] for r in reference]))
    np.testing.assert_array_equal(batch.episode_return, [r["reward"].sum() for r in reference])
    np.testing.assert_array_equal(batch.events["coin"], batch.episode_return > 0)


def test_no_step_is_recorded_after_a_terminal_transition() -> None:
    """Replaying every recorded step, the terminal ones are exactly the last steps of terminated
    trajectories."""
    task = make_task("mario")
    policy = _linear_policy(task, "cauchy", 0.05)
    theta = np.array([[0.0, -0.04]])
    xi = draw_noise(task, policy.family, _rngs(11), 64, gamma=0.97)
    batch = rollout(task, policy, theta, xi)
    replay = task.step(batch.obs, batch.action)  # Mario observes its state
    last = np.cumsum(batch.length) - 1
    is_last = np.zeros(batch.env_steps, dtype=bool)
    is_last[last] = True
    assert replay.terminated.any()
    np.testing.assert_array_equal(replay.terminated, is_last & batch.terminated[batch.trajectory])
    np.testing.assert_array_equal(replay.reward, batch.reward)


def test_layout_is_trajectory_major_with_time_in_order() -> None:
    """Steps are grouped trajectory by trajectory, seed-major, with t = 0..len-1 within each."""
    task = make_task("mario")
    policy = _linear_policy(task, "cauchy", 0.05)
    theta = np.array([[0.0, -0.02], [0.0, -0.04]])
    xi = draw_noise(task, policy.family, _rngs(0, 1), 6, gamma=0.95)
    batch = rollout(task, policy, theta, xi)
    n = 12
    np.testing.assert_array_equal(batch.trajectory, np.repeat(np.arange(n), batch.length))
    np.testing.assert_array_equal(batch.seed, batch.trajectory // 6)
    np.testing.assert_array_equal(batch.t, np.concatenate([np.arange(k) for k in batch.length]))
    # The first step of each trajectory starts from its initial state.
    firsts = np.concatenate([[0], np.cumsum(batch.length)[:-1]])
    np.testing.assert_array_equal(batch.obs[firsts], xi.initial_state)


def _hand_batch(lengths: np.ndarray, rewards: np.ndarray, num_seeds: int) -> Batch:
    n = len(lengths)
    traj = np.repeat(np.arange(n), lengths)
    steps = int(lengths.sum())
    return Batch(
        num_seeds=num_seeds,
        batch_size=n // num_seeds,
        obs=np.zeros((steps, 1)),
        action=np.zeros((steps, 1)),
        reward=rewards,
        t=np.concatenate([np.arange(k) for k in lengths]),
        trajectory=traj,
        seed=traj // (n // num_seeds),
        length=lengths,
        episode_return=np.bincount(traj, rewards, n),
        terminated=np.zeros(n, dtype=bool),
        events={},
    )


@pytest.mark.parametrize("discount", [1.0, 0.9, np.sqrt(0.99)])
def test_reward_to_go_matches_brute_force(discount: float) -> None:
    """reward_to_go(d) at step t is Σ_{t' ≥ t} d^{t'} r_{t'} within the trajectory only."""
    rng = np.random.default_rng(7)
    lengths = rng.integers(1, 30, size=12)
    rewards = np.where(rng.random(lengths.sum()) < 0.3, rng.normal(0, 100, lengths.sum()), 0.0)
    # The last trajectory of each seed ends with a reward-free stretch.
    rewards[np.cumsum(lengths)[5] - 1] = 0.0
    batch = _hand_batch(lengths, rewards, num_seeds=2)
    rtg = batch.reward_to_go(discount)

    expected, start = [], 0
    for k in lengths:
        r = rewards[start : start + k]
        for t in range(k):
            expected.append(sum(discount**u * r[u] for u in range(t, k)))
        start += k
    np.testing.assert_allclose(rtg, expected, rtol=1e-12, atol=1e-9)
    # Where no reward follows within the trajectory, the weight is exactly zero.
    start = 0
    for k in lengths:
        r = rewards[start : start + k]
        nonzero = np.flatnonzero(r)
        tail_from = nonzero[-1] + 1 if nonzero.size else 0
        assert np.all(rtg[start + tail_from : start + k] == 0.0)
        start += k


def test_same_noise_same_theta_gives_identical_batches() -> None:
    """Playing one RolloutNoise twice under the same θ reproduces the batch exactly."""
    task = make_task("pmc")
    policy = _linear_policy(task, "cauchy", 0.5)
    theta = np.array([[0.3, 1.0], [-0.2, -0.5]])
    xi = draw_noise(task, policy.family, _rngs(1, 2), 8, gamma=0.99)
    _assert_batches_equal(rollout(task, policy, theta, xi), rollout(task, policy, theta, xi))


def test_coupled_pair_shares_horizons_states_and_noise() -> None:
    """Under two θ the same ξ gives the same horizons, initial states and standardized noise."""
    task = make_task("pendulum")
    policy = _linear_policy(task, "gaussian", 0.4)
    theta_a = np.array([[0.1, -0.2, 0.05, 0.0]])
    theta_b = np.array([[-0.3, 0.4, 0.0, 0.2]])
    xi = draw_noise(task, policy.family, _rngs(9), 10, gamma=0.9)
    a, b = rollout(task, policy, theta_a, xi), rollout(task, policy, theta_b, xi)
    np.testing.assert_array_equal(a.length, xi.horizon + 1)
    np.testing.assert_array_equal(b.length, xi.horizon + 1)
    firsts = np.concatenate([[0], np.cumsum(a.length)[:-1]])
    np.testing.assert_array_equal(a.obs[firsts], b.obs[firsts])
    np.testing.assert_array_equal(a.obs[firsts], task.observe(xi.initial_state))
    for batch, theta in ((a, theta_a), (b, theta_b)):
        mu = policy.numpy_mean_action(theta, batch.obs, batch.seed)
        np.testing.assert_allclose((batch.action - mu) / 0.4, xi.noise, atol=1e-12)
    assert not np.allclose(a.action, b.action)


def test_seed_noise_is_the_same_alone_or_in_a_group() -> None:
    """Noise drawn for rngs [r0, r1] is that of [r0] followed by that of [r1]."""
    task = make_task("pendulum")
    family = make_family("cauchy")
    both = draw_noise(task, family, _rngs(0, 1), 5, gamma=0.95)
    alone = [draw_noise(task, family, _rngs(s), 5, gamma=0.95) for s in (0, 1)]
    np.testing.assert_array_equal(both.horizon, np.concatenate([x.horizon for x in alone]))
    np.testing.assert_array_equal(
        both.initial_state, np.concatenate([x.initial_state for x in alone])
    )
    np.testing.assert_array_equal(both.noise, np.concatenate([x.noise for x in alone]))
    split = int(alone[0].noise.shape[0])
    np.testing.assert_array_equal(both.offset[5:], alone[1].offset + split)
    assert both.num_seeds == 2 and both.batch_size == 5


def test_seed_batch_is_the_same_alone_or_in_a_group() -> None:
    """Seed k's trajectories and reward-to-go do not depend on the seeds batched with it."""
    task = make_task("pmc")
    policy = _linear_policy(task, "cauchy", 3.0)
    theta = np.array([[0.5, -1.0], [0.2, 2.0], [-0.4, 0.5]])
    group = rollout(
        task, policy, theta, draw_noise(task, policy.family, _rngs(0, 1, 2), 6, gamma=0.99)
    )
    for k in range(3):
        alone = rollout(
            task, policy, theta[k : k + 1], draw_noise(task, policy.family, _rngs(k), 6, gamma=0.99)
        )
        mine = group.seed == k
        for name in ("obs", "action", "reward", "t"):
            np.testing.assert_array_equal(getattr(group, name)[mine], getattr(alone, name))
        np.testing.assert_array_equal(group.length[6 * k : 6 * k + 6], alone.length)
        np.testing.assert_array_equal(
            group.reward_to_go(0.99**0.5)[mine], alone.reward_to_go(0.99**0.5)
        )


@pytest.mark.parametrize(("env", "sigma", "scale"), [("pmc", 60.0, 0.1), ("mario", 0.5, 1.0)])
def test_env_gets_clipped_actions_batch_keeps_unclipped(
    env: str, sigma: float, scale: float
) -> None:
    """Batch.action is the raw sample μ + σε; the state moves by the clipped action."""
    task = make_task(env)
    policy = _linear_policy(task, "gaussian", sigma)
    theta = np.zeros((1, 2))
    xi = draw_noise(task, policy.family, _rngs(5), 16, gamma=0.95)
    batch = rollout(task, policy, theta, xi)
    np.testing.assert_allclose(batch.action, sigma * xi.noise[_noise_index(xi, batch)])
    high = task.action_high[0]
    assert (np.abs(batch.action) > high).mean() > 0.3
    low_s, high_s = task.observation_low[0], task.observation_high[0]
    expected_next = np.clip(batch.obs + scale * np.clip(batch.action, -high, high), low_s, high_s)
    inner = batch.t[1:] > 0  # consecutive steps of the same trajectory
    np.testing.assert_allclose(batch.obs[1:][inner], expected_next[:-1][inner])
    if env == "pmc":
        plain = ~batch.terminated[batch.trajectory]
        cost = -0.001 * np.clip(batch.action[:, 0], -high, high) ** 2
        np.testing.assert_allclose(batch.reward[plain], cost[plain])


def _noise_index(xi: RolloutNoise, batch: Batch) -> np.ndarray:
    """Index into ``xi.noise`` of every recorded step."""
    return xi.offset[batch.trajectory] + batch.t


def _two_trajectories(values: np.ndarray, lengths: list[int]) -> Batch:
    """A one-seed batch of trajectories with the given lengths and per-step ``values`` as
    rewards (only the layout matters to the within-trajectory sums)."""
    n = int(sum(lengths))
    traj = np.repeat(np.arange(len(lengths)), lengths)
    t = np.concatenate([np.arange(k) for k in lengths])
    return Batch(
        num_seeds=1,
        batch_size=len(lengths),
        obs=np.zeros((n, 1)),
        action=np.zeros((n, 1)),
        reward=values,
        t=t,
        trajectory=traj,
        seed=np.zeros(n, dtype=np.int64),
        length=np.array(lengths, dtype=np.int64),
        episode_return=np.bincount(traj, values),
        terminated=np.zeros(len(lengths), dtype=bool),
        events={},
    )


def test_a_huge_value_in_one_trajectory_leaves_the_others_sums_exact() -> None:
    """Sums run inside each trajectory: [1, 1, 1 | 1e17, 1] gives [3, 2, 1 | 1e17 + 1, 1],
    not [0, 0, 0, ...] as a difference of batch-wide sums would."""
    values = np.array([1.0, 1.0, 1.0, 1e17, 1.0])
    batch = _two_trajectories(values, [3, 2])
    np.testing.assert_array_equal(batch.suffix_sums(values), [3.0, 2.0, 1.0, 1e17 + 1.0, 1.0])
    np.testing.assert_array_equal(batch.prefix_sums(values), [1.0, 2.0, 3.0, 1e17, 1e17 + 1.0])
    reversed_values = values[::-1].copy()  # the huge value first: the later trajectory's sums
    batch = _two_trajectories(reversed_values, [2, 3])
    np.testing.assert_array_equal(batch.prefix_sums(reversed_values), [1.0, 1e17 + 1, 1, 2, 3])
