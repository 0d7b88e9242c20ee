"""The Stable-Baselines3 integration: the distribution against scipy, and the policy inside SB3.

In the spirit of SB3's own distribution tests (log-prob against a reference, sample quantiles,
entropy) plus its algorithm tests (learn, predict, save/load, same-seed determinism).
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import scipy.stats
import torch
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv

import htspg  # noqa: F401  (registers the htspg/* envs)
from htspg.distributions import Family, family_names, make_family
from htspg.errors import HtspgError
from htspg.sb3 import HeavyTailedDistribution, HeavyTailedPolicy

#: every registered family with its default shape, plus non-default shapes of the shaped ones
CASES: list[tuple[str, dict[str, float]]] = [(name, {}) for name in family_names()] + [
    ("student-t", {"nu": 1.5}),
    ("student-t", {"nu": 5.0}),
    ("gen-gaussian", {"shape": 0.8}),
]
CASE_IDS = [name + "".join(f"-{k}={v}" for k, v in p.items()) for name, p in CASES]
LOCS = [0.5, -2.0, 0.0]
LOG_STDS = [math.log(0.3), 0.0, math.log(4.0)]
PPO_SMALL: dict[str, Any] = {"n_steps": 64, "batch_size": 64, "n_epochs": 2}


@pytest.fixture(autouse=True, scope="module")
def _one_thread() -> Iterator[None]:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _distribution(
    family: Family, loc: torch.Tensor, log_std: torch.Tensor
) -> HeavyTailedDistribution:
    return HeavyTailedDistribution(loc.shape[-1], family).proba_distribution(loc, log_std)


def _params(batch: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """Locations ``[batch, 3]`` (one per action dimension) and log-scales ``[3]``, float64."""
    loc = torch.tensor(LOCS, dtype=torch.float64).repeat(batch, 1)
    return loc, torch.tensor(LOG_STDS, dtype=torch.float64)


def _model(algo: type, env: Any, family: str = "cauchy", **kwargs: Any) -> Any:
    policy_kwargs = {"family": family, **kwargs.pop("policy_kwargs", {})}
    if algo is PPO:
        kwargs = {**PPO_SMALL, **kwargs}
    return algo(HeavyTailedPolicy, env, policy_kwargs=policy_kwargs, device="cpu", **kwargs)


def _vec(env_id: str, n_envs: int = 1, seed: int = 0) -> DummyVecEnv:
    # a callable, not the id: SB3 would make string ids with render_mode="rgb_array", which
    # the htspg tasks do not offer (Gymnasium warns)
    return make_vec_env(lambda: gym.make(env_id), n_envs=n_envs, seed=seed, vec_env_cls=DummyVecEnv)


def _observations(env_id: str, n: int = 8) -> np.ndarray:
    space = gym.make(env_id).observation_space
    space.seed(0)
    return np.stack([space.sample() for _ in range(n)])


def _parameters(model: Any) -> list[torch.Tensor]:
    return [p.detach().clone() for p in model.policy.parameters()]


def test_missing_stable_baselines3_says_what_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without SB3, importing htspg.sb3 fails with an ImportError naming the extra."""
    for name in list(sys.modules):
        if name == "stable_baselines3" or name.startswith("stable_baselines3."):
            monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.delitem(sys.modules, "htspg.sb3")
    with pytest.raises(ImportError, match=r"install htspg\[sb3\]") as info:
        importlib.import_module("htspg.sb3")
    assert isinstance(info.value, HtspgError)
    assert info.value.name == "stable_baselines3"


@pytest.mark.parametrize(("name", "params"), CASES, ids=CASE_IDS)
def test_log_prob_is_scipy_logpdf_summed_over_dimensions(
    name: str, params: dict[str, float]
) -> None:
    """log_prob of [batch, 3] actions equals the sum of scipy's logpdf over the dimensions."""
    family = make_family(name, **params)
    # far tails up to 30 scales (the families' own tests go to 1e3, where scipy underflows)
    z = np.array([-30.0, -7.0, -2.0, -0.3, 0.0, 0.7, 3.0, 12.0, 30.0])
    loc, log_std = _params(batch=len(z))
    scale = log_std.exp().numpy()
    actions = loc.numpy() + scale * np.stack([z, z[::-1], np.roll(z, 3)], axis=1)
    ours = _distribution(family, loc, log_std).log_prob(torch.from_numpy(actions))
    expected = sum(family.scipy(LOCS[d], scale[d]).logpdf(actions[:, d]) for d in range(len(LOCS)))
    assert ours.shape == (len(z),)
    np.testing.assert_allclose(ours.numpy(), expected, rtol=1e-7, atol=1e-8)


@pytest.mark.parametrize(("name", "params"), CASES, ids=CASE_IDS)
def test_entropy_is_scipy_entropy_summed_over_dimensions(
    name: str, params: dict[str, float]
) -> None:
    """Every registered family has a closed-form entropy; it matches scipy's, per row."""
    family = make_family(name, **params)
    assert family.closed_form_entropy
    loc, log_std = _params(batch=4)
    loc = loc + torch.arange(4.0, dtype=torch.float64)[:, None]  # entropy ignores the location
    ours = _distribution(family, loc, log_std).entropy()
    assert ours is not None and ours.shape == (4,)
    expected = sum(float(family.scipy(0.0, math.exp(s)).entropy()) for s in LOG_STDS)
    np.testing.assert_allclose(ours.numpy(), expected, rtol=1e-7)


def test_entropy_is_none_without_a_closed_form() -> None:
    """A family without a closed form gives None, SB3's signal to estimate it."""
    family = dataclasses.replace(make_family("cauchy"), closed_form_entropy=False)
    assert _distribution(family, *_params()).entropy() is None


@pytest.mark.parametrize(
    ("name", "params"),
    [
        ("cauchy", {}),
        ("student-t", {}),
        ("student-t", {"nu": 1.5}),
        ("laplace", {}),
        ("gen-gaussian", {}),
    ],
    ids=["cauchy", "student-t", "student-t-nu=1.5", "laplace", "gen-gaussian"],
)
def test_sample_quantiles_match_scipy(name: str, params: dict[str, float]) -> None:
    """Samples pass a KS test against scipy in every dimension, and are not clipped."""
    family = make_family(name, **params)
    torch.manual_seed(0)
    n = 20_000
    loc, log_std = _params(batch=n)
    samples = _distribution(family, loc, log_std).sample().numpy()
    assert samples.shape == (n, 3)
    for d in range(3):
        reference = family.scipy(LOCS[d], math.exp(LOG_STDS[d]))
        assert scipy.stats.kstest(samples[:, d], reference.cdf).pvalue > 1e-3
        # far tails are reached, as often as the reference says (no clipping, no truncation)
        far = reference.ppf(0.999)
        assert 5 <= (samples[:, d] > far).sum() <= 45


def test_mode_is_the_location_and_params_helpers_agree() -> None:
    """mode() and deterministic actions are the location; the *_from_params helpers agree."""
    family = make_family("student-t", nu=3.0)
    loc, log_std = _params(batch=5)
    dist = HeavyTailedDistribution(3, family)
    assert torch.equal(dist.actions_from_params(loc, log_std, deterministic=True), loc)
    assert torch.equal(dist.mode(), loc)
    torch.manual_seed(1)
    actions, log_prob = dist.log_prob_from_params(loc, log_std)
    assert actions.shape == (5, 3) and not torch.equal(actions, loc)
    torch.testing.assert_close(log_prob, dist.log_prob(actions))
    assert not torch.equal(dist.get_actions(), dist.get_actions())


def test_gaussian_family_equals_sb3_diag_gaussian() -> None:
    """With the gaussian family the distribution is SB3's own diagonal Gaussian."""
    loc, log_std = _params(batch=6)
    ours = _distribution(make_family("gaussian"), loc, log_std)
    theirs = DiagGaussianDistribution(3).proba_distribution(loc, log_std)
    torch.manual_seed(2)
    actions = ours.sample()
    torch.manual_seed(2)
    assert torch.equal(actions, theirs.sample())
    torch.testing.assert_close(ours.log_prob(actions), theirs.log_prob(actions))
    torch.testing.assert_close(ours.entropy(), theirs.entropy())


def test_score_reaches_location_and_log_scale() -> None:
    """log_prob is differentiable in the location and the log-scale (the score of eq. 9)."""
    loc = torch.tensor([[0.2, -0.1]], requires_grad=True)
    log_std = torch.tensor([0.0, -1.0], requires_grad=True)
    dist = _distribution(make_family("cauchy"), loc, log_std)
    dist.log_prob(torch.tensor([[1.2, 0.4]])).sum().backward()
    z = np.array([1.0, 0.5 / math.exp(-1.0)])
    scale = np.array([1.0, math.exp(-1.0)])
    # d/dμ log p = 2z / (σ (1 + z²)) and d/dlog σ log p = (z² - 1) / (1 + z²) for the Cauchy
    np.testing.assert_allclose(loc.grad.numpy()[0], 2 * z / (scale * (1 + z**2)), rtol=1e-5)
    np.testing.assert_allclose(log_std.grad.numpy(), (z**2 - 1) / (1 + z**2), rtol=1e-5)


def test_proba_distribution_net_is_a_linear_head_and_a_log_scale() -> None:
    """The network: a linear location head and a learnable state-independent log-scale."""
    head, log_std = HeavyTailedDistribution(2, make_family("cauchy")).proba_distribution_net(
        latent_dim=7, log_std_init=-0.5
    )
    assert isinstance(head, torch.nn.Linear) and (head.in_features, head.out_features) == (7, 2)
    assert log_std.requires_grad and torch.equal(log_std.detach(), torch.full((2,), -0.5))


def test_policy_uses_the_family_with_sb3_networks() -> None:
    """The built policy has SB3's heads, the family's distribution, and log_std_init."""
    env = gym.make("Pendulum-v1")
    policy = HeavyTailedPolicy(
        env.observation_space,
        env.action_space,
        lambda _: 3e-4,
        family="student-t",
        family_kwargs={"nu": 3},
        log_std_init=-1.0,
        net_arch=[16],
    )
    assert isinstance(policy.action_dist, HeavyTailedDistribution)
    assert policy.action_dist.family.params == {"nu": 3.0}
    assert (policy.action_net.in_features, policy.action_net.out_features) == (16, 1)
    assert torch.equal(policy.log_std.detach(), torch.tensor([-1.0]))
    assert any(p is policy.log_std for p in policy.optimizer.param_groups[0]["params"])
    obs = torch.from_numpy(_observations("Pendulum-v1"))
    dist = policy.get_distribution(obs)
    assert isinstance(dist.distribution, torch.distributions.StudentT)
    assert float(dist.distribution.df[0, 0]) == 3.0


@pytest.mark.parametrize(
    ("kwargs", "action_space", "message"),
    [
        ({"family": "pareto"}, gym.spaces.Box(-1, 1, (1,)), "unknown policy family"),
        ({"family": "student-t", "family_kwargs": {"nu": -1}}, gym.spaces.Box(-1, 1, (1,)), "nu"),
        ({"family": "cauchy", "use_sde": True}, gym.spaces.Box(-1, 1, (1,)), "gSDE"),
        ({"family": "cauchy"}, gym.spaces.Discrete(3), "Box"),
    ],
    ids=["unknown-family", "bad-nu", "gsde", "discrete"],
)
def test_policy_rejects_what_it_cannot_do(
    kwargs: dict[str, Any], action_space: gym.spaces.Space, message: str
) -> None:
    """Unknown families, bad shapes, gSDE and non-Box actions are clear HtspgErrors."""
    observation_space = gym.spaces.Box(-1, 1, (2,))
    with pytest.raises(HtspgError, match=message):
        HeavyTailedPolicy(observation_space, action_space, lambda _: 3e-4, **kwargs)


@pytest.mark.parametrize(
    ("algo", "env_id", "family", "n_envs"),
    [
        (PPO, "htspg/Mario1D-v0", "cauchy", 1),
        (A2C, "htspg/Mario1D-v0", "student-t", 4),
        (PPO, "Pendulum-v1", "laplace", 4),
        (A2C, "Pendulum-v1", "gen-gaussian", 1),
    ],
    ids=["ppo-mario", "a2c-mario-vec4", "ppo-pendulum-vec4", "a2c-pendulum"],
)
def test_learn_and_predict_in_sb3(algo: type, env_id: str, family: str, n_envs: int) -> None:
    """A tiny learn() with SB3's PPO/A2C, single and DummyVecEnv envs, moves the scale too."""
    env = _vec(env_id, n_envs)
    model = _model(algo, env, family, seed=0)
    log_std_before = model.policy.log_std.detach().clone()
    model.learn(256)
    assert model.num_timesteps >= 256
    assert all(torch.isfinite(p).all() for p in model.policy.parameters())
    assert not torch.equal(model.policy.log_std.detach(), log_std_before)
    actions, _ = model.predict(env.reset())
    space = env.action_space
    assert actions.shape == (n_envs, *space.shape)
    assert np.all((actions >= space.low) & (actions <= space.high))
    mean_return, _ = evaluate_policy(model, env, n_eval_episodes=n_envs, deterministic=True)
    assert np.isfinite(mean_return)


def test_rollout_buffer_keeps_the_unclipped_sample() -> None:
    """SB3 clips only what it sends to the env; the stored (scored) actions are unclipped."""
    model = _model(PPO, _vec("htspg/Mario1D-v0"), "cauchy", seed=0)
    model.learn(64)
    stored = model.rollout_buffer.actions
    assert np.abs(stored).max() > 10 * model.action_space.high.max()


def test_predict_deterministic_is_the_location_clipped_to_the_box() -> None:
    """predict(deterministic=True) is the location μ(s), clipped to the Box by SB3."""
    model = _model(PPO, _vec("htspg/Mario1D-v0"), "cauchy", seed=0)
    policy = model.policy
    obs = _observations("htspg/Mario1D-v0")
    with torch.no_grad():
        latent = policy.mlp_extractor.forward_actor(policy.extract_features(torch.from_numpy(obs)))
        location = policy.action_net(latent).numpy()
    predicted, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(predicted, location, rtol=1e-6)
    with torch.no_grad():
        policy.action_net.bias.fill_(5.0)  # a location outside the Box [-0.1, 0.1]
        unclipped, _, _ = policy(torch.from_numpy(obs), deterministic=True)
    predicted, _ = model.predict(obs, deterministic=True)
    assert np.all(predicted == model.action_space.high)
    assert np.all(unclipped.numpy() > 4.0)


def test_save_load_gives_identical_predictions(tmp_path: Path) -> None:
    """model.save -> PPO.load (and policy.save -> load) keep the family and every prediction."""
    model = _model(
        PPO, _vec("Pendulum-v1"), "student-t", policy_kwargs={"family_kwargs": {"nu": 3.0}}
    )
    model.learn(128)
    model.save(tmp_path / "model.zip")
    model.policy.save(str(tmp_path / "policy.pt"))
    loaded = PPO.load(tmp_path / "model.zip", device="cpu")
    policy = HeavyTailedPolicy.load(str(tmp_path / "policy.pt"), device="cpu")
    assert isinstance(loaded.policy, HeavyTailedPolicy)
    for other in (loaded.policy, policy):
        assert other.action_dist.family.name == "student-t"
        assert other.action_dist.family.params == {"nu": 3.0}
    obs = _observations("Pendulum-v1")
    expected, _ = model.predict(obs, deterministic=True)
    for predictor in (loaded, policy):
        np.testing.assert_array_equal(predictor.predict(obs, deterministic=True)[0], expected)
    torch.manual_seed(7)
    expected, _ = model.predict(obs)
    for predictor in (loaded, policy):
        torch.manual_seed(7)
        np.testing.assert_array_equal(predictor.predict(obs)[0], expected)
    loaded.set_env(_vec("Pendulum-v1", seed=1))
    loaded.learn(64)
    assert loaded.num_timesteps >= 64


def test_same_seed_twice_gives_identical_parameters() -> None:
    """Two learn() runs with the same seed end with identical parameters; another seed does not."""

    def run(seed: int) -> list[torch.Tensor]:
        model = _model(PPO, _vec("Pendulum-v1"), "cauchy", seed=seed)
        model.learn(256)
        return _parameters(model)

    first, second, other = run(3), run(3), run(4)
    assert all(torch.equal(a, b) for a, b in zip(first, second, strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(first, other, strict=True))


def test_entropy_bonus_without_closed_form_is_the_log_prob_estimate() -> None:
    """With entropy None, PPO's entropy loss is mean(log_prob): close to -H, but not exactly."""
    cauchy = make_family("cauchy")

    def entropy_loss(family: Family) -> float:
        model = _model(PPO, _vec("Pendulum-v1"), "cauchy", seed=0, ent_coef=0.01)
        model.policy.action_dist = HeavyTailedDistribution(1, family)
        model.learn(64)
        return float(model.logger.name_to_value["train/entropy_loss"])

    closed_form = entropy_loss(cauchy)
    estimated = entropy_loss(dataclasses.replace(cauchy, closed_form_entropy=False))
    # σ barely moves in one update, so the closed form is -log(4π σ) ≈ -log(4π)
    assert closed_form == pytest.approx(-math.log(4 * math.pi), abs=0.01)
    assert estimated != closed_form
    assert estimated == pytest.approx(closed_form, abs=1.0)


@pytest.mark.parametrize("name", ["cauchy", "student-t", "laplace"])
def test_log_prob_entropy_estimate_has_no_expected_gradient_in_the_scale(name: str) -> None:
    """Why the fallback is weak: at the sampling policy, E ∇ -log p(a) = 0 (the score has zero
    mean), while the closed-form entropy log σ + const has gradient 1 per log-scale."""
    family = make_family(name)
    torch.manual_seed(0)
    n = 100_000
    loc = torch.zeros(n, 2, dtype=torch.float64)
    log_std = torch.tensor([0.0, -1.0], dtype=torch.float64, requires_grad=True)
    dist = _distribution(family, loc, log_std)
    actions = dist.sample().detach()
    (estimate_grad,) = torch.autograd.grad(
        -dist.log_prob(actions).mean(), log_std, retain_graph=True
    )
    (closed_form_grad,) = torch.autograd.grad(dist.entropy().mean(), log_std)
    np.testing.assert_allclose(estimate_grad.numpy(), 0.0, atol=0.02)
    np.testing.assert_allclose(closed_form_grad.numpy(), 1.0, rtol=1e-9)


class ReachOrigin(gym.Env):
    """A dense-reward 1-D task PPO solves: x' = x + 0.1 a, reward -|x'|, 30 steps from |x| ≤ 1."""

    observation_space = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start at x ~ U(-1, 1)."""
        super().reset(seed=seed)
        self.x = float(self.np_random.uniform(-1.0, 1.0))
        self.t = 0
        return np.array([self.x], np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Move by 0.1 a (a already clipped to [-1, 1] by SB3)."""
        self.x = float(np.clip(self.x + 0.1 * float(action[0]), -2.0, 2.0))
        self.t += 1
        return np.array([self.x], np.float32), -abs(self.x), False, self.t >= 30, {}


@pytest.mark.slow
@pytest.mark.parametrize("family", ["cauchy", "student-t"])
def test_ppo_with_heavy_tailed_policy_learns_reach_origin(family: str) -> None:
    """PPO with a heavy-tailed policy solves ReachOrigin within 30k steps.

    Standing still scores -15 on average and the optimum about -1.4; the learned deterministic
    policy must beat -4 over 50 evaluation episodes.
    """
    env = make_vec_env(ReachOrigin, n_envs=4, seed=0)
    model = PPO(
        HeavyTailedPolicy,
        env,
        policy_kwargs={"family": family, "net_arch": [32, 32]},
        n_steps=256,
        batch_size=128,
        learning_rate=1e-3,
        gamma=0.95,
        device="cpu",
        seed=0,
    )
    untrained, _ = evaluate_policy(model, env, n_eval_episodes=50, deterministic=True)
    model.learn(30_000)
    trained, _ = evaluate_policy(model, env, n_eval_episodes=50, deterministic=True)
    assert untrained < -10
    assert trained > -4
