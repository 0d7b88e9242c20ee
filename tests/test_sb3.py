"""The Stable-Baselines3 integration: the distributions against scipy, the policies inside SB3.

In the spirit of SB3's own distribution tests (log-prob against a reference, sample quantiles,
entropy) plus its algorithm tests (learn, predict, save/load, same-seed determinism), for the
PPO/A2C policy (``HeavyTailedPolicy``) and the SAC policy (``HeavyTailedSACPolicy``).
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import os
import pickle
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import scipy.special
import scipy.stats
import torch
from docs_examples import run_example, section_example
from stable_baselines3 import A2C, PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.distributions import (
    DiagGaussianDistribution,
    SquashedDiagGaussianDistribution,
)
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.torch_layers import CombinedExtractor
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.sac.policies import Actor, SACPolicy

import htspg  # noqa: F401  (registers the htspg/* envs)
from htspg import cli
from htspg.distributions import Family, family_names, make_family
from htspg.errors import HtspgError
from htspg.sb3 import (
    NU_MAX,
    NU_MIN,
    HeavyTailedActor,
    HeavyTailedDistribution,
    HeavyTailedPolicy,
    HeavyTailedSACPolicy,
    SquashedHeavyTailedDistribution,
)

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


@pytest.mark.parametrize(
    "cls", [HeavyTailedPolicy, HeavyTailedSACPolicy, HeavyTailedActor], ids=lambda c: c.__name__
)
def test_classes_keep_the_module_path_saved_models_name(cls: type) -> None:
    """SB3 pickles a policy class by its module path, and models saved before htspg.sb3 was a
    package name ``htspg.sb3.<class>``: the classes still answer to that path."""
    assert cls.__module__ == "htspg.sb3"
    payload = pickle.dumps(cls)
    assert b"htspg.sb3.sac" not in payload and b"htspg.sb3.actor_critic" not in payload
    assert pickle.loads(payload) is cls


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


# ---------------------------------------------------------------------------------------------
# SAC: HeavyTailedSACPolicy, its actor and the tanh-squashed distribution
# ---------------------------------------------------------------------------------------------

#: small SAC runs: learning starts early, small batches and networks
SAC_SMALL: dict[str, Any] = {"learning_starts": 50, "batch_size": 32}
SAC_NET: dict[str, Any] = {"net_arch": [32, 32]}
DOCS = Path(__file__).resolve().parents[1] / "docs" / "sb3.md"


def _squashed(
    family: Family, loc: torch.Tensor, log_std: torch.Tensor, epsilon: float = 1e-6
) -> SquashedHeavyTailedDistribution:
    """The squashed distribution at ``loc`` ``[batch, d]`` and ``log_std`` ``[d]`` (broadcast)."""
    log_std = log_std.expand(loc.shape)
    return SquashedHeavyTailedDistribution(loc.shape[-1], family, epsilon).proba_distribution(
        loc, log_std
    )


def _sac(env: Any, family: str = "cauchy", **kwargs: Any) -> SAC:
    policy_kwargs = {"family": family, **SAC_NET, **kwargs.pop("policy_kwargs", {})}
    return SAC(
        HeavyTailedSACPolicy,
        env,
        policy_kwargs=policy_kwargs,
        device="cpu",
        **{**SAC_SMALL, **kwargs},
    )


SQUASH_CASES = [*CASES, ("student-t", {"nu": 0.5})]
SQUASH_IDS = [*CASE_IDS, "student-t-nu=0.5"]


@pytest.mark.parametrize(("name", "params"), SQUASH_CASES, ids=SQUASH_IDS)
def test_squashed_log_prob_is_the_change_of_variables(name: str, params: dict[str, float]) -> None:
    """log π(a) for a = tanh(u) is scipy's log p(u) - log(1 - a²), and the derivative of the
    CDF P(tanh(u) ≤ a) = F(atanh a) taken by central differences; SB3's ε = 1e-6 shifts it by
    exactly -Σ log((1 - a² + ε) / (1 - a²)). (A family without a mean refuses ε = 0: there
    the exact log π is SB3's less that shift.)"""
    family = make_family(name, **params)
    z = np.array([-2.5, -1.0, -0.3, 0.0, 0.4, 1.2, 2.5])
    loc, log_std = _params(batch=len(z))
    scale = log_std.exp().numpy()
    u = loc.numpy() + scale * np.stack([z, z[::-1], np.roll(z, 3)], axis=1)
    a = np.tanh(u)
    shift = -np.log((1 - a**2 + 1e-6) / (1 - a**2)).sum(axis=1)
    sb3_form = _squashed(family, loc, log_std)
    sb3_epsilon = sb3_form.log_prob(torch.from_numpy(a), torch.from_numpy(u)).numpy()
    exact = _squashed(family, loc, log_std, epsilon=0.0) if _has_mean(family) else sb3_form
    ours = exact.log_prob(torch.from_numpy(a), torch.from_numpy(u)).numpy()
    if not _has_mean(family):
        ours = ours - shift
    references = [family.scipy(LOCS[d], scale[d]) for d in range(3)]
    formula = sum(references[d].logpdf(u[:, d]) - np.log1p(-(a[:, d] ** 2)) for d in range(3))
    # P(a in [tanh(u - δ), tanh(u + δ)]) / width: upper tails through sf and expit, so that
    # neither difference cancels near the bounds
    delta = 1e-6
    upper = u > 0
    numerical = 0.0
    for d in range(3):
        ref, x = references[d], u[:, d]
        mass = np.where(
            upper[:, d],
            ref.sf(x - delta) - ref.sf(x + delta),
            ref.cdf(x + delta) - ref.cdf(x - delta),
        )
        width = 2 * np.where(
            upper[:, d],
            scipy.special.expit(-2 * (x - delta)) - scipy.special.expit(-2 * (x + delta)),
            scipy.special.expit(2 * (x + delta)) - scipy.special.expit(2 * (x - delta)),
        )
        numerical = numerical + np.log(mass / width)
    assert ours.shape == (len(z),)
    np.testing.assert_allclose(ours, formula, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(ours, numerical, rtol=1e-5, atol=1e-5)
    # without u, it is recovered as atanh(a) (clipped inside (-1, 1), as SB3 does)
    from_actions = sb3_form.log_prob(torch.from_numpy(a)).numpy()
    np.testing.assert_allclose(from_actions, sb3_epsilon, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(sb3_epsilon - ours, shift, rtol=1e-6, atol=1e-12)


def test_squashed_gaussian_is_sb3s_squashed_diag_gaussian() -> None:
    """The gaussian family squashed is SB3's SquashedDiagGaussianDistribution bit for bit:
    samples under the same seed, log-probabilities, gradients and the mode."""
    loc = torch.tensor([[0.3, -1.0, 2.0]] * 64, requires_grad=True)
    log_std = torch.tensor([[-1.0, 0.0, 1.5]] * 64, requires_grad=True)
    ours = SquashedHeavyTailedDistribution(3, make_family("gaussian"))
    theirs = SquashedDiagGaussianDistribution(3)
    results = []
    for dist in (ours, theirs):
        torch.manual_seed(5)
        actions, log_prob = dist.log_prob_from_params(loc, log_std)
        grads = torch.autograd.grad((log_prob - actions.sum(1)).sum(), (loc, log_std))
        mode = dist.actions_from_params(loc, log_std, deterministic=True)
        results.append((actions, log_prob, *grads, mode, dist.log_prob(actions.detach())))
    for a, b in zip(*results, strict=True):
        assert torch.equal(a, b)
    assert ours.entropy() is None


def _has_mean(family: Family) -> bool:
    return math.isfinite(float(family.scipy().mean()))


#: (epsilon, family, params): both forms for every family, the exact one (ε = 0) only for
#: the families with a mean (the others refuse it)
BOUNDS_CASES = [
    pytest.param(epsilon, name, params, id=f"{form}-{case_id}")
    for epsilon, form in ((1e-6, "sb3-epsilon"), (0.0, "exact"))
    for (name, params), case_id in zip(SQUASH_CASES, SQUASH_IDS, strict=True)
    if epsilon > 0 or _has_mean(make_family(name, **params))
]


@pytest.mark.parametrize(("epsilon", "name", "params"), BOUNDS_CASES)
def test_squashed_samples_stay_in_bounds_and_never_nan(
    name: str, params: dict[str, float], epsilon: float
) -> None:
    """At SB3's widest scale (log σ = 2) and far-off locations, in float32 as SB3 runs it:
    every action lies in [-1, 1], log π and its gradients are finite; the heavy tails really
    saturate tanh (actions exactly ±1) and are handled without NaN."""
    family = make_family(name, **params)
    torch.manual_seed(0)
    n = 50_000
    loc = torch.tensor([[0.0, 4.0, -8.0]]).repeat(n, 1).requires_grad_()
    log_std = torch.full((n, 3), 2.0, requires_grad=True)
    dist = SquashedHeavyTailedDistribution(3, family, epsilon)
    actions, log_prob = dist.log_prob_from_params(loc, log_std)
    assert actions.dtype == torch.float32 and actions.shape == (n, 3)
    assert torch.all(actions.abs() <= 1.0)
    assert torch.isfinite(log_prob).all()
    assert torch.equal(actions, torch.tanh(dist.pre_tanh))
    loc_grad, log_std_grad = torch.autograd.grad(
        (0.2 * log_prob - actions.sum(1)).mean(), (loc, log_std)
    )
    assert torch.isfinite(loc_grad).all() and torch.isfinite(log_std_grad).all()
    saturated = (actions[:, 0].abs() == 1.0).float().mean().item()
    if family.heavy_tailed:
        assert saturated > 0.05
    if epsilon > 0:  # SB3's ε bounds the correction: log π ≤ log p(u) + d log(1/ε)
        base = dist.distribution.log_prob(dist.pre_tanh).sum(1)
        assert torch.all(log_prob <= base + 3 * math.log(1 / epsilon) + 1e-3)


@pytest.mark.parametrize(
    ("name", "params"),
    [("cauchy", {}), ("student-t", {}), ("laplace", {}), ("logistic", {}), ("gen-gaussian", {})],
    ids=["cauchy", "student-t", "laplace", "logistic", "gen-gaussian"],
)
def test_squashed_pre_tanh_samples_follow_the_family(name: str, params: dict[str, float]) -> None:
    """u = μ + σ ε passes a KS test against scipy in every dimension (gen-gaussian, without
    an rsample in torch, draws ε from its standard form)."""
    family = make_family(name, **params)
    torch.manual_seed(0)
    n = 20_000
    loc, log_std = _params(batch=n)
    dist = _squashed(family, loc, log_std)
    actions = dist.sample()
    u = dist.pre_tanh.numpy()
    for d in range(3):
        reference = family.scipy(LOCS[d], math.exp(LOG_STDS[d]))
        assert scipy.stats.kstest(u[:, d], reference.cdf).pvalue > 1e-3
    torch.testing.assert_close(actions, torch.tanh(dist.pre_tanh))
    assert torch.equal(dist.mode(), torch.tanh(loc))


@pytest.mark.parametrize("name", ["cauchy", "student-t", "laplace", "logistic", "gen-gaussian"])
def test_squashed_samples_are_reparameterized(name: str) -> None:
    """d E[tanh(μ + σ ε)] / dμ by autograd equals the finite difference under common random
    numbers: the gradient reaches the location (and the scale) through the action."""
    family = make_family(name)
    n = 20_000
    loc = torch.zeros(n, 1, dtype=torch.float64, requires_grad=True)
    log_std = torch.full((n, 1), -0.5, dtype=torch.float64, requires_grad=True)

    def mean_action(shift: float) -> torch.Tensor:
        torch.manual_seed(3)
        return (
            SquashedHeavyTailedDistribution(1, family)
            .actions_from_params(loc + shift, log_std)
            .mean()
        )

    grad_loc, grad_log_std = torch.autograd.grad(mean_action(0.0), (loc, log_std))
    delta = 1e-4
    with torch.no_grad():
        finite = (mean_action(delta) - mean_action(-delta)) / (2 * delta)
    assert grad_loc.sum().item() == pytest.approx(finite.item(), rel=1e-5)
    assert 0 < grad_loc.sum().item() <= 1.0
    assert torch.isfinite(grad_log_std).all() and grad_log_std.abs().sum() > 0


def test_learnable_nu_gets_a_gradient_through_the_sample() -> None:
    """With ν a tensor, torch's StudentT.rsample (through its Gamma sampler) and the density
    both reach ν."""
    torch.manual_seed(0)
    nu = torch.tensor([2.0, 5.0], requires_grad=True)
    dist = SquashedHeavyTailedDistribution(2, make_family("student-t"))
    loc, log_std = torch.zeros(4096, 2), torch.zeros(4096, 2)
    actions, log_prob = dist.log_prob_from_params(loc, log_std, nu=nu)
    assert isinstance(dist.distribution, torch.distributions.StudentT)
    (through_sample,) = torch.autograd.grad(actions.abs().mean(), nu, retain_graph=True)
    (total,) = torch.autograd.grad(log_prob.mean(), nu)
    assert torch.all(through_sample < 0)  # more degrees of freedom, lighter tails, smaller |a|
    assert torch.isfinite(total).all() and torch.all(total != 0)


def test_sac_policy_has_sb3s_networks_and_the_family() -> None:
    """SB3's SAC actor (latent MLP, μ and state-dependent log σ heads, log σ clamped to
    [-20, 2]) and critics; the actor's distribution is the squashed family."""
    env = gym.make("Pendulum-v1")
    policy = HeavyTailedSACPolicy(
        env.observation_space,
        env.action_space,
        lambda _: 3e-4,
        family="student-t",
        family_kwargs={"nu": 3},
        net_arch=[16],
    )
    actor = policy.actor
    assert isinstance(actor, HeavyTailedActor) and isinstance(actor, Actor)
    assert isinstance(policy, SACPolicy) and len(policy.critic.q_networks) == 2
    assert isinstance(actor.action_dist, SquashedHeavyTailedDistribution)
    assert actor.action_dist.family.params == {"nu": 3.0} and actor.nu is None
    assert (actor.mu.in_features, actor.mu.out_features) == (16, 1)
    assert isinstance(actor.log_std, torch.nn.Linear)
    obs = torch.from_numpy(_observations("Pendulum-v1"))
    with torch.no_grad():
        for bias, clamped in ((10.0, 2.0), (-50.0, -20.0)):
            actor.log_std.weight.zero_()
            actor.log_std.bias.fill_(bias)
            _, log_std, kwargs = actor.get_action_dist_params(obs)
            assert torch.all(log_std == clamped) and kwargs == {}
        actions = actor(obs)
    assert isinstance(actor.action_dist.distribution, torch.distributions.StudentT)
    assert float(actor.action_dist.distribution.df[0, 0]) == 3.0
    assert torch.all(actions.abs() <= 1.0)
    saved = policy._get_constructor_parameters()
    assert (saved["family"], saved["family_kwargs"]) == ("student-t", {"nu": 3.0})
    assert (saved["learn_nu"], saved["squash_epsilon"]) == (False, 1e-6)


def test_sac_gaussian_family_reproduces_sb3s_mlp_policy() -> None:
    """SAC(HeavyTailedSACPolicy, family="gaussian") is SAC("MlpPolicy") under the same seed:
    identical parameters, temperature and predictions after learning."""

    def run(policy: Any, policy_kwargs: dict[str, Any] | None) -> tuple[list[torch.Tensor], Any]:
        model = SAC(
            policy,
            _vec("Pendulum-v1"),
            policy_kwargs=policy_kwargs,
            seed=0,
            device="cpu",
            **SAC_SMALL,
        )
        model.learn(300)
        torch.manual_seed(1)
        actions, _ = model.predict(_observations("Pendulum-v1"))
        return [*_parameters(model), model.log_ent_coef.detach().clone()], actions

    theirs, their_actions = run("MlpPolicy", SAC_NET)
    ours, our_actions = run(HeavyTailedSACPolicy, {"family": "gaussian", **SAC_NET})
    assert len(ours) == len(theirs)
    assert all(torch.equal(a, b) for a, b in zip(ours, theirs, strict=True))
    np.testing.assert_array_equal(our_actions, their_actions)


def test_sac_predict_deterministic_is_tanh_of_the_location_rescaled() -> None:
    """predict(deterministic=True) is tanh(μ(s)) rescaled to the Box (Pendulum's ±2); sampled
    actions stay inside the Box even with the widest Cauchy."""
    model = _sac(_vec("Pendulum-v1"), "cauchy", seed=0)
    actor = model.actor
    obs = _observations("Pendulum-v1", n=64)
    with torch.no_grad():
        location = actor.mu(
            actor.latent_pi(actor.extract_features(torch.from_numpy(obs), actor.features_extractor))
        )
    predicted, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(predicted, 2.0 * np.tanh(location.numpy()), rtol=1e-6, atol=1e-7)
    with torch.no_grad():
        actor.log_std.bias.fill_(5.0)  # clamped to log σ = 2
    sampled = np.concatenate([model.predict(obs)[0] for _ in range(50)])
    assert np.all(np.abs(sampled) <= 2.0) and np.isfinite(sampled).all()
    assert np.mean(np.abs(sampled) == 2.0) > 0.05  # saturated, at the bounds


@pytest.mark.parametrize(
    ("kwargs", "action_space", "message"),
    [
        ({"family": "pareto"}, gym.spaces.Box(-1, 1, (1,)), "unknown policy family"),
        ({"family": "student-t", "family_kwargs": {"nu": -1}}, gym.spaces.Box(-1, 1, (1,)), "nu"),
        ({"family": "cauchy", "use_sde": True}, gym.spaces.Box(-1, 1, (1,)), "gSDE"),
        ({"family": "cauchy"}, gym.spaces.Discrete(3), "Box"),
        ({"family": "cauchy", "learn_nu": True}, gym.spaces.Box(-1, 1, (1,)), "student-t"),
        (
            {"family": "student-t", "family_kwargs": {"nu": 0.5}, "learn_nu": True},
            gym.spaces.Box(-1, 1, (1,)),
            r"\[1, 100\]",
        ),
        ({"family": "cauchy", "squash_epsilon": -1e-6}, gym.spaces.Box(-1, 1, (1,)), "epsilon"),
    ],
    ids=["unknown-family", "bad-nu", "gsde", "discrete", "learn-nu-cauchy", "learn-nu-low", "eps"],
)
def test_sac_policy_rejects_what_it_cannot_do(
    kwargs: dict[str, Any], action_space: gym.spaces.Space, message: str
) -> None:
    """Unknown families, bad shapes, gSDE, non-Box actions, a learnable ν outside the
    Student-t or its range, and a negative squashing ε are clear HtspgErrors."""
    observation_space = gym.spaces.Box(-1, 1, (2,))
    with pytest.raises(HtspgError, match=message):
        HeavyTailedSACPolicy(observation_space, action_space, lambda _: 3e-4, **kwargs)
    assert (NU_MIN, NU_MAX) == (1.0, 100.0)


@pytest.mark.parametrize(
    ("family", "family_kwargs", "learn_nu", "named"),
    [
        ("cauchy", {}, False, "the cauchy family"),
        ("student-t", {"nu": 1.0}, False, r"the student-t family \(nu=1\)"),
        ("student-t", {"nu": 0.5}, False, r"the student-t family \(nu=0.5\)"),
        ("student-t", {"nu": 3.0}, True, r"a learnable Student-t nu \(down to 1\)"),
    ],
)
def test_an_exact_squashing_without_a_mean_is_refused(
    family: str, family_kwargs: dict[str, float], learn_nu: bool, named: str
) -> None:
    """squash_epsilon=0 with a family whose E|u| is infinite (its squashed entropy is −∞) is
    one clear error from the policy, the actor and the distribution alike; a Student-t with
    ν = 2 and the Gaussian keep the exact form."""
    observation_space, action_space = gym.spaces.Box(-1, 1, (2,)), gym.spaces.Box(-1, 1, (1,))
    kwargs = {"family": family, "family_kwargs": family_kwargs, "learn_nu": learn_nu}
    message = f"squash_epsilon=0 with {named}: the squashed entropy is -inf"
    with pytest.raises(HtspgError, match=message):
        HeavyTailedSACPolicy(
            observation_space, action_space, lambda _: 3e-4, squash_epsilon=0.0, **kwargs
        )
    if not learn_nu:
        with pytest.raises(HtspgError, match=message):
            SquashedHeavyTailedDistribution(1, make_family(family, **family_kwargs), 0.0)
    for fine in ("gaussian", "student-t"):
        policy = HeavyTailedSACPolicy(
            observation_space, action_space, lambda _: 3e-4, family=fine, squash_epsilon=0.0
        )
        assert policy.actor.action_dist.epsilon == 0.0


def test_sac_with_use_sde_is_refused_at_construction() -> None:
    """SAC(..., use_sde=True) hands use_sde to the policy, which refuses it by name."""
    with pytest.raises(HtspgError, match=r"gSDE \(use_sde=True\)"):
        _sac(_vec("Pendulum-v1"), "student-t", use_sde=True)


DICT_SPACE = gym.spaces.Dict({"x": gym.spaces.Box(-2, 2, (1,)), "t": gym.spaces.Box(0, 1, (1,))})


@pytest.mark.parametrize("policy", [HeavyTailedPolicy, HeavyTailedSACPolicy])
@pytest.mark.parametrize(
    ("observation_space", "kwargs", "messages"),
    [
        (DICT_SPACE, {}, ["Dict(", "FlattenExtractor", "features_extractor_class", "Combined"]),
        (
            gym.spaces.Tuple([gym.spaces.Box(-1, 1, (1,))] * 2),
            {},
            ["Tuple(", "FlattenObservation"],
        ),
        (
            gym.spaces.Box(-1, 1, (2,)),
            {"features_extractor_class": CombinedExtractor},
            ["needs a Dict", "Box("],
        ),
    ],
    ids=["dict-flatten", "tuple", "box-combined"],
)
def test_policies_refuse_observation_spaces_their_extractor_cannot_take(
    policy: type, observation_space: gym.spaces.Space, kwargs: dict[str, Any], messages: list[str]
) -> None:
    """A Dict space with SB3's default FlattenExtractor (or a space SB3 cannot preprocess, or
    CombinedExtractor without a Dict) is an HtspgError at construction naming space and fix."""
    with pytest.raises(HtspgError) as info:
        policy(observation_space, gym.spaces.Box(-1, 1, (1,)), lambda _: 3e-4, **kwargs)
    text = str(info.value)
    assert policy.__name__ in text
    for message in messages:
        assert message in text


class DictReachOrigin(gym.Env):
    """ReachOrigin (below) with a Dict observation: the position and the elapsed time."""

    observation_space = DICT_SPACE
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self) -> None:
        self.inner = ReachOrigin()

    def _obs(self, x: np.ndarray) -> dict[str, np.ndarray]:
        return {"x": x, "t": np.array([self.inner.t / 30], np.float32)}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Reset the inner task."""
        x, info = self.inner.reset(seed=seed)
        return self._obs(x), info

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Step the inner task."""
        x, reward, terminated, truncated, info = self.inner.step(action)
        return self._obs(x), reward, terminated, truncated, info


@pytest.mark.parametrize("algo", [PPO, SAC])
def test_dict_observations_learn_with_combined_extractor(algo: type) -> None:
    """The fix the refusal names works: features_extractor_class=CombinedExtractor."""
    env = make_vec_env(DictReachOrigin, n_envs=2, seed=0, vec_env_cls=DummyVecEnv)
    policy_kwargs = {"family": "student-t", "features_extractor_class": CombinedExtractor}
    if algo is PPO:
        model = _model(PPO, env, policy_kwargs=policy_kwargs, seed=0)
    else:
        model = _sac(env, policy_kwargs=policy_kwargs, seed=0)
    model.learn(128)
    actions, _ = model.predict(env.reset(), deterministic=True)
    assert actions.shape == (2, 1) and np.all(np.abs(actions) <= 1.0)


class _CountSteps(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def _on_step(self) -> bool:
        self.calls += 1
        return True


@pytest.mark.parametrize(
    ("env_id", "family", "policy_kwargs", "n_envs"),
    [
        ("Pendulum-v1", "cauchy", {}, 2),
        ("htspg/Mario1D-v0", "student-t", {"learn_nu": True}, 1),
        ("Pendulum-v1", "laplace", {"squash_epsilon": 0.0}, 1),
        ("htspg/PathologicalMountainCar-v0", "logistic", {}, 2),
        ("Pendulum-v1", "gen-gaussian", {}, 1),
        ("htspg/Mario1D-v0", "gumbel", {"n_critics": 3, "share_features_extractor": True}, 1),
    ],
    ids=[
        "cauchy-vec2",
        "student-t-learn-nu",
        "laplace-exact",
        "logistic-vec2",
        "gen-gaussian",
        "gumbel-3-shared-critics",
    ],
)
def test_sac_learn_and_predict(
    tmp_path: Path, env_id: str, family: str, policy_kwargs: dict[str, Any], n_envs: int
) -> None:
    """A tiny SAC learn() with every family: single and DummyVecEnv envs, a callback and
    tensorboard_log; parameters, temperature and actions stay finite and inside the Box."""
    pytest.importorskip("tensorboard")
    env = _vec(env_id, n_envs)
    model = _sac(env, family, policy_kwargs=policy_kwargs, seed=0, tensorboard_log=str(tmp_path))
    log_std_bias = model.actor.log_std.bias.detach().clone()
    callback = _CountSteps()
    model.learn(160, callback=callback)
    assert model.num_timesteps >= 160 and callback.calls == model.num_timesteps // n_envs
    assert all(torch.isfinite(p).all() for p in model.policy.parameters())
    assert math.isfinite(model.log_ent_coef.item()) and model.log_ent_coef.item() != 0.0
    assert not torch.equal(model.actor.log_std.bias.detach(), log_std_bias)
    assert list(tmp_path.glob("SAC_1/events.out.tfevents.*"))
    assert len(model.critic.q_networks) == policy_kwargs.get("n_critics", 2)
    actions, _ = model.predict(env.reset())
    space = env.action_space
    assert actions.shape == (n_envs, *space.shape)
    assert np.all((actions >= space.low) & (actions <= space.high))
    mean_return, _ = evaluate_policy(model, env, n_eval_episodes=n_envs, deterministic=True)
    assert np.isfinite(mean_return)


LOAD_SCRIPT = """
import sys
import numpy as np
import torch
from stable_baselines3 import SAC
from htspg.sb3 import HeavyTailedSACPolicy

torch.set_num_threads(1)
folder = sys.argv[1]
obs = np.load(folder + "/obs.npy")
model = SAC.load(folder + "/model.zip", device="cpu")
policy = HeavyTailedSACPolicy.load(folder + "/policy.pt", device="cpu")
assert type(model.policy) is HeavyTailedSACPolicy, type(model.policy)
out = {}
for name, predictor in (("model", model), ("policy", policy)):
    out[name + "_det"] = predictor.predict(obs, deterministic=True)[0]
    torch.manual_seed(7)
    out[name + "_sto"] = predictor.predict(obs)[0]
    out[name + "_nu"] = predictor.actor.nu.detach().numpy()
out["family"] = np.array([model.actor.family.name, str(model.actor.family.params)])
np.savez(folder + "/loaded.npz", **out)
"""


def test_sac_save_load_in_a_fresh_process_gives_identical_predictions(tmp_path: Path) -> None:
    """model.save -> SAC.load and policy.save -> HeavyTailedSACPolicy.load in a new Python
    process keep the family, the learned ν and every prediction (the stochastic ones under the
    same torch seed); the loaded model trains on."""
    model = _sac(
        _vec("Pendulum-v1"),
        "student-t",
        policy_kwargs={"family_kwargs": {"nu": 3.0}, "learn_nu": True},
        seed=0,
    )
    model.learn(150)
    model.save(tmp_path / "model.zip")
    model.policy.save(str(tmp_path / "policy.pt"))
    obs = _observations("Pendulum-v1")
    np.save(tmp_path / "obs.npy", obs)
    result = subprocess.run(
        [sys.executable, "-c", LOAD_SCRIPT, str(tmp_path)],
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    loaded = np.load(tmp_path / "loaded.npz")
    expected_det, _ = model.predict(obs, deterministic=True)
    torch.manual_seed(7)
    expected_sto, _ = model.predict(obs)
    nu = model.actor.nu.detach().numpy()
    assert nu.item() != 3.0  # learned
    for name in ("model", "policy"):
        np.testing.assert_array_equal(loaded[name + "_det"], expected_det)
        np.testing.assert_array_equal(loaded[name + "_sto"], expected_sto)
        np.testing.assert_array_equal(loaded[name + "_nu"], nu)
    assert list(loaded["family"]) == ["student-t", "{'nu': 3.0}"]
    again = SAC.load(tmp_path / "model.zip", env=_vec("Pendulum-v1", seed=1), device="cpu")
    again.learn(60)
    assert again.num_timesteps >= 60 and torch.isfinite(again.actor.log_nu).all()


def test_sac_same_seed_twice_gives_identical_learning() -> None:
    """Two SAC learn() runs with the same seed end identical (parameters, temperature,
    replay buffer); another seed does not."""

    def run(seed: int) -> list[torch.Tensor]:
        model = _sac(_vec("Pendulum-v1", seed=seed), "cauchy", seed=seed)
        model.learn(200)
        buffer = torch.from_numpy(model.replay_buffer.actions[: model.replay_buffer.pos].copy())
        return [*_parameters(model), model.log_ent_coef.detach().clone(), buffer]

    first, second, other = run(3), run(3), run(4)
    assert all(torch.equal(a, b) for a, b in zip(first, second, strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(first, other, strict=True))


def test_learnable_nu_is_trained_by_the_actor_optimizer_within_its_range() -> None:
    """learn_nu=True adds log ν (one per action dimension) to the actor and its optimizer;
    SAC moves it, and ν stays clamped to [NU_MIN, NU_MAX]."""
    model = _sac(_vec("Pendulum-v1"), "student-t", policy_kwargs={"learn_nu": True}, seed=0)
    actor = model.actor
    assert actor.log_nu.shape == (1,) and actor.nu.item() == pytest.approx(2.0)
    assert any(p is actor.log_nu for p in actor.optimizer.param_groups[0]["params"])
    model.learn(200)
    assert actor.log_nu.item() != pytest.approx(math.log(2.0), abs=1e-6)
    with torch.no_grad():
        actor.log_nu.fill_(10.0)
        assert actor.nu.item() == pytest.approx(NU_MAX)
        actor.log_nu.fill_(-3.0)
        assert actor.nu.item() == pytest.approx(NU_MIN)
        _, _, kwargs = actor.get_action_dist_params(torch.from_numpy(_observations("Pendulum-v1")))
    assert kwargs["nu"].item() == pytest.approx(NU_MIN)


def test_sb3_sac_peer_takes_every_family(tmp_path: Path) -> None:
    """make_model: SB3's own SAC MlpPolicy for gaussian, HeavyTailedSACPolicy for any other
    family; htspg train --algo sb3-sac --policy student-t runs end to end."""
    from htspg.envs import make_task
    from htspg.runs import sb3_trainer
    from htspg.runs.config import make_config

    sb3 = sb3_trainer.require_sb3()
    task = make_task("pmc")
    gaussian, env = sb3_trainer.make_model(
        sb3, make_config("pmc", "sb3-sac", "gaussian", max_env_steps=8), task, 0
    )
    assert type(gaussian.policy) is SACPolicy and gaussian.n_envs == 1
    env.close()
    config = make_config("pmc", "sb3-sac", "student-t", nu=3.0, max_env_steps=8)
    model, env = sb3_trainer.make_model(sb3, config, task, 0)
    assert isinstance(model.policy, HeavyTailedSACPolicy)
    assert (model.actor.family.name, model.actor.family.params) == ("student-t", {"nu": 3.0})
    env.close()
    args = ["train", "--env", "pmc", "--algo", "sb3-sac", "--policy", "cauchy"]
    args += ["--max-env-steps", "150", "--eval-episodes", "2", "--final-eval-episodes", "5"]
    assert cli.main([*args, "--seeds", "0", "--out", str(tmp_path)]) == 0
    folder = tmp_path / "pmc" / "sb3-sac-cauchy" / "seed_0"
    sb3_json = json.loads((folder / "sb3.json").read_text())
    assert (sb3_json["class"], sb3_json["policy"], sb3_json["family"]) == (
        "SAC",
        "HeavyTailedSACPolicy",
        "cauchy",
    )
    assert json.loads((folder / "summary.json").read_text())["env_steps"] == 150
    assert SAC.load(folder / "model.zip", device="cpu").actor.family.name == "cauchy"


def _docs_sac_example() -> tuple[str, list[str]]:
    """The python block of docs/sb3.md's SAC section and the output block after it."""
    return section_example(DOCS, "## SAC")


def test_docs_sac_example_runs_and_prints_what_the_docs_say(tmp_path: Path) -> None:
    """docs/sb3.md's SAC example, run as written, prints the output the docs quote."""
    code, quoted = _docs_sac_example()
    assert run_example(code, tmp_path) == quoted


@pytest.mark.slow
@pytest.mark.parametrize("family", ["cauchy", "student-t"])
def test_sac_with_heavy_tailed_policy_learns_reach_origin(family: str) -> None:
    """SAC with a squashed heavy-tailed policy solves ReachOrigin within 5000 steps.

    Standing still scores -15 on average and the optimum about -1.4; the learned deterministic
    policy must beat -2.5 over 50 evaluation episodes (measured: -2.13 with the Cauchy,
    -2.18 with the Student-t, -2.12 with the gaussian family).
    """
    env = make_vec_env(ReachOrigin, n_envs=1, seed=0)
    model = SAC(
        HeavyTailedSACPolicy,
        env,
        policy_kwargs={"family": family, "net_arch": [64, 64]},
        gamma=0.95,
        learning_starts=300,
        device="cpu",
        seed=0,
    )
    untrained, _ = evaluate_policy(model, env, n_eval_episodes=50, deterministic=True)
    model.learn(5_000)
    trained, _ = evaluate_policy(model, env, n_eval_episodes=50, deterministic=True)
    assert untrained < -10
    assert trained > -2.5
