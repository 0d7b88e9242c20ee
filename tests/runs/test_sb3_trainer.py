"""The Stable-Baselines3 peers: configs, evaluation, run folders, figures with peer curves."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from htspg import cli  # noqa: E402
from htspg.engine.grid import Job  # noqa: E402
from htspg.envs import ENV_IDS, make_task  # noqa: E402
from htspg.errors import HtspgError  # noqa: E402
from htspg.figures import catalog  # noqa: E402
from htspg.figures.figure import Entry, Figure, StepBudget  # noqa: E402
from htspg.figures.options import with_peers  # noqa: E402
from htspg.figures.reproduce import summarize_figure  # noqa: E402
from htspg.runs import sb3_trainer  # noqa: E402
from htspg.runs.config import make_config  # noqa: E402
from htspg.runs.defaults import EVALUATIONS_PER_RUN, load_tuned  # noqa: E402
from htspg.runs.train import train  # noqa: E402

SUMMARY_KEYS = {
    "seed",
    "final_success_rate",
    "final_mean_return",
    "env_steps",
    "iterations",
    "wall_s",
}


def _tiny(steps: int, every: int) -> dict[str, Any]:
    return {
        "max_env_steps": steps,
        "iterations": 1_000_000,
        "eval_every_steps": every,
        "eval_episodes": 2,
        "final_eval_episodes": 5,
    }


def _tiny_figure(env: str, steps: int, every: int) -> Figure:
    """A one-panel figure: HT-SPG (Cauchy) on ``env`` at a tiny step budget, plus the peers."""
    base = Figure(
        "peers-test",
        "HT-SPG vs the SB3 peers at a tiny budget",
        (Entry(env, "htspg", "cauchy", {"sigma": 0.05, **_tiny(steps, every)}),),
    )
    return with_peers(base)


def test_peer_configs_are_validated() -> None:
    config = make_config("mario", "sb3-ppo", "gaussian", max_env_steps=100)
    assert config.algo == "sb3-ppo"
    assert make_config("mario", "sb3-sac", "cauchy", max_env_steps=100).policy == "cauchy"
    assert make_config("mario", "sb3-ppo", "student-t", max_env_steps=100).policy == "student-t"
    with pytest.raises(HtspgError, match="step budget"):
        make_config("mario", "sb3-ppo", "gaussian", iterations=10)  # an iteration budget only
    # a task with a figure gives every learner its step budget by default
    assert make_config("mario", "sb3-ppo", "gaussian").max_env_steps == 1_000_000
    with pytest.raises(HtspgError, match="sb3-ppo"):  # the error lists the peers as choices
        make_config("mario", "sb3-dqn", "gaussian", max_env_steps=100)


def test_with_peers_adds_ppo_and_sac_with_the_panel_budget() -> None:
    fig = catalog.figure("sparse-1d", quick=True)
    added = with_peers(fig).entries[len(fig.entries) :]
    assert [(e.env, e.algo) for e in added] == [
        (env, algo) for env in ("mario", "pmc", "pendulum") for algo in ("sb3-ppo", "sb3-sac")
    ]
    for entry in added:
        budget = StepBudget().task_values(entry.env, "quick")
        assert entry.policy == "gaussian"
        assert entry.overrides["max_env_steps"] == budget["max_env_steps"]
        assert entry.overrides["eval_every_steps"] == budget["eval_every_steps"]
    # the parametrization figure has no task panel of its own: nothing to add
    param = catalog.figure("parametrization", quick=True)
    assert with_peers(param) is param


def test_missing_sb3_says_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import now raises ImportError
    with pytest.raises(HtspgError, match=r"install htspg\[sb3\]"):
        sb3_trainer.require_sb3()


def test_evaluate_model_plays_fixed_length_episodes_of_the_batched_task() -> None:
    import gymnasium as gym
    from stable_baselines3 import PPO

    task = make_task("pmc")
    model = PPO("MlpPolicy", gym.make(ENV_IDS["pmc"]), seed=0, device="cpu")
    a = sb3_trainer.evaluate_model(model, task, np.random.default_rng(3), 4)
    b = sb3_trainer.evaluate_model(model, task, np.random.default_rng(3), 4)
    assert a.success_rate.shape == (1,) and set(a.events) == {"far_goal", "near_goal"}
    assert a.mean_return == b.mean_return and a.episode_length == b.episode_length
    assert 1 <= a.episode_length[0] <= task.max_episode_steps


def _check_runs(out: Path, env: str, seeds: tuple[int, ...], steps: int, every: int) -> None:
    task = make_task(env)
    others = [f"eval_{e}_rate" for e in task.event_reduce if e != task.success_event]
    for algo in ("sb3-ppo", "sb3-sac"):
        for seed in seeds:
            folder = out / "runs" / env / f"{algo}-gaussian" / f"seed_{seed}"
            config = json.loads((folder / "config.json").read_text())
            assert (config["seed"], config["algo"], config["max_env_steps"]) == (seed, algo, steps)
            with open(folder / "progress.csv", newline="") as f:
                rows = list(csv.DictReader(f))
            for column in ("iteration", "env_steps", "eval_mean_return", "eval_success_rate"):
                assert column in rows[0]
            assert all(c in rows[0] for c in [*others, "wall_s"])
            assert [int(r["env_steps"]) for r in rows] == list(range(0, steps + 1, every))
            summary = json.loads((folder / "summary.json").read_text())
            assert SUMMARY_KEYS <= set(summary)
            assert all(f"final_{e[5:]}" in summary for e in others)
            assert (summary["seed"], summary["env_steps"]) == (seed, steps)
            assert (folder / "model.zip").exists() and (folder / "sb3.json").exists()


def test_reproduce_with_peers_writes_run_folders_table_and_figure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    steps, every, seeds = 160, 80, (0, 1)  # multiples of PPO's 8 environment copies
    tiny = _tiny_figure("pmc", steps, every)
    base = Figure("peers-test", "HT-SPG vs the SB3 peers at a tiny budget", tiny.entries[:1])
    monkeypatch.setattr(catalog, "figure", lambda name, quick=False: base)
    args = ["reproduce", "sparse-1d", "--with-peers", "--seeds", "0,1", "--out", str(tmp_path)]
    assert cli.main(args) == 0
    out = tmp_path / "peers-test"
    _check_runs(out, "pmc", seeds, steps, every)
    table = (out / "peers-test.md").read_text()
    assert "PPO (SB3, Gaussian)" in table and "SAC (SB3, Gaussian)" in table
    assert (out / "peers-test.png").stat().st_size > 10_000
    results = json.loads((out / "results.json").read_text())
    labels = [e["label"] for e in results["entries"]]
    assert labels == ["HT-SPG (Cauchy)", "PPO (SB3, Gaussian)", "SAC (SB3, Gaussian)"]
    # the peers stop at exactly the budget (HT-SPG at the end of the iteration that reaches it)
    assert [e["env_steps_per_seed"]["mean"] for e in results["entries"][1:]] == [steps, steps]
    assert results["description"].endswith("with SB3 PPO and SAC peers")
    # the executors see the finished peer jobs as finished, and train reuses their seeds
    for entry in tiny.entries[1:]:
        config = make_config(entry.env, entry.algo, entry.policy, seeds=seeds, **entry.overrides)
        assert Job(config, out / "runs").finished()
        summary = out / "runs" / "pmc" / f"{entry.algo}-gaussian" / "seed_1" / "summary.json"
        before = summary.read_text()
        result = train(config, out / "runs", progress=False)
        assert summary.read_text() == before
        assert [s["seed"] for s in result.summaries] == list(seeds)


def test_unfinished_peer_seed_restarts_and_foreign_folder_is_refused(tmp_path: Path) -> None:
    config = make_config("mario", "sb3-ppo", "gaussian", seeds=(0,), **_tiny(100, 50))
    first = train(config, tmp_path, progress=False).summaries[0]
    folder = tmp_path / "mario" / "sb3-ppo-gaussian" / "seed_0"
    (folder / "summary.json").unlink()  # as if killed before the end: the seed starts over
    again = train(config, tmp_path, progress=False).summaries[0]
    assert {k: v for k, v in again.items() if k != "wall_s"} == {
        k: v for k, v in first.items() if k != "wall_s"
    }
    other = make_config("mario", "sb3-ppo", "gaussian", seeds=(0,), gamma=0.9, **_tiny(100, 50))
    with pytest.raises(HtspgError, match="different configuration"):
        train(other, tmp_path, progress=False)


@pytest.mark.slow
def test_peer_figure_on_mario_at_2000_steps(tmp_path: Path) -> None:
    """The tiny end-to-end check of the brief: 2000 steps, 2 seeds, evaluations every 1000."""
    steps, every, seeds = 2000, 1000, (0, 1)
    fig = _tiny_figure("mario", steps, every)
    from htspg.figures.reproduce import run_figure

    results = run_figure(fig, tmp_path, seeds=seeds, progress=False)
    _check_runs(tmp_path, "mario", seeds, steps, every)
    assert len(results["entries"]) == 3
    summarize_figure(fig, tmp_path, seeds)
    assert "SAC (SB3, Gaussian)" in (tmp_path / "peers-test.md").read_text()


def test_peers_heavy_tailed_figure_gives_ppo_three_families_at_the_1d_budgets() -> None:
    tuned = load_tuned("sparse-1d")["entries"]
    for quick, steps in ((False, 1_000_000), (True, 100_000)):
        fig = catalog.figure("peers-heavy-tailed", quick=quick)
        assert [(e.env, e.algo, e.policy) for e in fig.entries] == [
            (env, algo, family)
            for env in ("mario", "pmc", "pendulum")
            for algo, family in (
                ("sb3-ppo", "gaussian"),
                ("sb3-ppo", "cauchy"),
                ("sb3-ppo", "student-t"),
                ("htspg", "cauchy"),
            )
        ]
        for entry in fig.entries:
            assert entry.overrides["max_env_steps"] == steps
            assert entry.overrides["eval_every_steps"] == steps // EVALUATIONS_PER_RUN
            if entry.algo == "htspg":  # the reference runs sparse-1d's tuned step size
                assert entry.overrides["lr"] == tuned[f"{entry.env}/htspg-cauchy"]["chosen"]["lr"]
    assert with_peers(fig) is fig  # it has its peers already
    assert "a tenth" in catalog.figure("peers-heavy-tailed", quick=True).description


def test_make_model_gives_ppo_sb3s_gaussian_or_an_htspg_family() -> None:
    from stable_baselines3.common.policies import ActorCriticPolicy

    from htspg.sb3 import HeavyTailedPolicy

    sb3 = sb3_trainer.require_sb3()
    task = make_task("pmc")
    gaussian, env = sb3_trainer.make_model(
        sb3, make_config("pmc", "sb3-ppo", "gaussian", max_env_steps=8), task, 0
    )
    assert type(gaussian.policy) is ActorCriticPolicy
    envs = sb3_trainer.PPO_ENVS
    assert (gaussian.n_envs, gaussian.n_steps) == (envs, 2048 // envs)
    env.close()
    config = make_config("pmc", "sb3-ppo", "student-t", nu=3.0, max_env_steps=8)
    model, env = sb3_trainer.make_model(sb3, config, task, 0)
    assert isinstance(model.policy, HeavyTailedPolicy)
    assert (model.policy.family.name, model.policy.family.params) == ("student-t", {"nu": 3.0})
    # the same networks and initial scale as SB3's Gaussian: only the distribution differs
    assert model.policy.log_std.tolist() == gaussian.policy.log_std.tolist() == [0.0]
    env.close()
    sac, env = sb3_trainer.make_model(
        sb3, make_config("pmc", "sb3-sac", "gaussian", max_env_steps=8), task, 0
    )
    assert sac.n_envs == 1
    env.close()


def test_heavy_tailed_ppo_run_writes_its_family_and_evaluates_on_crossings(tmp_path: Path) -> None:
    # evaluations every 50 steps: PPO steps 8 copies, so rows come at the first count past
    # each multiple of 50, and the run ends at the first multiple of 8 at or past the budget
    config = make_config("pmc", "sb3-ppo", "cauchy", seeds=(0,), **_tiny(150, 50))
    summary = train(config, tmp_path, progress=False).summaries[0]
    folder = tmp_path / "pmc" / "sb3-ppo-cauchy" / "seed_0"
    with open(folder / "progress.csv", newline="") as f:
        steps = [int(r["env_steps"]) for r in csv.DictReader(f)]
    assert steps == [0, 56, 104, 152] and summary["env_steps"] == 152
    sb3_json = json.loads((folder / "sb3.json").read_text())
    assert (sb3_json["policy"], sb3_json["family"], sb3_json["n_envs"]) == (
        "HeavyTailedPolicy",
        "cauchy",
        sb3_trainer.PPO_ENVS,
    )
    from stable_baselines3 import PPO

    loaded = PPO.load(folder / "model.zip", device="cpu")
    assert loaded.policy.family.name == "cauchy"
    # a second call reuses the finished seed
    assert train(config, tmp_path, progress=False).summaries[0] == summary


def test_a_peer_run_evaluates_both_modes_with_sacs_net_arch(tmp_path: Path) -> None:
    """Every row has the deterministic policy's cells beside the stochastic one's, the
    summary its final_det_* keys; SAC's networks are ``net_arch``."""
    config = make_config(
        "pmc", "sb3-sac", "cauchy", seeds=(0,), net_arch=(16, 16), **_tiny(120, 60)
    )
    summary = train(config, tmp_path, progress=False).summaries[0]
    folder = tmp_path / "pmc" / "sb3-sac-cauchy" / "seed_0"
    with open(folder / "progress.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    for column in ("eval_det_success_rate", "eval_det_mean_return", "eval_det_near_goal_rate"):
        assert all(r[column] != "" for r in rows)
    assert {"final_det_success_rate", "final_det_mean_return"} <= set(summary)
    actor = json.loads((folder / "sb3.json").read_text())["policy_architecture"]
    assert "out_features=16" in actor and "out_features=256" not in actor


def test_deterministic_evaluation_of_a_model_is_its_predicted_mode() -> None:
    """``deterministic`` plays ``predict(obs, deterministic=True)``: with a huge scale the
    stochastic returns move, the deterministic ones do not."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    task = make_task("pmc")
    model = PPO("MlpPolicy", gym.make(ENV_IDS["pmc"]), seed=0, device="cpu")
    evaluate = sb3_trainer.evaluate_model
    det = [evaluate(model, task, np.random.default_rng(s), 3, True) for s in (1, 2)]
    assert det[0].mean_return == det[1].mean_return  # one start state: the same episodes
    stochastic = sb3_trainer.evaluate_model(model, task, np.random.default_rng(1), 3)
    assert stochastic.mean_return != det[0].mean_return


def test_mcc_peers_train_on_gymnasiums_own_environment() -> None:
    """The batched MountainCarContinuous evaluates; SB3 trains on Gymnasium's own env."""
    sb3 = sb3_trainer.require_sb3()
    task = make_task("mcc")
    assert sb3_trainer.train_env_id(task) == "MountainCarContinuous-v0"
    assert sb3_trainer.train_env_id(make_task("pmc")) == ENV_IDS["pmc"]
    config = make_config("mcc", "sb3-ppo", "cauchy", max_env_steps=8)
    model, env = sb3_trainer.make_model(sb3, config, task, 0)
    assert env.envs[0].spec.id == "MountainCarContinuous-v0"
    env.close()


def test_zoo_needs_the_gaussian_policy() -> None:
    with pytest.raises(HtspgError, match="Gaussian policy"):
        make_config("mcc", "sb3-ppo", "cauchy", zoo=True, max_env_steps=8)
