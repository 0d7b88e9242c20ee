"""The ``beyond-paper`` figure: its entries, budgets, comparisons and tuning."""

from __future__ import annotations

from pathlib import Path

from htspg.experiments import catalog
from htspg.experiments.config import make_config
from htspg.experiments.tuning import tuning_jobs


def test_every_task_has_ppo_sac_and_the_papers_methods_with_the_zoo_on_mcc() -> None:
    fig = catalog.figure("beyond-paper", tuned=False)
    keys = [catalog.entry_key(e) for e in fig.entries]
    assert len(keys) == len(set(keys))
    for env in ("mcc", "pendulum", "pmc"):
        for family in ("gaussian", "cauchy", "student-t"):
            assert f"{env}/sb3-ppo-{family}" in keys and f"{env}/sb3-sac-{family}" in keys
        assert f"{env}/htspg-cauchy" in keys and f"{env}/rpg-cauchy" in keys
    zoo = [e for e in fig.entries if e.overrides.get("zoo")]
    assert {(e.env, e.algo) for e in zoo} == {("mcc", "sb3-ppo"), ("mcc", "sb3-sac")}
    # every pair compares two entries of the figure
    assert all(x in keys and y in keys for x, y in fig.comparisons)


def test_budgets_are_equal_within_each_panel_and_a_twentieth_when_quick() -> None:
    """SAC (64-64) gets its task's SAC budget; PPO, HT-SPG and RPG share the other one."""
    for quick in (False, True):
        fig = catalog.figure("beyond-paper", quick=quick, tuned=False)
        budgets: dict[str, set[int]] = {}
        for e in fig.entries:
            budgets.setdefault(e.panel, set()).add(e.overrides["max_env_steps"])
            kind = "sac" if e.algo == "sb3-sac" else "ppo"
            expected = catalog.BEYOND_BUDGETS[e.env][kind] * (0.05 if quick else 1)
            assert e.overrides["max_env_steps"] == int(expected)
            if e.algo == "sb3-sac" and not e.overrides.get("zoo"):
                assert tuple(e.overrides["net_arch"]) == (64, 64)
            config = make_config(e.env, e.algo, e.policy, **e.overrides)
            assert config.eval_every_steps * catalog.BEYOND_EVALUATIONS == config.max_env_steps
        assert all(len(b) == 1 for b in budgets.values())
    assert "a twentieth" in catalog.figure("beyond-paper", quick=True).description


def test_tuning_runs_the_papers_methods_alone_with_the_full_budget() -> None:
    jobs = tuning_jobs("beyond-paper", Path("tune"), (100, 101))
    assert {key.split("/")[1] for key, *_ in jobs} == {"htspg-cauchy", "rpg-cauchy"}
    assert len(jobs) == 3 * 2 * 6  # tasks × methods × candidates, the seeds in one job
    for key, _, _, job in jobs:
        env = key.split("/")[0]
        assert job.config.max_env_steps == catalog.BEYOND_BUDGETS[env]["ppo"]
