"""The Sparse Hopper figures end to end at a tiny budget: panels, survival table, frames."""

from __future__ import annotations

import ctypes.util
from dataclasses import replace
from pathlib import Path

import pytest

from htspg.envs import TASKS
from htspg.experiments import catalog, hopper_report
from htspg.experiments.figures import Figure, run_figure
from htspg.experiments.store import write_json
from htspg.experiments.tuning import tuning_jobs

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
        if e.algo in ("logo", "trpo"):
            overrides.update(min_batch_steps=50)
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


def test_heavy_tailed_figure_gives_every_family_the_same_budget_and_tuning() -> None:
    """`hopper-heavy-tailed`: LOGO and TRPO with each of the three families, 5·10⁵ steps per
    seed with 20 evaluations, the heavy tails compared with the Gaussian of their learner;
    each family's σ0 tuned from the same three candidates at half the budget."""
    fig = catalog.figure("hopper-heavy-tailed")
    assert "hopper-heavy-tailed" not in catalog.FIGURE_NAMES
    assert {(e.algo, e.policy) for e in fig.entries} == {
        (a, f) for a in ("logo", "trpo") for f in ("gaussian", "cauchy", "student-t")
    }
    assert len({e.panel for e in fig.entries}) == 2
    assert {e.overrides["max_env_steps"] for e in fig.entries} == {500_000}
    assert {e.overrides["eval_every_steps"] for e in fig.entries} == {25_000}
    assert {e.overrides["min_batch_steps"] for e in fig.entries} == {5000}
    keys = {catalog.entry_key(e) for e in fig.entries}
    assert fig.comparisons and all(set(pair) <= keys for pair in fig.comparisons)
    quick = catalog.figure("hopper-heavy-tailed", quick=True)
    assert {e.overrides["max_env_steps"] for e in quick.entries} == {50_000}
    candidates = [catalog.tuning_candidates(e) for e in fig.entries]
    assert all(c == candidates[0] for c in candidates)
    assert candidates[0][0] == {"sigma": 1.0}  # LOGO's own σ0 first: it wins ties
    jobs = tuning_jobs("hopper-heavy-tailed", Path("unused"), catalog.TUNING_SEEDS)
    assert len(jobs) == len(fig.entries) * len(candidates[0])
    assert {job.config.max_env_steps for *_, job in jobs} == {250_000}


def test_heavy_tailed_figure_writes_both_modes_and_the_seeds_that_earned(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A tiny `hopper-heavy-tailed` writes its final-policy table in both modes, the seeds
    that ever earned a sparse reward, and the heavy-vs-Gaussian comparisons, and asks for
    the frames of the best and the worst seed of every configuration (rendering itself is
    tested in tests/test_cli_hopper.py)."""
    filmed: dict[str, Path] = {}

    def film(out: Path, name: str, folders: dict[str, Path]) -> dict[str, str]:
        for label, folder in folders.items():
            for which, seed in hopper_report.extreme_seeds(folder).items():
                filmed[f"{label}, {which}"] = seed
        return {"strip_png": str(out / f"{name}-frames.png")}

    monkeypatch.setattr(hopper_report, "extremes_strip", film)
    fig = _tiny(catalog.figure("hopper-heavy-tailed"), max_env_steps=120, eval_every_steps=60)
    results = run_figure(fig, tmp_path, seeds=(0, 1), progress=False)
    assert len(filmed) == 2 * len(fig.entries)
    assert {p.name for p in filmed.values()} == {"seed_0", "seed_1"}
    finals = results["hopper"]["finals"]
    assert set(finals) == {e.display() for e in fig.entries}
    for numbers in finals.values():
        assert numbers["seeds"] == 2 and numbers["ever_earned"]["of"] == 2
        assert {"stochastic", "deterministic"} <= set(numbers)
    md = (tmp_path / "hopper-heavy-tailed.md").read_text()
    assert "The final policies, both evaluation modes" in md
    assert "| LOGO (Student-t ν=2) | deterministic | 2 |" in md
    assert len(results["comparisons"]["pairs"]) == len(fig.comparisons)
    assert (tmp_path / "hopper-heavy-tailed-metrics.png").stat().st_size > 10_000


def test_extreme_seeds_rank_by_sparse_return_then_steps_survived(tmp_path: Path) -> None:
    """The best seed has the highest final sparse return, ties broken by steps survived;
    unfinished seeds are not ranked."""
    finals = {0: (5.0, 100.0), 1: (9.0, 50.0), 2: (5.0, 300.0), 3: None}
    for seed, final in finals.items():
        folder = tmp_path / f"seed_{seed}"
        folder.mkdir()
        (folder / "progress.csv").write_text("iteration,env_steps\n0,0\n")
        if final is not None:
            summary = {"seed": seed, "iterations": 1, "env_steps": 10}
            summary.update(final_mean_return=final[0], final_episode_length=final[1])
            write_json(folder / "summary.json", summary)
    picked = hopper_report.extreme_seeds(tmp_path)
    assert picked == {"best (seed 1)": tmp_path / "seed_1", "worst (seed 0)": tmp_path / "seed_0"}
