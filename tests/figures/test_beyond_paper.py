"""The ``beyond-paper`` figure: its entries, budgets, comparisons and tuning."""

from __future__ import annotations

from pathlib import Path

import pytest

from htspg.figures import catalog
from htspg.figures.catalog import beyond_paper
from htspg.figures.figure import entry_key
from htspg.figures.options import without_zoo
from htspg.figures.tuning import tuning_jobs
from htspg.runs.config import make_config


def test_every_task_has_ppo_sac_and_the_papers_methods_with_the_zoo_on_mcc() -> None:
    fig = catalog.figure("beyond-paper", tuned=False)
    keys = [entry_key(e) for e in fig.entries]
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
    """SAC (64-64) gets its task's SAC budget; PPO, HT-SPG and RPG share the other one; an
    rl-zoo3 anchor gets at most rl-zoo3's own."""
    for quick in (False, True):
        fig = catalog.figure("beyond-paper", quick=quick, tuned=False)
        budgets: dict[str, set[int]] = {}
        for e in fig.entries:
            if not e.overrides.get("zoo"):
                budgets.setdefault(e.panel, set()).add(e.overrides["max_env_steps"])
            kind = "sac" if e.algo == "sb3-sac" else "ppo"
            expected = beyond_paper.BEYOND_BUDGETS[e.env][kind]
            if e.overrides.get("zoo"):  # rl-zoo3's own budget, if smaller
                expected = min(expected, beyond_paper.ZOO_BUDGETS[e.algo])
            expected *= 0.05 if quick else 1
            assert e.overrides["max_env_steps"] == int(expected)
            if e.algo == "sb3-sac" and not e.overrides.get("zoo"):
                assert tuple(e.overrides["net_arch"]) == (64, 64)
            config = make_config(e.env, e.algo, e.policy, **e.overrides)
            evaluations = (
                beyond_paper.BEYOND_QUICK_EVALUATIONS if quick else beyond_paper.BEYOND_EVALUATIONS
            )
            assert config.eval_every_steps * evaluations == config.max_env_steps
        assert all(len(b) == 1 for b in budgets.values())
    quick = catalog.figure("beyond-paper", quick=True)
    assert "a twentieth of the step budget, 3 seeds" in quick.description
    assert quick.quick_seeds == beyond_paper.BEYOND_QUICK_SEEDS == 3


def test_tuning_runs_the_papers_methods_alone_with_the_full_budget() -> None:
    jobs = tuning_jobs("beyond-paper", Path("tune"), (100, 101))
    assert {key.split("/")[1] for key, *_ in jobs} == {"htspg-cauchy", "rpg-cauchy"}
    assert len(jobs) == 3 * 2 * 6  # tasks × methods × candidates, the seeds in one job
    for key, _, _, job in jobs:
        env = key.split("/")[0]
        assert job.config.max_env_steps == beyond_paper.BEYOND_BUDGETS[env]["ppo"]


def test_reproduce_quick_runs_three_seeds_unless_told(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`reproduce beyond-paper --quick` defaults to seeds 0-2; --seeds, or the full figure,
    keeps the usual 10."""
    from htspg import cli
    from htspg.figures import reproduce

    calls: list[tuple[int, ...]] = []

    def fake_run_figure(fig, out, *, seeds, **kwargs):  # noqa: ANN001, ANN003, ANN202
        calls.append(seeds)
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / f"{fig.name}.md").write_text("table\n")

    monkeypatch.setattr(reproduce, "run_figure", fake_run_figure)
    for extra in (["--quick"], ["--quick", "--seeds", "5"], []):
        assert cli.main(["reproduce", "beyond-paper", "--out", str(tmp_path), *extra]) == 0
    assert calls == [(0, 1, 2), tuple(range(5)), tuple(range(10))]


def test_without_rl_zoo3_the_anchor_rows_are_left_out(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import importlib.util

    from htspg import cli
    from htspg.figures import reproduce

    lean = without_zoo(catalog.figure("beyond-paper"))
    assert not any(e.overrides.get("zoo") for e in lean.entries)
    assert len(lean.entries) == len(catalog.figure("beyond-paper").entries) - 2
    assert lean.comparisons == beyond_paper.BEYOND_PAIRS  # no pair names an anchor
    ran: list[int] = []

    def fake_run_figure(fig, out, **kwargs):  # noqa: ANN001, ANN003, ANN202
        ran.append(len(fig.entries))
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / f"{fig.name}.md").write_text("table\n")

    monkeypatch.setattr(reproduce, "run_figure", fake_run_figure)
    find_spec = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name: None if name == "rl_zoo3" else find_spec(name)
    )
    assert cli.main(["reproduce", "beyond-paper", "--quick", "--out", str(tmp_path)]) == 0
    assert ran == [len(lean.entries)]
    assert "rl-zoo3 rows are left out" in capsys.readouterr().err
