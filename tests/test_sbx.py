"""The SBX integration: the squashed distribution against scipy, the policies inside SBX's SAC
and TQC (parity of the Gaussian with SBX's own SAC, every family trains, save/load, refusals).

JIT compilation dominates these tests' time (each actor class compiles SAC's update anew), so
the models are small and trained once per module, shared by the tests that read them.
"""

from __future__ import annotations

import importlib
import math
import sys
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import sbx
import scipy.stats
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from htspg.colored_noise import ColoredNoise, gaussian_copula
from htspg.distributions import family_names, make_family
from htspg.errors import HtspgError
from htspg.jax_families import jax_family, shape_param
from htspg.sb3 import ColoredNoiseCallback
from htspg.sbx import (
    HeavyTailedActor,
    HeavyTailedSACPolicy,
    HeavyTailedTQCPolicy,
    SquashedFamilyDistribution,
    learned_nu,
)

#: small, quick SAC runs: learning starts early, small batches and networks
SMALL: dict[str, Any] = {"learning_starts": 50, "batch_size": 16, "seed": 0}
NET: dict[str, Any] = {"net_arch": [16, 16]}
STEPS = 150
OBS = np.random.default_rng(0).uniform(-1.0, 1.0, (16, 3)).astype(np.float32)
SQUASH_CASES: list[tuple[str, dict[str, float]]] = [(name, {}) for name in family_names()] + [
    ("student-t", {"nu": 0.5}),
    ("gen-gaussian", {"shape": 0.8}),
]
SQUASH_IDS = [name + "".join(f"-{k}={v}" for k, v in p.items()) for name, p in SQUASH_CASES]
LOCS = np.array([0.5, -2.0, 0.0])
SCALES = np.array([0.3, 1.0, 4.0])


def _squashed(name: str, params: dict[str, float], loc: Any, scale: Any, epsilon: float = 0.0):
    family = make_family(name, **params)
    return SquashedFamilyDistribution(
        jnp.asarray(loc, jnp.float32),
        jnp.asarray(scale, jnp.float32),
        shape_param(family),
        jax_family(family),
        epsilon,
    )


def _sac(policy: Any = HeavyTailedSACPolicy, algo: Any = sbx.SAC, **policy_kwargs: Any) -> Any:
    return algo(policy, gym.make("Pendulum-v1"), policy_kwargs={**NET, **policy_kwargs}, **SMALL)


@pytest.mark.parametrize(("name", "params"), SQUASH_CASES, ids=SQUASH_IDS)
def test_squashed_log_prob_is_the_change_of_variables(name: str, params: dict[str, float]) -> None:
    """log π(a) for a = tanh(u) is scipy's log p(u) - log(1 - a²) summed over dimensions, at
    the sample's own u; with ε = 1e-6 the correction is SB3's log(1 - a² + ε)."""
    family = make_family(name, **params)
    n = 4096
    dist = _squashed(name, params, np.tile(LOCS, (n, 1)), np.tile(SCALES, (n, 1)))
    actions = dist.sample(jax.random.PRNGKey(0))
    u = np.asarray(dist.pre_tanh_sample(jax.random.PRNGKey(0)), np.float64)
    ours = np.asarray(dist.log_prob(actions))
    # 1 - a² = 4 / (e^u + e^-u)², whose logarithm stays finite where a rounds to ±1
    log_one_minus_a2 = np.log(4.0) - 2.0 * np.logaddexp(u, -u)
    expected = sum(
        family.scipy(LOCS[d], SCALES[d]).logpdf(u[:, d]) - log_one_minus_a2[:, d] for d in range(3)
    )
    assert ours.shape == (n,) and np.isfinite(ours).all()
    np.testing.assert_allclose(ours, expected, rtol=2e-5, atol=2e-4)
    with_epsilon = _squashed(name, params, dist.loc, dist.scale, epsilon=1e-6)
    sb3_correction = with_epsilon.log_det_jacobian(jnp.asarray(u, jnp.float32), actions)
    actions64 = np.asarray(actions, np.float64)
    np.testing.assert_allclose(
        np.asarray(sb3_correction), np.log(1 - actions64**2 + 1e-6), rtol=1e-5, atol=1e-5
    )


def test_log_prob_of_another_array_recovers_u_by_atanh() -> None:
    """Away from saturation, log π of a copy of the actions (atanh of a, clipped) equals log π
    at the sample's own u; at a saturated action only the sample's own u gives it."""
    dist = _squashed("cauchy", {}, [[0.2, 12.0]] * 64, [[0.3, 0.3]] * 64)
    actions = dist.sample(jax.random.PRNGKey(2))
    own = dist.log_prob(actions)
    copied = dist.log_prob(jnp.array(np.asarray(actions)))
    assert bool(jnp.all(actions[:, 1] == 1.0))  # tanh(12 ± ...) is 1 in float32
    assert bool(jnp.isfinite(own).all() and jnp.isfinite(copied).all())
    assert float(jnp.min(own - copied)) > 1.0  # the clipped atanh puts u near 8, not 12
    unsaturated = _squashed("cauchy", {}, [[0.2, -0.4]] * 64, [[0.3, 0.1]] * 64)
    actions = unsaturated.sample(jax.random.PRNGKey(2))
    keep = np.all(np.abs(np.asarray(actions)) < 0.99, axis=1)
    np.testing.assert_allclose(
        np.asarray(unsaturated.log_prob(jnp.array(np.asarray(actions))))[keep],
        np.asarray(unsaturated.log_prob(actions))[keep],
        rtol=1e-4,
        atol=1e-4,
    )


@pytest.mark.parametrize(("name", "params"), SQUASH_CASES, ids=SQUASH_IDS)
def test_squashed_samples_stay_in_bounds_and_never_nan(name: str, params: dict[str, float]) -> None:
    """At SAC's widest scale (log σ = 2) and far-off locations, in float32: every action lies in
    [-1, 1], log π and its gradients in μ and log σ are finite; heavy tails saturate tanh."""
    n = 50_000
    family = make_family(name, **params)
    loc = jnp.tile(jnp.array([0.0, 4.0, -8.0]), (n, 1))
    log_std = jnp.full((n, 3), 2.0)

    def loss(loc: jax.Array, log_std: jax.Array) -> tuple[jax.Array, jax.Array]:
        dist = _squashed(name, params, loc, jnp.exp(log_std))
        actions = dist.sample(jax.random.PRNGKey(0))
        log_prob = dist.log_prob(actions)
        return jnp.mean(0.2 * log_prob - actions.sum(axis=1)), actions

    (value, actions), grads = jax.value_and_grad(loss, argnums=(0, 1), has_aux=True)(loc, log_std)
    assert actions.dtype == jnp.float32 and bool(jnp.all(jnp.abs(actions) <= 1.0))
    assert bool(jnp.isfinite(value))
    assert all(bool(jnp.isfinite(g).all()) for g in grads)
    if family.heavy_tailed:
        assert float(jnp.mean(jnp.abs(actions[:, 0]) == 1.0)) > 0.05


def test_squashed_samples_are_reparameterized() -> None:
    """d E[tanh(μ + σ ε)] / dμ by jax.grad equals the finite difference under the same key."""
    key = jax.random.PRNGKey(3)

    def mean_action(shift: jax.Array) -> jax.Array:
        return jnp.mean(_squashed("cauchy", {}, jnp.zeros((20_000, 1)) + shift, 0.6).sample(key))

    pathwise = float(jax.grad(mean_action)(jnp.float32(0.0)))
    delta = 1e-2
    finite = float((mean_action(delta) - mean_action(-delta)) / (2 * delta))
    assert 0 < pathwise <= 1.0
    assert pathwise == pytest.approx(finite, rel=1e-3)


# ---------------------------------------------------------------------------------------------
# Inside SBX: one short run per model, shared by the tests below
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def gaussian_pair() -> tuple[Any, Any, Any, Any]:
    """SBX's own SAC and HeavyTailedSACPolicy(gaussian), same seed, before and after training."""
    # one after the other: making a model seeds the global RNGs its learn() draws from
    models, initial = [], []
    for make in (partial(_sac, "MlpPolicy"), partial(_sac, family="gaussian")):
        model = make()
        initial.append(model.policy.actor_state.params)
        model.learn(STEPS)
        models.append(model)
    return *models, *initial


@pytest.fixture(scope="module")
def trained() -> dict[str, Any]:
    """One short SAC run per heavy-tailed family (Student-t with a learned ν), and TQC with the
    Cauchy."""
    # gaussian: the parity fixture's; student-t: with a learned ν
    makers = {
        name: partial(_sac, family=name)
        for name in family_names()
        if name not in ("gaussian", "student-t")
    }
    makers["student-t-learn-nu"] = partial(_sac, family="student-t", learn_nu=True)
    makers["tqc-cauchy"] = partial(_sac, HeavyTailedTQCPolicy, sbx.TQC, family="cauchy")
    return {label: make().learn(STEPS) for label, make in makers.items()}


def _leaves_close(a: Any, b: Any, tol: float) -> bool:
    return all(
        float(jnp.max(jnp.abs(x - y))) <= tol
        for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True)
    )


def test_gaussian_family_acts_as_sbxs_own_sac(gaussian_pair: tuple[Any, Any, Any, Any]) -> None:
    """Same seed: the same initial actor, and after training the same parameters and the same
    deterministic and stochastic actions, to 1e-4."""
    theirs, ours, initial_theirs, initial_ours = gaussian_pair
    assert _leaves_close(initial_theirs, initial_ours, 0.0)
    assert _leaves_close(theirs.policy.actor_state.params, ours.policy.actor_state.params, 1e-4)
    assert _leaves_close(theirs.policy.qf_state.params, ours.policy.qf_state.params, 1e-4)
    for deterministic in (True, False):
        theirs.policy.reset_noise()
        ours.policy.reset_noise()
        a = theirs.predict(OBS, deterministic=deterministic)[0]
        b = ours.predict(OBS, deterministic=deterministic)[0]
        np.testing.assert_allclose(a, b, atol=1e-4)
    assert not np.allclose(
        theirs.predict(OBS, deterministic=True)[0], theirs.predict(OBS)[0], atol=1e-3
    )


def test_every_family_trains_without_nan(
    trained: dict[str, Any], gaussian_pair: tuple[Any, Any, Any, Any]
) -> None:
    """Every family's short SAC run (and TQC's) leaves finite parameters and finite actions in
    the task's bounds, stochastic and deterministic; the heavy-tailed actor is the family's."""
    for label, model in {**trained, "gaussian": gaussian_pair[1]}.items():
        leaves = jax.tree_util.tree_leaves(model.policy.actor_state.params)
        assert all(bool(jnp.isfinite(leaf).all()) for leaf in leaves), label
        for deterministic in (True, False):
            actions = model.predict(OBS, deterministic=deterministic)[0]
            assert actions.shape == (16, 1) and np.all(np.abs(actions) <= 2.0), label
        assert isinstance(model.policy.actor, HeavyTailedActor)
    assert trained["tqc-cauchy"].policy.family.name == "cauchy"
    assert trained["laplace"].policy.actor.family.name == "laplace"


def test_learned_nu_moves_within_its_range(trained: dict[str, Any]) -> None:
    """learn_nu: one ν per action dimension, trained by the actor's optimizer (it moved from
    2) and inside [NU_MIN, NU_MAX]; learned_nu is None without learn_nu."""
    nu = learned_nu(trained["student-t-learn-nu"])
    assert nu is not None and nu.shape == (1,)
    assert 1.0 <= float(nu[0]) <= 100.0 and float(nu[0]) != pytest.approx(2.0, abs=1e-4)
    assert learned_nu(trained["cauchy"]) is None


def test_save_load_gives_identical_predictions(trained: dict[str, Any], tmp_path: Path) -> None:
    """A saved heavy-tailed model loads with its family and ν and acts the same."""
    model = trained["student-t-learn-nu"]
    model.save(tmp_path / "model")
    loaded = sbx.SAC.load(tmp_path / "model")
    assert isinstance(loaded.policy, HeavyTailedSACPolicy)
    assert loaded.policy.family_settings() == model.policy.family_settings()
    np.testing.assert_array_equal(
        loaded.predict(OBS, deterministic=True)[0], model.predict(OBS, deterministic=True)[0]
    )
    assert float(learned_nu(loaded)[0]) == float(learned_nu(model)[0])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"family": "cauchy", "learn_nu": True}, r"learn_nu=True needs family='student-t'"),
        ({"family": "student-t", "learn_nu": True, "family_kwargs": {"nu": 0.5}}, r"inside \[1"),
        ({"family": "levy"}, r"unknown policy family 'levy'"),
        ({"squash_epsilon": -1.0}, r"squash_epsilon=-1.0 must be >= 0"),
        ({"use_sde": True}, r"does not support gSDE"),
        ({"actor_class": HeavyTailedActor}, r"leave actor_class out"),
    ],
    ids=["learn-nu-cauchy", "nu-below-range", "unknown-family", "epsilon", "gsde", "actor-class"],
)
def test_policy_rejects_what_it_cannot_do(kwargs: dict[str, Any], message: str) -> None:
    """Each refusal is an HtspgError naming the value and the way out."""
    with pytest.raises(HtspgError, match=message):
        HeavyTailedSACPolicy(
            gym.spaces.Box(-1, 1, (3,)), gym.spaces.Box(-1, 1, (1,)), lambda _: 3e-4, **kwargs
        )


def test_discrete_actions_are_refused() -> None:
    """A non-Box action space is refused by name."""
    with pytest.raises(HtspgError, match=r"needs a continuous \(Box\) action space"):
        HeavyTailedSACPolicy(gym.spaces.Box(-1, 1, (3,)), gym.spaces.Discrete(2), lambda _: 3e-4)


def test_missing_sbx_says_what_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without SBX, importing htspg.sbx fails with an ImportError naming the extra."""
    for name in list(sys.modules):
        if name == "sbx" or name.startswith("sbx."):
            monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.delitem(sys.modules, "htspg.sbx")
    with pytest.raises(ImportError, match=r"install htspg\[sbx\]") as info:
        importlib.import_module("htspg.sbx")
    assert isinstance(info.value, HtspgError)
    assert info.value.name == "sbx"


# ---------------------------------------------------------------------------------------------
# Coloured exploration noise (noise_color): htspg.sb3's process, acting only
# ---------------------------------------------------------------------------------------------


def _envs(*limits: int) -> DummyVecEnv:
    """Pendulum copies with the given time limits (one environment per limit)."""
    return DummyVecEnv(
        [lambda n=n: Monitor(gym.make("Pendulum-v1", max_episode_steps=n)) for n in limits]
    )


def _acting(env: Any, seed: int = 0, **policy_kwargs: Any) -> Any:
    """A model that acts from its policy from the first step and never trains."""
    kwargs = {"policy_kwargs": {**NET, **policy_kwargs}, "learning_starts": 0, "gradient_steps": 0}
    return sbx.SAC(HeavyTailedSACPolicy, env, seed=seed, **kwargs)


def _narrow(model: Any, log_std: float) -> None:
    """Set the actor's location head to 0 and its log-scale head to ``log_std`` everywhere, so
    that an action ``tanh(σ ε)`` gives its noise back as ``atanh(a) / σ``."""
    params = jax.tree_util.tree_map(lambda x: x, model.policy.actor_state.params)
    heads = params["params"]
    mean, scale = f"Dense_{len(NET['net_arch'])}", f"Dense_{len(NET['net_arch']) + 1}"
    heads[mean] = jax.tree_util.tree_map(jnp.zeros_like, heads[mean])
    heads[scale] = {
        "kernel": jnp.zeros_like(heads[scale]["kernel"]),
        "bias": jnp.full_like(heads[scale]["bias"], log_std),
    }
    model.policy.actor_state = model.policy.actor_state.replace(params=params)


def _noise(model: Any, obs: np.ndarray, log_std: float) -> np.ndarray:
    """The standard noise of one stochastic action per row (after :func:`_narrow`)."""
    actions = np.asarray(model.policy._predict(obs), np.float64)
    return np.arctanh(actions) / math.exp(log_std)


def test_white_noise_color_is_the_white_policy_bit_for_bit(trained: dict[str, Any]) -> None:
    """noise_color=0 (with the callback, too) trains and acts exactly as without the option."""
    white = trained["cauchy"]
    zero = _sac(family="cauchy", noise_color=0.0).learn(STEPS, callback=ColoredNoiseCallback())
    assert zero.policy.colour is None
    assert _leaves_close(white.policy.actor_state.params, zero.policy.actor_state.params, 0.0)
    for model in (white, zero):
        model.policy.key = jax.random.PRNGKey(9)  # _predict splits its noise key from it
    np.testing.assert_array_equal(white.policy._predict(OBS), zero.policy._predict(OBS))


@pytest.mark.parametrize(("family", "params"), [("student-t", {"nu": 2.0}), ("gaussian", {})])
def test_acting_draws_each_envs_coloured_sequence_through_the_copula(
    family: str, params: dict[str, float]
) -> None:
    """Each row's ε is its own sequence of the process seeded (algorithm seed, 0), mapped to
    the family's marginal; deterministic actions draw nothing."""
    model = _acting(
        _envs(200), seed=5, family=family, family_kwargs=params, noise_color=2.0, noise_seq_len=64
    )
    _narrow(model, -3.0)
    obs = np.zeros((3, 3), np.float32)
    reference = ColoredNoise(2.0, 3, 1, 64, np.random.SeedSequence(5, spawn_key=(0,)))
    marginal = make_family(family, **params).scipy()
    for _ in range(20):
        expected = gaussian_copula(reference.sample(), marginal)
        inside = np.abs(expected) < 100  # tanh(0.05 ε) is still invertible in float32
        np.testing.assert_allclose(
            _noise(model, obs, -3.0)[inside], expected[inside], rtol=2e-3, atol=2e-3
        )
    index = list(model.policy.colour.process.state()["index"])
    model.predict(obs, deterministic=True)
    assert list(model.policy.colour.process.state()["index"]) == index == [20, 20, 20]


def test_each_actions_marginal_is_the_familys_and_its_spectrum_falls_as_f_to_minus_beta() -> None:
    """2000 environments' first coloured ε (Cauchy, β = 1) pass a KS test against the standard
    Cauchy; 64 Gaussian environments acting 512 steps at β = 1 have a mean periodogram whose
    log-log slope is -1 within 0.1."""
    cauchy = _acting(_envs(200), family="cauchy", noise_color=1.0)
    _narrow(cauchy, -3.0)
    eps = _noise(cauchy, np.zeros((2000, 3), np.float32), -3.0)[:, 0]
    assert scipy.stats.kstest(eps, "cauchy").pvalue > 0.01
    gaussian = _acting(_envs(512), family="gaussian", noise_color=1.0, noise_seq_len=512)
    _narrow(gaussian, -3.0)
    obs = np.zeros((64, 3), np.float32)
    series = np.stack([_noise(gaussian, obs, -3.0)[:, 0] for _ in range(512)], axis=1)
    power = np.mean(np.abs(np.fft.rfft(series, axis=1)) ** 2, axis=0)
    freqs = np.fft.rfftfreq(512)
    slope = np.polyfit(np.log(freqs[1:-1]), np.log(power[1:-1]), 1)[0]
    assert slope == pytest.approx(-1.0, abs=0.1)


def test_training_samples_stay_white_and_leave_the_process_alone() -> None:
    """The actor loss's reparameterized samples (dist.sample with a key) are i.i.d. from the
    marginal, and the process does not move."""
    model = _acting(_envs(200), family="cauchy", noise_color=1.0)
    _narrow(model, -3.0)
    model.predict(np.zeros((1, 3), np.float32))
    state = model.policy.colour.process.state()
    actor_state = model.policy.actor_state
    dist = actor_state.apply_fn(actor_state.params, jnp.zeros((2000, 3)))
    eps = np.arctanh(np.asarray(dist.sample(jax.random.PRNGKey(1)), np.float64)) / math.exp(-3)
    assert scipy.stats.kstest(eps[:, 0], "cauchy").pvalue > 0.01
    assert model.policy.colour.process.state() == state


def test_callback_restarts_each_environment_at_its_own_episode_starts() -> None:
    """With time limits 7 and 11, after 64 steps of each environment its sequence is
    64 mod 7 = 1 and 64 mod 11 = 9 steps old; without the callback it never restarts."""
    with_callback = _acting(_envs(7, 11), family="laplace", noise_color=1.0)
    with_callback.learn(128, callback=ColoredNoiseCallback())
    assert with_callback.policy.colour.process.state()["index"] == [1, 9]
    without = _acting(_envs(7, 11), family="laplace", noise_color=1.0, noise_seq_len=200)
    without.learn(128)
    assert without.policy.colour.process.state()["index"] == [64, 64]


def test_save_load_continues_the_same_sequences(tmp_path: Path) -> None:
    """A saved coloured model, loaded, draws exactly the continuation the original draws."""
    model = _acting(_envs(7, 11), family="student-t", noise_color=1.0, noise_seq_len=16)
    model.learn(64, callback=ColoredNoiseCallback())
    model.save(tmp_path / "model.zip")
    loaded = sbx.SAC.load(tmp_path / "model.zip")
    obs = np.zeros((2, 3), np.float32)
    for _ in range(20):  # past the end of the 16-step blocks
        np.testing.assert_array_equal(model.policy._predict(obs), loaded.policy._predict(obs))
    assert loaded.policy.colour.process.state() == model.policy.colour.process.state()
    assert loaded.policy.colour.seed == model.policy.colour.seed == 0


def test_predict_episode_start_restarts_the_flagged_environments() -> None:
    """predict(obs, episode_start=mask) restarts the flagged environments' sequences only; SB3's
    evaluate_policy runs with it."""
    model = _acting(_envs(20, 20), family="cauchy", noise_color=1.0)
    obs = np.zeros((2, 3), np.float32)
    for _ in range(5):
        model.predict(obs)
    model.predict(obs, episode_start=np.array([False, True]))
    assert model.policy.colour.process.state()["index"] == [6, 1]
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
        model = _acting(_envs(50), seed=seed, family="logistic", noise_color=1.0, **extra)
        _narrow(model, -3.0)
        draws[name] = np.stack([_noise(model, obs, -3.0) for _ in range(5)])
    np.testing.assert_array_equal(draws["a"], draws["b"])
    assert not np.allclose(draws["a"], draws["c"])
    np.testing.assert_allclose(draws["d"], draws["a"], rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"noise_color": -1.0}, r"noise_color"),
        ({"noise_color": 1.0, "noise_seq_len": 1}, r"noise_seq_len=1 must be an integer >= 2"),
        ({"noise_color": 1.0, "family": "student-t", "learn_nu": True}, r"learn_nu=True draws"),
    ],
    ids=["negative", "short-block", "learn-nu"],
)
def test_bad_colour_settings_are_one_clear_error(kwargs: dict[str, Any], message: str) -> None:
    """Each is an HtspgError naming the setting."""
    with pytest.raises(HtspgError, match=message):
        HeavyTailedSACPolicy(
            gym.spaces.Box(-1, 1, (3,)), gym.spaces.Box(-1, 1, (1,)), lambda _: 3e-4, **kwargs
        )
