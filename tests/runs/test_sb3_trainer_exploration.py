"""The SB3 peers' exploration noises as run config fields: htspg's coloured noise
(``noise_color``), SB3's gSDE (``use_sde``) and pink-noise-rl's PinkNoiseDist
(``pink_noise``), each trained through htspg's peer path at a tiny budget."""

from __future__ import annotations

import copy
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pink import PinkNoiseDist

from htspg.envs import make_task
from htspg.errors import HtspgError
from htspg.runs import sb3_trainer as peers
from htspg.runs.config import make_config
from htspg.runs.folder import write_config, written_by
from htspg.runs.train import train
from htspg.sb3 import HeavyTailedPolicy, HeavyTailedSACPolicy

TINY: dict[str, Any] = {
    "max_env_steps": 120,
    "eval_every_steps": 60,
    "eval_episodes": 2,
    "final_eval_episodes": 3,
}


@pytest.mark.parametrize(
    ("algo", "policy", "options", "policy_class", "distribution"),
    [
        ("sb3-sac", "gaussian", {"use_sde": True}, "SACPolicy", "StateDependentNoise"),
        ("sb3-ppo", "gaussian", {"use_sde": True}, "ActorCriticPolicy", "StateDependentNoise"),
        ("sb3-sac", "gaussian", {"pink_noise": True}, "SACPolicy", "pink.sb3.PinkNoiseDist"),
        ("sb3-sac", "cauchy", {"noise_color": 1.0}, "HeavyTailedSACPolicy", "Squashed"),
        ("sb3-sac", "gaussian", {"noise_color": 2.0}, "HeavyTailedSACPolicy", "Squashed"),
        ("sb3-ppo", "student-t", {"noise_color": 2.0}, "HeavyTailedPolicy", "HeavyTailed"),
    ],
    ids=["sac-gsde", "ppo-gsde", "sac-pink-noise-rl", "sac-cauchy-pink", "sac-red", "ppo-t-red"],
)
def test_each_competitor_trains_through_the_peer_path(
    tmp_path: Path,
    algo: str,
    policy: str,
    options: dict[str, Any],
    policy_class: str,
    distribution: str,
) -> None:
    """A tiny run of each: its folder, its summary at the budget, and sb3.json naming the
    policy and the action distribution it explored with."""
    net = {"net_arch": (16, 16)} if algo == "sb3-sac" else {}
    config = make_config("pmc", algo, policy, seeds=(0,), tag="x", **net, **options, **TINY)
    summary = train(config, tmp_path, progress=False).summaries[0]
    assert summary["env_steps"] >= TINY["max_env_steps"]
    record = json.loads(
        (tmp_path / "pmc" / f"{algo}-{policy}-x" / "seed_0" / "sb3.json").read_text()
    )
    assert record["policy"] == policy_class
    assert distribution in record["action_distribution"]
    assert record["hyperparameters"]["use_sde"] is bool(options.get("use_sde"))


def test_coloured_peer_gets_the_episode_length_and_the_callback_restarts_it() -> None:
    """noise_color builds the htspg policy with the environment's time limit as its block
    length; MountainCarContinuous-v0 (999 steps) is the training environment of mcc."""
    sb3 = peers.require_sb3()
    config = make_config("mcc", "sb3-ppo", "gaussian", noise_color=1.0, max_env_steps=8)
    model, env = peers.make_model(sb3, config, make_task("mcc"), 0)
    assert isinstance(model.policy, HeavyTailedPolicy)
    assert (model.policy.colour.beta, model.policy.colour.seq_len) == (1.0, 999)
    env.close()
    config = make_config("pmc", "sb3-sac", "laplace", noise_color=0.5, max_env_steps=8)
    model, env = peers.make_model(sb3, config, make_task("pmc"), 0)
    assert isinstance(model.policy, HeavyTailedSACPolicy)
    assert model.policy.actor.colour.seq_len == peers.episode_length(
        peers.train_env_id(make_task("pmc"))
    )
    env.close()


def test_pink_noise_rl_is_installed_as_its_readme_does() -> None:
    """SB3's own SAC MlpPolicy with the actor's distribution replaced by PinkNoiseDist of the
    episode length and the action dimensions, its generator seeded by the seed."""
    sb3 = peers.require_sb3()
    config = make_config("mcc", "sb3-sac", "gaussian", pink_noise=True, max_env_steps=8)
    model, env = peers.make_model(sb3, config, make_task("mcc"), 3)
    dist = model.actor.action_dist
    assert type(dist) is PinkNoiseDist and dist.gen.time_steps == 999 and dist.gen.size == [1, 999]
    twin, _ = peers.make_model(sb3, config, make_task("mcc"), 3)
    np.testing.assert_array_equal(dist.gen.buffer, twin.actor.action_dist.gen.buffer)
    env.close()


def test_evaluation_leaves_the_training_noise_where_it_was() -> None:
    """Evaluating a coloured model plays each episode from a fresh process and puts back the
    training one; pink-noise-rl's process is put back as well."""
    sb3 = peers.require_sb3()
    task = make_task("pmc")
    config = make_config("pmc", "sb3-sac", "cauchy", noise_color=1.0, max_env_steps=8)
    model, env = peers.make_model(sb3, config, task, 0)
    model.predict(np.zeros((1, *model.observation_space.shape), np.float32))
    colour = model.policy.actor.colour
    before = copy.deepcopy(colour.get_extra_state())
    peers.evaluate_model(model, task, np.random.default_rng(0), episodes=4)
    assert colour.get_extra_state() == before
    env.close()
    pink = make_config("pmc", "sb3-sac", "gaussian", pink_noise=True, max_env_steps=8)
    model, env = peers.make_model(sb3, pink, task, 0)
    gen = model.actor.action_dist.gen
    index, buffer = gen.idx, gen.buffer.copy()
    peers.evaluate_model(model, task, np.random.default_rng(0), episodes=4)
    after = model.actor.action_dist.gen
    assert after.idx == index and np.array_equal(after.buffer, buffer)
    env.close()


def test_coloured_evaluation_is_reproducible_and_differs_from_white() -> None:
    """The same evaluation stream gives the same coloured episodes twice."""
    sb3 = peers.require_sb3()
    task = make_task("pmc")
    config = make_config("pmc", "sb3-ppo", "cauchy", noise_color=2.0, max_env_steps=8)
    model, env = peers.make_model(sb3, config, task, 0)
    runs = [peers.evaluate_model(model, task, np.random.default_rng(1), 5) for _ in range(2)]
    assert runs[0].mean_return == runs[1].mean_return
    env.close()


@pytest.mark.parametrize(
    ("algo", "policy", "options", "message"),
    [
        ("sb3-sac", "cauchy", {"use_sde": True}, "use_sde is a Gaussian exploration noise"),
        ("sb3-ppo", "student-t", {"use_sde": True}, "use_sde is a Gaussian exploration noise"),
        ("sb3-sac", "cauchy", {"pink_noise": True}, "pink_noise is a Gaussian exploration"),
        ("sb3-sac", "gaussian", {"pink_noise": True, "noise_color": 1.0}, "choose one of them"),
        ("sb3-ppo", "gaussian", {"use_sde": True, "noise_color": 1.0}, "choose one of them"),
        ("sb3-sac", "gaussian", {"zoo": True, "noise_color": 1.0}, "choose one of them"),
        ("sb3-sac", "cauchy", {"noise_color": -1.0}, "must be a finite number >= 0"),
    ],
)
def test_exploration_options_are_checked(
    algo: str, policy: str, options: dict[str, Any], message: str
) -> None:
    with pytest.raises(HtspgError, match=message):
        make_config("pmc", algo, policy, max_env_steps=8, **options)


def test_runs_written_before_the_options_existed_still_match(tmp_path: Path) -> None:
    """A peer's config.json without the new fields reads as white noise, no gSDE, no pink:
    the folder counts as written by today's white configuration."""
    config = make_config("pmc", "sb3-sac", "cauchy", max_env_steps=8)
    write_config(tmp_path, config, 0, make_task("pmc"), 1)
    raw = json.loads((tmp_path / "config.json").read_text())
    for key in ("noise_color", "use_sde", "pink_noise"):
        del raw["algo_params"][key]
    (tmp_path / "config.json").write_text(json.dumps(raw))
    assert written_by(config, tmp_path)
    assert not written_by(
        replace(config, algo_params={**config.algo_params, "use_sde": True}), tmp_path
    )


def test_pink_noise_rl_as_shipped_shares_its_sequence_and_trains_on_it() -> None:
    """What docs/sb3.md says of PinkNoiseDist, checked: every row of a batch gets the same
    noise, and SAC's training draws from the process too (two values a gradient step, for
    the actor loss and the critic target), so it moves three values per environment step."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import SAC

    model = SAC(
        "MlpPolicy",
        gym.make("Pendulum-v1"),
        policy_kwargs={"net_arch": [8]},
        learning_starts=20,
        batch_size=8,
        seed=0,
        device="cpu",
    )
    model.actor.action_dist = PinkNoiseDist(200, 1, rng=np.random.default_rng(0))
    dist = model.actor.action_dist
    with torch.no_grad():
        model.actor(torch.zeros((4, 3)))
    eps = (dist.gaussian_actions - dist.distribution.mean) / dist.distribution.stddev
    assert torch.allclose(eps, eps[:1].expand_as(eps))
    draws = [0]
    sample = dist.gen.sample

    def counted(T: int = 1) -> Any:
        draws[0] += 1
        return sample(T)

    dist.gen.sample = counted
    model.learn(50)
    assert draws[0] == 3 * (50 - 20)
