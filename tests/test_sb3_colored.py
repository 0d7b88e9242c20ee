"""Coloured exploration noise in htspg's SB3 policies: ``noise_color`` on HeavyTailedPolicy
(PPO) and HeavyTailedSACPolicy (SAC), ColoredNoiseCallback, save/load, and β = 0 as white."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import scipy.stats
import torch
from docs_examples import run_example, section_example
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from htspg.colored_noise import ColoredNoise, gaussian_copula
from htspg.distributions import make_family
from htspg.errors import HtspgError
from htspg.sb3 import ColoredNoiseCallback, HeavyTailedPolicy, HeavyTailedSACPolicy

SAC_SMALL: dict[str, Any] = {"learning_starts": 0, "batch_size": 16, "device": "cpu"}
PPO_SMALL: dict[str, Any] = {"n_steps": 32, "batch_size": 32, "n_epochs": 1, "device": "cpu"}
NET = {"net_arch": [16, 16]}


@pytest.fixture(autouse=True, scope="module")
def _one_thread() -> Any:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _envs(*limits: int) -> DummyVecEnv:
    """Pendulum copies with the given time limits (one environment per limit)."""
    return DummyVecEnv(
        [lambda n=n: Monitor(gym.make("Pendulum-v1", max_episode_steps=n)) for n in limits]
    )


def _model(algo: type, env: Any, seed: int = 0, **policy_kwargs: Any) -> Any:
    if algo is SAC:
        kwargs = {"policy_kwargs": {**NET, **policy_kwargs}, **SAC_SMALL}
        return SAC(HeavyTailedSACPolicy, env, seed=seed, **kwargs)
    kwargs = {"policy_kwargs": {**NET, **policy_kwargs}, **PPO_SMALL}
    return PPO(HeavyTailedPolicy, env, seed=seed, **kwargs)


def _noise(model: Any, obs: np.ndarray) -> np.ndarray:
    """The standard noise ε of one stochastic action per row: ``(u - μ) / σ``."""
    obs_t = torch.as_tensor(obs, dtype=torch.float32)
    with torch.no_grad():
        if isinstance(model, SAC):
            actor = model.policy.actor
            actor(obs_t)
            dist = actor.action_dist
            return ((dist.pre_tanh - dist.location) / dist.scale).numpy()
        actions, _, _ = model.policy(obs_t)
        dist = model.policy.action_dist
        return ((actions - dist.location) / dist.scale).numpy()


def _colour(model: Any) -> Any:
    policy = model.policy
    return getattr(policy, "actor", policy).colour


@pytest.mark.parametrize("algo", [SAC, PPO])
def test_white_noise_color_is_todays_policy_bit_for_bit(algo: type) -> None:
    """noise_color=0 (with the callback, too) trains and acts exactly as without the option."""
    results = []
    for extra in ({}, {"noise_color": 0.0}):
        model = _model(algo, _envs(50, 50), seed=3, family="cauchy", **extra)
        model.learn(64, callback=ColoredNoiseCallback() if extra else None)
        obs = model.env.reset()
        torch.manual_seed(9)
        actions = [model.predict(obs)[0] for _ in range(3)]
        results.append(([p.detach().clone() for p in model.policy.parameters()], actions))
        assert _colour(model) is None
    for a, b in zip(results[0][0], results[1][0], strict=True):
        assert torch.equal(a, b)
    np.testing.assert_array_equal(results[0][1], results[1][1])


@pytest.mark.parametrize("algo", [SAC, PPO])
@pytest.mark.parametrize(("family", "params"), [("student-t", {"nu": 2.0}), ("gaussian", {})])
def test_acting_draws_each_envs_coloured_sequence_through_the_copula(
    algo: type, family: str, params: dict[str, float]
) -> None:
    """Each row's ε is its own sequence of the process seeded (algorithm seed, 0), mapped to
    the family's marginal; deterministic actions draw nothing."""
    model = _model(
        algo,
        _envs(200),
        seed=5,
        family=family,
        family_kwargs=params,
        noise_color=2.0,
        noise_seq_len=64,
    )
    obs = np.zeros((3, 3), np.float32)
    reference = ColoredNoise(2.0, 3, 1, 64, np.random.SeedSequence(5, spawn_key=(0,)))
    marginal = make_family(family, **params).scipy()
    for _ in range(20):
        expected = gaussian_copula(reference.sample(), marginal)
        np.testing.assert_allclose(_noise(model, obs), expected, rtol=2e-5, atol=1e-5)
    index = list(_colour(model).process.state()["index"])
    model.predict(obs, deterministic=True)
    assert list(_colour(model).process.state()["index"]) == index == [20, 20, 20]


def test_each_actions_marginal_is_the_familys_exactly() -> None:
    """2000 environments' first coloured ε (PPO, Cauchy, β = 1) pass a KS test against the
    standard Cauchy; the log-probability PPO stores is the Cauchy density at the action."""
    model = _model(PPO, _envs(200), family="cauchy", noise_color=1.0, log_std_init=-1.0)
    obs = torch.zeros((2000, 3))
    with torch.no_grad():
        actions, _, log_prob = model.policy(obs)
    dist = model.policy.action_dist
    loc, scale = dist.location.numpy(), dist.scale.numpy()
    eps = (actions.numpy() - loc) / scale
    assert scipy.stats.kstest(eps[:, 0], "cauchy").pvalue > 0.01
    expected = scipy.stats.cauchy.logpdf(actions.numpy(), loc, scale).sum(axis=1)
    np.testing.assert_allclose(log_prob.numpy(), expected, rtol=1e-5)


def test_sac_training_draws_white_noise_and_leaves_the_process_alone() -> None:
    """The actor loss's reparameterized samples are i.i.d. from the marginal: a batch of
    identical observations gets independent ε, and the process does not move."""
    model = _model(SAC, _envs(200), family="cauchy", noise_color=1.0)
    model.predict(np.zeros((1, 3), np.float32))
    state = _colour(model).process.state()
    actor = model.policy.actor
    with torch.no_grad():
        actor.action_log_prob(torch.zeros((2000, 3)))
    dist = actor.action_dist
    eps = ((dist.pre_tanh - dist.location) / dist.scale).numpy()[:, 0]
    assert scipy.stats.kstest(eps, "cauchy").pvalue > 0.01
    assert _colour(model).process.state() == state


@pytest.mark.parametrize("algo", [SAC, PPO])
def test_callback_restarts_each_environment_at_its_own_episode_starts(algo: type) -> None:
    """With time limits 7 and 11, after 64 steps of each environment its sequence is
    64 mod 7 = 1 and 64 mod 11 = 9 steps old; without the callback it never restarts."""
    with_callback = _model(algo, _envs(7, 11), family="laplace", noise_color=1.0)
    with_callback.learn(128, callback=ColoredNoiseCallback())
    assert _colour(with_callback).process.state()["index"] == [1, 9]
    without = _model(algo, _envs(7, 11), family="laplace", noise_color=1.0, noise_seq_len=200)
    without.learn(128)
    assert _colour(without).process.state()["index"] == [64, 64]


@pytest.mark.parametrize("algo", [SAC, PPO])
def test_save_load_continues_the_same_sequences(algo: type, tmp_path: Path) -> None:
    """A saved model, loaded, draws exactly the continuation the original draws."""
    model = _model(algo, _envs(7, 11), family="student-t", noise_color=1.0, noise_seq_len=16)
    model.learn(64, callback=ColoredNoiseCallback())
    model.save(tmp_path / "model.zip")
    loaded = algo.load(tmp_path / "model.zip", device="cpu")
    obs = np.zeros((2, 3), np.float32)
    for _ in range(20):  # past the end of the 16-step blocks
        np.testing.assert_array_equal(_noise(model, obs), _noise(loaded, obs))
    assert _colour(loaded).process.state() == _colour(model).process.state()
    assert _colour(loaded).seed == _colour(model).seed == 0


@pytest.mark.parametrize("algo", [SAC, PPO])
def test_predict_episode_start_restarts_the_flagged_environments(algo: type) -> None:
    """``predict(obs, episode_start=mask)`` (as SB3's evaluate_policy calls it) restarts the
    flagged environments' sequences only; SB3's evaluate_policy runs with it."""
    model = _model(algo, _envs(20, 20), family="cauchy", noise_color=1.0)
    obs = np.zeros((2, 3), np.float32)
    for _ in range(5):
        model.predict(obs)
    model.predict(obs, episode_start=np.array([False, True]))
    assert _colour(model).process.state()["index"] == [6, 1]
    mean, _ = evaluate_policy(model, model.env, n_eval_episodes=2)
    assert np.isfinite(mean)


def test_noise_seed_follows_the_algorithms_seed_or_is_given() -> None:
    """Same seed, same sequences; another seed, others; an explicit noise_seed wins."""
    obs = np.zeros((1, 3), np.float32)
    draws = {}
    for name, seed, extra in (
        ("a", 1, {}),
        ("b", 1, {}),
        ("c", 2, {}),
        ("d", 2, {"noise_seed": 1}),
    ):
        model = _model(PPO, _envs(50), seed=seed, family="logistic", noise_color=1.0, **extra)
        draws[name] = np.stack([_noise(model, obs) for _ in range(5)])
    np.testing.assert_array_equal(draws["a"], draws["b"])
    assert not np.allclose(draws["a"], draws["c"])
    # the location and scale differ with the seed, the standard noise does not
    np.testing.assert_allclose(draws["d"], draws["a"], rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("policy", [HeavyTailedPolicy, HeavyTailedSACPolicy])
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"noise_color": -1.0}, r"noise_color=-1.0 must be a finite number >= 0"),
        ({"noise_color": float("nan")}, r"noise_color=nan must be a finite number"),
        ({"noise_color": 1.0, "noise_seq_len": 1}, r"noise_seq_len=1 must be an integer >= 2"),
    ],
)
def test_bad_colour_settings_are_one_clear_error(
    policy: type, kwargs: dict[str, Any], message: str
) -> None:
    algo = SAC if policy is HeavyTailedSACPolicy else PPO
    with pytest.raises(HtspgError, match=message):
        algo(policy, _envs(10), policy_kwargs=kwargs, device="cpu")


def test_learnable_nu_with_colour_is_refused() -> None:
    kwargs = {"family": "student-t", "learn_nu": True, "noise_color": 1.0}
    with pytest.raises(HtspgError, match="learn_nu=True draws white noise"):
        SAC(HeavyTailedSACPolicy, _envs(10), policy_kwargs=kwargs, device="cpu")


def test_callback_refuses_a_policy_without_coloured_noise() -> None:
    model = PPO("MlpPolicy", _envs(10), n_steps=8, batch_size=8, device="cpu")
    with pytest.raises(HtspgError, match="not of ActorCriticPolicy: leave the callback out"):
        model.learn(8, callback=ColoredNoiseCallback())


DOCS = Path(__file__).resolve().parents[1] / "docs" / "sb3.md"


def test_docs_colour_example_runs_and_prints_what_the_docs_say(tmp_path: Path) -> None:
    """docs/sb3.md's coloured-noise example, run as written, prints the output the docs
    quote: each environment's sequence is as old as its episode, and a loaded model
    continues the same noise."""
    code, quoted = section_example(DOCS, "## Coloured exploration noise")
    assert run_example(code, tmp_path) == quoted
