"""Training configs: defaults per task, overrides, validation messages, seed parsing."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from htspg.errors import HtspgError
from htspg.runs.config import TrainConfig, make_config, make_policy, parse_seeds


@pytest.mark.parametrize(
    ("env", "expected"),
    [
        ("mario", {"sigma": 0.01, "batch_size": 16, "lr": 1e-5, "beta": 0.5}),
        ("pmc", {"sigma": 0.5, "batch_size": 8, "lr": 2e-5, "beta": 0.5}),
        ("pendulum", {"sigma": 0.5, "location": "mlp", "lr": 1e-3, "beta": 0.5}),
    ],
)
def test_defaults_depend_on_the_task(env: str, expected: dict[str, Any]) -> None:
    """Each task has its documented scale and batch, and trains by default with the
    sparse-1d figure's tuned step size and its budget (docs/design.md §2, §4)."""
    config = make_config(env, "htspg", "cauchy")
    for key, value in expected.items():
        assert config.get(key) == value, key
    assert config.gamma == 0.99
    assert (config.max_env_steps, config.eval_every_steps) == (1_000_000, 25_000)
    assert config.seeds == (0,)


def test_train_defaults_are_the_figures_tuned_values() -> None:
    """One source: `htspg train`'s defaults for an (env, algo, policy) of the sparse-1d
    figure are that figure's tuned values; the task's own defaults are what tuning starts
    from."""
    from htspg.runs.config import defaults_for
    from htspg.runs.defaults import tuned_values

    for env, algo, policy in [("pmc", "rpg", "gaussian"), ("mario", "storm-pg", "gaussian")]:
        chosen = tuned_values("sparse-1d", f"{env}/{algo}-{policy}")
        assert chosen
        config = make_config(env, algo, policy)
        assert {k: config.get(k) for k in chosen} == chosen
    assert defaults_for("mario", "htspg", "cauchy", tuned=False)["iterations"] == 300
    assert "max_env_steps" not in defaults_for("mario", "htspg", "cauchy", tuned=False)
    assert make_config("hopper", "htspg", "cauchy").max_env_steps == 0  # no figure: no budget


def test_gymnasium_id_is_accepted_as_env() -> None:
    """The Gymnasium id maps to the short task name, with that task's defaults."""
    config = make_config("htspg/PathologicalMountainCar-v0", "rpg", "gaussian")
    assert config.env == "pmc" and config.sigma == 0.5


def test_overrides_win_and_none_is_ignored() -> None:
    """A set value beats the task default; None (an unset CLI flag) falls back to it."""
    config = make_config("mario", "rpg", "gaussian", sigma=0.2, lr=None, batch_size=None)
    assert config.sigma == 0.2
    assert config.get("lr") == 1.0000000000000002e-06 and config.batch_size == 16  # tuned
    config = make_config("mario", "htspg", "cauchy", seeds=[3, 1], hidden=[8, 4])
    assert config.seeds == (3, 1) and config.hidden == (8, 4)


def test_unknown_override_key_is_named() -> None:
    """A misspelt key is an error listing the known keys."""
    with pytest.raises(HtspgError, match="'batchsize'.*allowed.*batch_size"):
        make_config("mario", "htspg", "cauchy", batchsize=4)


@pytest.mark.parametrize(
    ("args", "named", "allowed"),
    [
        (("nope", "htspg", "cauchy"), "env 'nope'", ["mario", "pmc", "pendulum"]),
        (("mario", "nope", "cauchy"), "algorithm 'nope'", ["htspg", "momentum", "rpg"]),
        (("mario", "htspg", "nope"), "policy family 'nope'", ["cauchy", "gaussian", "student-t"]),
    ],
)
def test_unknown_names_list_the_allowed_ones(
    args: tuple[str, str, str], named: str, allowed: list[str]
) -> None:
    """An unknown env, algorithm or policy family is named along with every allowed name."""
    with pytest.raises(HtspgError) as info:
        make_config(*args)
    message = str(info.value)
    assert named in message and "allowed:" in message
    for name in allowed:
        assert name in message


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"batch_size": 0}, "batch_size=0 must be an integer >= 1"),
        ({"batch_size": -3}, "batch_size=-3"),
        ({"iterations": 0}, "iterations=0"),
        ({"gamma": 0.0}, r"gamma=0.0 must lie in the open interval \(0, 1\)"),
        ({"gamma": 1.0}, "gamma=1.0"),
        ({"gamma": 1.5}, "gamma=1.5"),
        ({"gamma": float("nan")}, "gamma=nan"),
        ({"sigma": 0.0}, "sigma=0.0 must be a finite number > 0"),
        ({"sigma": -1.0}, "sigma=-1.0"),
        ({"lr": float("nan")}, "lr=nan must be a finite number > 0"),
        ({"lr": float("inf")}, "lr=inf"),
        ({"beta": 0.0}, r"beta=0.0 must lie in \(0, 1\]"),
        ({"beta": 1.5}, "beta=1.5"),
        ({"seeds": ()}, "at least one seed"),
        ({"seeds": (1, 1)}, "distinct"),
        ({"seeds": (-1,)}, "non-negative"),
        ({"location": "conv"}, "location 'conv'"),
        ({"hidden": (8, 0)}, "hidden"),
        ({"checkpoint_every": -1}, "checkpoint_every=-1"),
        ({"eval_episodes": 0}, "eval_episodes=0"),
    ],
)
def test_bad_values_are_named(overrides: dict[str, Any], message: str) -> None:
    """Each bad value raises an HtspgError naming it and what is allowed."""
    with pytest.raises(HtspgError, match=message):
        make_config("mario", "htspg", "cauchy", **overrides)


def test_a_given_budget_or_schedule_replaces_the_default_one() -> None:
    """--iterations alone means an iteration budget; --eval-every alone an iteration
    schedule; both kinds given, both hold."""
    config = make_config("mario", "rpg", "gaussian", iterations=50, eval_every=5)
    assert (config.iterations, config.max_env_steps) == (50, 0)
    assert (config.eval_every, config.eval_every_steps) == (5, 0)
    both = make_config("mario", "rpg", "gaussian", iterations=50, max_env_steps=1000)
    assert (both.iterations, both.max_env_steps, both.eval_every_steps) == (50, 1000, 25_000)


def test_beta_one_is_allowed() -> None:
    """β = 1 (plain SGD on the estimate) lies in (0, 1]."""
    assert make_config("mario", "htspg", "cauchy", beta=1.0).get("beta") == 1.0


def test_validate_checks_a_directly_built_config() -> None:
    """TrainConfig.validate rejects what make_config would."""
    with pytest.raises(HtspgError, match="gamma"):
        TrainConfig(gamma=2.0).validate()
    assert TrainConfig().validate() == TrainConfig()


def test_fingerprint_ignores_seeds_and_budget_only() -> None:
    """A checkpoint may be resumed with other seeds or budget, not with another step size."""
    base = make_config("mario", "htspg", "cauchy", iterations=10)
    more = dataclasses.replace(base, iterations=20, seeds=(0, 1), checkpoint_every=3)
    assert more.fingerprint() == base.fingerprint()
    faster = make_config("mario", "htspg", "cauchy", iterations=10, lr=2e-5)
    assert faster.fingerprint() != base.fingerprint()
    assert "seeds" not in base.fingerprint() and "iterations" not in base.fingerprint()
    as_json = base.to_json()
    assert as_json["seeds"] == [0] and as_json["hidden"] == [64, 64]


def test_family_params_by_family() -> None:
    """Student-t takes ν, the generalized Gaussian its shape, other families nothing."""
    assert make_config("mario", "htspg", "student-t", nu=3.0).family_params == {"nu": 3.0}
    assert make_config("mario", "htspg", "student-t").family_params == {"nu": 2.0}
    assert make_config("mario", "htspg", "gen-gaussian", shape=1.2).family_params == {"shape": 1.2}
    assert make_config("mario", "htspg", "cauchy").family_params == {}


def test_algorithm_params_are_nested_and_complete() -> None:
    """The config holds every hyperparameter of its algorithm, defaults filled in, and none
    of another's; the task's defaults that the algorithm does not take are left out."""
    config = make_config("mario", "storm-pg", "gaussian", alpha=0.5, lr=1e-5)
    assert config.algo_params == {
        "lr": 1e-5,
        "alpha": 0.5,
        "initial_batch_size": 0,
        "horizon": 0,
        "weight_clip": 0.0,
    }
    assert "lr" not in make_config("mario", "trpo", "gaussian").algo_params


def test_another_algorithms_hyperparameter_is_an_error() -> None:
    """Setting a hyperparameter the chosen algorithm does not take names who takes it."""
    with pytest.raises(HtspgError, match="alpha is a parameter of storm-pg, not of htspg-cauchy"):
        make_config("mario", "htspg", "cauchy", alpha=0.5)
    with pytest.raises(HtspgError, match="nu is a parameter of student-t, not of htspg-cauchy"):
        make_config("mario", "htspg", "cauchy", nu=3.0)


@pytest.mark.parametrize(
    ("text", "seeds"),
    [
        ("0-9", tuple(range(10))),
        ("0,2,5", (0, 2, 5)),
        ("0-2,7", (0, 1, 2, 7)),
        ("3", (3,)),
        ("4-4", (4,)),
        (" 1, 3-4 ", (1, 3, 4)),
    ],
)
def test_parse_seeds(text: str, seeds: tuple[int, ...]) -> None:
    """Ranges and lists of seeds, combined."""
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("a-b", "must look like 0-9"),
        ("x", "must look like"),
        ("", "must look like"),
        ("-1", "must look like"),
        ("1.5", "must look like"),
        ("5-3", "'5-3' is empty"),
        ("1,1", "twice"),
        ("0-3,2", "twice"),
    ],
)
def test_parse_seeds_rejects(text: str, message: str) -> None:
    """Bad seed texts raise an HtspgError quoting them."""
    with pytest.raises(HtspgError, match=message):
        parse_seeds(text)


def test_the_fingerprint_holds_the_backend_that_acts() -> None:
    """``compiled`` only where the compiled path plays the run: a 1-D task under htspg's own
    trainer; Sparse Hopper and the SB3 peers play numpy (or SB3) whatever was asked, so their
    run folders resume under either value."""
    assert make_config("pendulum", "htspg", "cauchy").fingerprint()["backend"] == "compiled"
    numpy_run = make_config("pendulum", "htspg", "cauchy", backend="numpy")
    assert numpy_run.fingerprint()["backend"] == "numpy"
    hopper = make_config("hopper", "htspg", "cauchy")
    assert (
        hopper.fingerprint()
        == make_config("hopper", "htspg", "cauchy", backend="numpy").fingerprint()
    )
    assert make_config("mario", "sb3-ppo", "gaussian").rollout_backend() == "numpy"


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"bc_holdout": 1.0}, r"bc_holdout=1.0 must lie in \[0, 1\)"),
        ({"bc_holdout": -0.1}, "bc_holdout=-0.1"),
        ({"bc_patience": 0}, "bc_patience=0 must be an integer >= 1"),
        ({"guidance_schedule": "cosine"}, "unknown guidance_schedule 'cosine'; allowed: constant"),
        ({"baseline_hidden": (8, 0)}, "baseline_hidden=.8, 0. must be positive layer sizes"),
    ],
)
def test_the_fair_hopper_options_check_their_values(
    overrides: dict[str, Any], message: str
) -> None:
    """Each labelled variant's value is checked with one line naming it."""
    with pytest.raises(HtspgError, match=message):
        make_config("hopper", "htspg", "cauchy", **overrides)


def test_obs_norm_belongs_to_the_rules_that_update_it_and_plays_numpy() -> None:
    """obs_norm with an algorithm that would leave the statistics empty is refused, naming
    those that keep them; where it is on, the fingerprint's backend is numpy (the compiled
    kernel has no standardizing location), and the policy's location standardizes."""
    from htspg.envs import make_task
    from htspg.policies import NormalizedLocation

    with pytest.raises(HtspgError, match="obs_norm: trpo does not keep.*allowed with: htspg, rpg"):
        make_config("hopper", "trpo", "gaussian", obs_norm=True)
    config = make_config("pendulum", "htspg", "cauchy", obs_norm=True)
    assert config.fingerprint()["backend"] == "numpy"
    assert isinstance(make_policy(config, make_task("pendulum")).location, NormalizedLocation)
    assert make_config("pendulum", "rpg", "cauchy", obs_norm=True).rollout_backend() == "numpy"


def test_the_variants_are_off_by_default() -> None:
    """Every new field's default is the behaviour before it (and the value config.py's
    EARLIER_VALUES fills into a run folder written before the field existed)."""
    from htspg.runs.config import EARLIER_ALGO_VALUES, EARLIER_VALUES

    config = make_config("hopper", "htspg", "cauchy")
    for key, value in EARLIER_VALUES.items():
        if key != "backend":  # the one field whose default changed: compiled
            assert getattr(config, key) == value, key
    for key, value in EARLIER_ALGO_VALUES.items():
        assert config.to_json()["algo_params"][key] == value, key


def test_the_config_checks_what_a_learner_declares_it_needs() -> None:
    """A learner states its needs as data (a step budget, the families it trains with its
    settings) and the config checks them: SB3 without a step budget, or rl-zoo3's Gaussian
    settings with another family, is one clear error."""
    from htspg.runs.learners import SB3PPO, SB3SAC, ZOO_LIMIT

    assert SB3PPO.needs_step_budget and SB3SAC.needs_step_budget
    assert SB3PPO().policy_limit is None and SB3SAC(zoo=True).policy_limit == ZOO_LIMIT
    with pytest.raises(HtspgError, match="sb3-ppo needs a step budget: max_env_steps >= 1"):
        make_config("mcc", "sb3-ppo", "gaussian", max_env_steps=0, iterations=3)
    with pytest.raises(HtspgError, match="Gaussian policy, not cauchy; use --policy gaussian"):
        make_config("mcc", "sb3-sac", "cauchy", zoo=True, max_env_steps=100)
    assert make_config("mcc", "sb3-sac", "gaussian", zoo=True, max_env_steps=100).learner().zoo
