"""The Sparse Hopper figures end to end at a tiny budget: panels, survival table, frames."""

from __future__ import annotations

import ctypes.util
from dataclasses import replace
from pathlib import Path

import pytest

from htspg.envs import TASKS
from htspg.experiments import catalog
from htspg.experiments.figures import Figure, run_figure

TINY = {
    "hidden": (8,),
    "batch_size": 2,
    "eval_episodes": 1,
    "final_eval_episodes": 1,
    "bc_steps": 5,
}


def _tiny(fig: Figure, **budget: int) -> Figure:
    entries = []
    for e in fig.entries:
        overrides = {**e.overrides, **TINY, **budget}
        if e.algo == "logo":
            overrides.update(min_batch_steps=50, bc_steps=300)
        entries.append(replace(e, overrides=overrides))
    return replace(fig, entries=tuple(entries))


def test_hopper_figures_are_defined_but_not_in_reproduce_all() -> None:
    """`reproduce all` stays the 1-D set; the Hopper figures have 5 seeds and their budgets."""
    assert "hopper" not in catalog.FIGURE_NAMES
    hopper = catalog.figure("hopper")
    assert hopper.seeds == tuple(range(5))
    assert {e.overrides["max_env_steps"] for e in hopper.entries} == {TASKS["hopper"].budget}
    labels = [e.display() for e in hopper.entries]
    assert any("LOGO" in x for x in labels) and any("no demonstrations" in x for x in labels)
    quick = catalog.figure("hopper", quick=True)
    assert quick.entries[0].overrides["max_env_steps"] == 100_000
    snaps = catalog.figure("hopper-snapshots")
    assert {e.policy for e in snaps.entries} == {"cauchy", "gaussian"}
    assert {e.overrides["iterations"] for e in snaps.entries} == {400}
    assert all("max_env_steps" not in e.overrides for e in snaps.entries)


def test_hopper_figure_writes_its_four_panels(tmp_path: Path) -> None:
    """A tiny `hopper` figure writes the usual outputs plus the four-panel Hopper PNG."""
    fig = _tiny(catalog.figure("hopper"), max_env_steps=300, eval_every_steps=150)
    results = run_figure(fig, tmp_path, seeds=(0, 1), progress=False)
    assert (tmp_path / "hopper-metrics.png").stat().st_size > 10_000
    final = results["hopper"]["at_common_end"]
    assert set(final) == {e.display() for e in fig.entries}
    assert "eval_episode_length" in next(iter(final.values()))


@pytest.mark.skipif(
    ctypes.util.find_library("OSMesa") is None, reason="needs libosmesa6 (make render-deps)"
)
def test_snapshot_figure_reports_survival_and_frames(tmp_path: Path) -> None:
    """A tiny `hopper-snapshots` writes the steps survived with intervals and a frame strip."""
    fig = _tiny(catalog.figure("hopper-snapshots", quick=True), iterations=2, eval_every=1)
    results = run_figure(fig, tmp_path, seeds=(0, 1), progress=False)
    survival = results["hopper"]["survival"]
    for stats in survival.values():
        assert stats["iteration"] == 2 and stats["seeds"] == 2
        assert stats["ci95"][0] <= stats["mean"] <= stats["ci95"][1]
    assert (tmp_path / "hopper-snapshots-frames.png").stat().st_size > 10_000
    assert "Steps survived per episode" in (tmp_path / "hopper-snapshots.md").read_text()
