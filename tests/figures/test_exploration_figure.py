"""``exploration-map`` as declared: its grid and competitors per task and learner, budgets,
the comparisons Holm's correction runs over, and running one task of it alone."""

from __future__ import annotations

from collections import Counter

import pytest

from htspg.errors import HtspgError
from htspg.figures import catalog
from htspg.figures.catalog import exploration
from htspg.figures.figure import entry_key


def test_the_grid_and_the_competitors_of_every_panel() -> None:
    fig = catalog.figure("exploration-map")
    grid = exploration.GRID_SAC
    # SB3's SAC as shipped is a row of its own unless it is the grid's white Gaussian cell
    shipped = 0 if grid == "sb3-sac" else 1
    counts = Counter((e.env, e.algo) for e in fig.entries)
    for env in exploration.CHEAP_TASKS:
        assert counts[(env, grid)] >= 9  # 3 families × 3 colours
        assert counts[(env, "sb3-ppo")] == 10  # the grid and SB3's gSDE
        sac = sum(n for (task, algo), n in counts.items() if task == env and "sac" in algo)
        assert sac == 9 + shipped + 2  # the grid, (as shipped), gSDE, pink-noise-rl
    on_costly = sum(n for (task, _), n in counts.items() if task == exploration.COSTLY_TASK)
    assert on_costly == 1 + len(exploration.SINGLED_OUT) + shipped + 2
    sac = [e for e in fig.entries if e.algo.endswith("sac")]
    assert {tuple(e.overrides["net_arch"]) for e in sac} == {(64, 64)}
    cells = {(e.policy, e.overrides.get("noise_color")) for e in fig.entries if e.algo == grid}
    assert cells >= {(f, b) for f in exploration.MAP_FAMILIES for b in exploration.MAP_BETAS}
    assert fig.tuning is None and "map" in fig.outputs
    assert len({entry_key(e) for e in fig.entries}) == len(fig.entries)


def test_budgets_per_task_and_learner_and_the_quick_share() -> None:
    full = {entry_key(e): e.overrides for e in catalog.figure("exploration-map").entries}
    quick = {entry_key(e): e.overrides for e in catalog.figure("exploration-map", True).entries}
    assert full["mcc/sb3-sac-gaussian-gsde"]["max_env_steps"] == 50_000
    assert full["mcc/sb3-sac-gaussian-gsde"]["eval_every_steps"] == 5_000
    assert full["ball-in-cup/sb3-sac-gaussian-pink"]["max_env_steps"] == 100_000
    assert full["pmc/sb3-ppo-cauchy-beta1"]["max_env_steps"] == 50_000
    assert quick["mcc/sb3-sac-gaussian-gsde"]["max_env_steps"] == 5_000
    assert quick["mcc/sb3-sac-gaussian-gsde"]["eval_every_steps"] == 1_000


def test_every_row_is_compared_with_sb3s_default_and_heavy_tails_with_the_gaussian() -> None:
    fig = catalog.figure("exploration-map")
    keys = {entry_key(e) for e in fig.entries}
    pairs = set(fig.comparisons)
    assert all(set(p) <= keys for p in pairs)
    grid = exploration.GRID_SAC
    sac_default = exploration.reference_key("mcc", "sac")
    assert sac_default in keys
    assert (f"mcc/{grid}-cauchy-beta1", sac_default) in pairs
    assert ("mcc/sb3-sac-gaussian-pink", sac_default) in pairs
    assert ("pmc/sb3-ppo-cauchy-beta0", "pmc/sb3-ppo-gaussian-beta0") in pairs  # PPO's default
    assert (f"pendulum/{grid}-student-t-beta2", f"pendulum/{grid}-gaussian-beta2") in pairs
    # every row but the panels' references is compared with its panel's reference
    references = {exploration.reference_key(e.env, exploration.learner_kind(e.algo))
                  for e in fig.entries}  # fmt: skip
    assert sum(1 for p in pairs if p[1] in references) == len(keys) - len(references)


def test_one_task_of_the_figure_runs_alone() -> None:
    fig = catalog.figure("exploration-map").only_tasks(["pmc"])
    assert {e.env for e in fig.entries} == {"pmc"}
    assert fig.comparisons and all(p[0].startswith("pmc/") for p in fig.comparisons)
    with pytest.raises(HtspgError, match="no task hopper; its tasks: ball-in-cup, mcc"):
        catalog.figure("exploration-map").only_tasks(["hopper"])
