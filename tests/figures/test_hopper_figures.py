"""The Sparse Hopper figures: their entries, budgets and tuning, and end to end at a tiny
budget (panels, final-policy tables, survival table, frames)."""

from __future__ import annotations

import ctypes.util
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from htspg.engine.executors import Executor, JobResult
from htspg.errors import HtspgError
from htspg.figures import catalog, replays
from htspg.figures.catalog import hopper as hopper_figures
from htspg.figures.figure import TUNING_SEEDS, Entry, Figure, Tuning, entry_key
from htspg.figures.reproduce import run_figure
from htspg.figures.tuning import tune, tuning_budget, tuning_jobs
from htspg.runs.files import read_progress, write_json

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


#: how ``htspg tune hopper`` searches
HOPPER = hopper_figures.HOPPER_TUNING


def _by_key(fig: Figure) -> dict[str, Entry]:
    return {entry_key(e): e for e in fig.entries}


def test_hopper_is_algorithm_1_and_labelled_variants_at_one_step_budget() -> None:
    """`hopper` (not in `reproduce all`): per family Algorithm 1, + baseline, + adam, + γ and
    + constant guidance, all with the converged BC warm start and guidance; HT-SPG (Cauchy)
    without demonstrations;
    LOGO with its own settings. 10 seeds, 5·10⁵ steps per seed for every entry, 10
    evaluations; the labels say which row is Algorithm 1 and which are variants."""
    assert "hopper" not in catalog.reproduce_all()
    fig = catalog.figure("hopper", tuned=False)
    assert fig.seeds == tuple(range(10))
    entries = _by_key(fig)
    tags = ("alg1", "baseline", "adam", "gamma", "constant-guidance")
    assert set(entries) == {
        *(f"hopper/htspg-{f}-{t}" for f in ("cauchy", "gaussian") for t in tags),
        "hopper/htspg-cauchy-no-demos",
        "hopper/logo-gaussian",
    }
    assert {e.overrides["max_env_steps"] for e in fig.entries} == {500_000}
    assert {e.overrides["eval_every_steps"] for e in fig.entries} == {50_000}
    for family, name in (("cauchy", "Cauchy"), ("gaussian", "Gaussian")):
        faithful = entries[f"hopper/htspg-{family}-alg1"]
        assert faithful.display() == f"HT-SPG ({name}), Algorithm 1"
        for key, value in hopper_figures.HOPPER_DEMONSTRATIONS.items():
            assert faithful.overrides[key] == value
        assert faithful.overrides["bc_holdout"] > 0 and faithful.overrides["bc_steps"] >= 10_000
        assert "optimizer" not in faithful.overrides and "baseline" not in faithful.overrides
        for tag, added, words in (
            ("baseline", {"baseline"}, "baseline"),
            ("adam", {"optimizer", "lr"}, "adam"),
            ("gamma", {"gamma"}, "γ = 0.995"),
            ("constant-guidance", {"guidance_schedule"}, "constant guidance"),
        ):
            variant = entries[f"hopper/htspg-{family}-{tag}"]
            assert variant.display() == f"HT-SPG ({name}) + {words} (variant)"
            changed = {
                k for k, v in variant.overrides.items() if v != faithful.overrides.get(k)
            }
            assert changed == {*added, "tag"}  # the variant's option and nothing else
    no_demos = entries["hopper/htspg-cauchy-no-demos"]
    assert not no_demos.overrides.get("bc_warm_start") and not no_demos.overrides.get("guidance")
    assert no_demos.display() == "HT-SPG (Cauchy), Algorithm 1, no demonstrations"
    logo = entries["hopper/logo-gaussian"].overrides
    assert (logo["batch_size"], logo["min_batch_steps"]) == (5, 5000)
    assert len(fig.comparisons) == 2 * 4 + 1 + 2  # the variants, the families, vs LOGO
    assert all(set(pair) <= set(entries) for pair in fig.comparisons)
    quick = catalog.figure("hopper", quick=True)
    assert {e.overrides["max_env_steps"] for e in quick.entries} == {50_000}
    assert quick.quick_seeds == 2 and "2 seeds by default" in quick.description


def test_snapshots_are_hoppers_algorithm_1_at_iteration_400_with_its_tuned_values() -> None:
    """`hopper-snapshots`: the Cauchy's and the Gaussian's Algorithm 1 of `hopper` (the same
    entry keys, so the same tuned values), 400 iterations instead of a step budget."""
    hopper = _by_key(catalog.figure("hopper", tuned=False))
    snaps = catalog.figure("hopper-snapshots", tuned=False)
    assert catalog.declared("hopper-snapshots").tuned_source == "hopper"
    assert [entry_key(e) for e in snaps.entries] == list(hopper_figures.HOPPER_FAMILY_PAIR)
    budget = {"max_env_steps", "iterations", "eval_every_steps", "eval_every"}
    for e in snaps.entries:
        same = hopper[entry_key(e)]
        assert {k: v for k, v in e.overrides.items() if k not in budget} == {
            k: v for k, v in same.overrides.items() if k not in budget
        }
        assert e.display() == same.display()
        assert e.overrides["iterations"] == 400 and "max_env_steps" not in e.overrides
    assert snaps.comparisons == (hopper_figures.HOPPER_FAMILY_PAIR,)
    quick = catalog.figure("hopper-snapshots", quick=True)
    assert {e.overrides["iterations"] for e in quick.entries} == {40}
    assert quick.quick_seeds == 2


def test_hopper_tuning_searches_each_familys_scale_then_step_size() -> None:
    """Stage 0: σ ∈ {0.1, 0.05, 0.02} and a learned log σ, each at the same η/σ²; stage 1:
    five η/σ² at the winner's σ, the middle one the winner itself; then nothing. The same
    candidates for both families' Algorithm 1; after them, the same four guidance weights
    for both families' + constant guidance; no other entry is tuned."""
    fig = catalog.figure("hopper", tuned=False)
    keys = [entry_key(e) for e in HOPPER.tuned(fig.entries)]
    after = list(hopper_figures.HOPPER_TUNED_AFTER)
    assert after == [f"hopper/htspg-{f}-constant-guidance" for f in hopper_figures.HOPPER_FAMILIES]
    assert HOPPER.rounds(keys) == [list(hopper_figures.HOPPER_FAMILY_PAIR), after]
    entries = _by_key(fig)
    for key in after:
        weights = HOPPER.candidates(entries[key])
        assert weights == [{"guidance": w} for w in (0.1, 0.3, 1.0, 3.0)]
        assert HOPPER.candidates(entries[key], 1, weights[0]) == []
    tuned = [entries[key] for key in hopper_figures.HOPPER_FAMILY_PAIR]
    firsts = [HOPPER.candidates(e) for e in tuned]
    assert firsts[0] == firsts[1] and len(firsts[0]) == 4
    assert {(c["sigma"], c["learn_sigma"]) for c in firsts[0]} == {
        (0.1, False),
        (0.05, False),
        (0.02, False),
        (0.05, True),
    }
    ratios = [c["lr"] / c["sigma"] ** 2 for c in firsts[0]]
    assert ratios == pytest.approx([3e-5] * 4)
    for winner in firsts[0]:
        seconds = [HOPPER.candidates(e, 1, winner) for e in tuned]
        assert seconds[0] == seconds[1] and len(seconds[0]) == 5
        assert winner in seconds[0]  # the middle step size is the stage-0 run
        scales = {(c["sigma"], c["learn_sigma"]) for c in seconds[0]}
        assert scales == {(winner["sigma"], winner["learn_sigma"])}
        steps = sorted(c["lr"] / winner["sigma"] ** 2 for c in seconds[0])
        assert steps == pytest.approx([3e-6, 1e-5, 3e-5, 9e-5, 3e-4], rel=0.01)
        assert HOPPER.candidates(tuned[0], 2, winner) == []
    # a figure tuned in one stage has nothing after it
    sparse = catalog.figure("sparse-1d", tuned=False).entries[0]
    assert len(Tuning().candidates(sparse)) == 6
    assert Tuning().candidates(sparse, 1, {"lr": 1e-5}) == []


def test_hopper_tuning_jobs_run_200_iterations_on_the_tuning_seeds() -> None:
    """Stage 0 of `htspg tune hopper`: the four scales of each family's Algorithm 1, 200
    iterations per seed on seeds 100-104 (no step budget), 4 evaluations and the final; +
    constant guidance waits for its Algorithm 1's winner, then runs at its σ and η."""
    jobs = tuning_jobs("hopper", Path("unused"), TUNING_SEEDS)
    assert len(jobs) == 2 * 4  # two families × four scales, a candidate's seeds in one job
    won = {"sigma": 0.02, "learn_sigma": False, "lr": 1.2e-08}
    earlier = {key: {"chosen": won} for key in hopper_figures.HOPPER_FAMILY_PAIR}
    keys = list(hopper_figures.HOPPER_TUNED_AFTER)
    guided = tuning_jobs("hopper", Path("unused"), TUNING_SEEDS, 0, earlier, keys=keys)
    assert len(guided) == 2 * 4
    for _, _, candidate, job in guided:
        c = job.config
        assert (c.sigma, c.learn_sigma, c.algo_params["lr"]) == tuple(won.values())
        assert c.algo_params["guidance"] == candidate["guidance"]
        assert c.algo_params["guidance_schedule"] == "constant" and c.iterations == 200
    for _, _, candidate, job in jobs:
        c = job.config
        assert (c.iterations, c.max_env_steps, c.eval_every, c.eval_every_steps) == (200, 0, 50, 0)
        assert c.seeds == TUNING_SEEDS and c.bc_holdout == 0.2 and c.bc_warm_start
        assert (c.sigma, c.learn_sigma, c.algo_params["lr"]) == tuple(candidate.values())
        assert c.algo_params["optimizer"] == "sgd" and not c.algo_params["baseline"]
        assert c.algo_params["guidance"] == 0.1
    single = tuning_jobs("hopper", Path("unused"), TUNING_SEEDS, seeds_per_job=1)
    assert len(single) == 2 * 4 * 5
    assert tuning_budget("hopper") == "200 iterations per seed"


class _Scored(Executor):
    """Pretends to train: each seed's final return peaks at σ = 0.05, η/σ² = 10⁻⁵ and a
    guidance weight of 1."""

    name = "scored"

    def __init__(self) -> None:
        self.ran: list[tuple[object, ...]] = []

    def _execute(self, todo, report, progress):  # noqa: ANN001, ANN202
        out = {}
        for i, job in todo:
            c = job.config
            rho = c.algo_params["lr"] / c.sigma**2
            ret = 100 - 50 * abs(math.log10(c.sigma / 0.05)) - 20 * abs(math.log10(rho / 1e-5))
            ret -= 5 * c.learn_sigma + (5 if c.policy == "gaussian" else 0)
            ret -= 10 * abs(math.log10(c.algo_params["guidance"]))  # best at w = 1
            guidance = c.algo_params["guidance_schedule"], c.algo_params["guidance"]
            self.ran.append((c.policy, c.sigma, c.learn_sigma, c.algo_params["lr"], *guidance))
            seeds = [{"final_success_rate": 1.0, "final_mean_return": ret + s % 2} for s in c.seeds]
            out[i] = JobResult(job, "done", {"seeds": seeds})
        return out


def test_staged_tune_reuses_the_first_stage_and_shares_the_winners(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`htspg tune hopper`, its runs faked: 4 + 4 runs per family (the stage-0 winner is not
    run again), then four guidance weights for each + constant guidance at its family's
    winner; each winner stored with every candidate's stage and scores; the other variants
    and the run without demonstrations take their Algorithm 1's values as NOT_TUNED says (+
    adam only σ), LOGO none, and the snapshots the same as `hopper`."""
    executor = _Scored()
    record = tune(
        "hopper", tmp_path, executor=executor, write_to=tmp_path / "hopper.json", progress=False
    )
    assert len(executor.ran) == len(set(executor.ran)) == 2 * (4 + 4 + 4)
    assert json.loads((tmp_path / "hopper.json").read_text()) == record
    assert record["budget"] == "200 iterations per seed"
    assert record["score"].startswith("mean final return")
    after = list(hopper_figures.HOPPER_TUNED_AFTER)
    assert sorted(record["entries"]) == sorted([*hopper_figures.HOPPER_FAMILY_PAIR, *after])
    best = {"sigma": 0.05, "learn_sigma": False, "lr": 2.5e-08}
    for key in hopper_figures.HOPPER_FAMILY_PAIR:
        tuned = record["entries"][key]
        assert tuned["chosen"] == best
        assert [c["stage"] for c in tuned["candidates"]] == [0] * 4 + [1] * 4
        assert all(np.isfinite(c["mean_final_mean_return"]) for c in tuned["candidates"])
    for key in after:
        assert record["entries"][key]["chosen"] == {"guidance": 1.0}
    guided = [r for r in executor.ran if r[4] == "constant"]
    assert {r[1:4] for r in guided} == {tuple(best.values())} and len(guided) == 2 * 4
    monkeypatch.setattr(catalog, "load_tuned", lambda name: record if name == "hopper" else {})
    entries = _by_key(catalog.figure("hopper"))
    for family in ("cauchy", "gaussian"):
        for tag in ("alg1", "baseline", "gamma", "constant-guidance"):
            overrides = entries[f"hopper/htspg-{family}-{tag}"].overrides
            assert {k: overrides[k] for k in best} == best
        assert entries[f"hopper/htspg-{family}-constant-guidance"].overrides["guidance"] == 1.0
        assert entries[f"hopper/htspg-{family}-alg1"].overrides["guidance"] == 0.1
        adam = entries[f"hopper/htspg-{family}-adam"].overrides
        assert (adam["sigma"], adam["optimizer"]) == (0.05, "adam")
        assert adam["lr"] == hopper_figures.HOPPER_ADAM_LR  # its own units: not Algorithm 1's η
    assert entries["hopper/htspg-cauchy-no-demos"].overrides["lr"] == best["lr"]
    assert "sigma" not in entries["hopper/logo-gaussian"].overrides
    for e in catalog.figure("hopper-snapshots").entries:
        assert {k: e.overrides[k] for k in best} == best
    with pytest.raises(HtspgError, match="htspg tune hopper"):
        tune("hopper-snapshots", tmp_path / "snaps", executor=executor)


def test_tune_only_some_entries_keeps_the_others_stored(tmp_path: Path) -> None:
    """`htspg tune hopper --entry KEY`: only the named entries run (a TUNED_AFTER one at its
    source's stored winner); the other records stay as stored and the retuned ones carry
    their own command and date; an unknown key or a missing source is one clear error."""
    stored = tmp_path / "hopper.json"
    won = {"sigma": 0.02, "learn_sigma": False, "lr": 1.2e-08}
    alg1 = {key: {"chosen": won, "candidates": []} for key in hopper_figures.HOPPER_FAMILY_PAIR}
    write_json(stored, {"command": "htspg tune hopper", "date": "2026-12-15", "entries": alg1})
    executor = _Scored()
    only = tuple(hopper_figures.HOPPER_TUNED_AFTER)
    record = tune(
        "hopper", tmp_path, executor=executor, write_to=stored, progress=False, only=only,
        command="htspg tune hopper --entry ...",
    )
    assert len(executor.ran) == 2 * 4 and {r[1:4] for r in executor.ran} == {tuple(won.values())}
    assert (record["command"], record["date"]) == ("htspg tune hopper", "2026-12-15")
    assert sorted(record["entries"]) == sorted([*hopper_figures.HOPPER_FAMILY_PAIR, *only])
    for key in hopper_figures.HOPPER_FAMILY_PAIR:
        assert record["entries"][key] == alg1[key]
    for key in only:
        assert record["entries"][key]["chosen"] == {"guidance": 1.0}
        assert record["entries"][key]["command"] == "htspg tune hopper --entry ..."
    assert json.loads(stored.read_text()) == record
    with pytest.raises(HtspgError, match="not a tuned entry of hopper.*htspg-cauchy-alg1"):
        tune("hopper", tmp_path, executor=executor, write_to=stored, only=("hopper/nope",))
    write_json(stored, {"entries": {}})
    with pytest.raises(HtspgError, match="--entry hopper/htspg-cauchy-alg1 first"):
        tune("hopper", tmp_path, executor=executor, write_to=stored, only=only[:1])
    stored.write_text("{half")
    with pytest.raises(HtspgError, match=f"cannot read the stored tuning {stored}"):
        tune("hopper", tmp_path, executor=executor, write_to=stored, only=only[:1])


def test_retuning_a_source_alone_names_the_entries_tuned_on_top_of_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`--entry hopper/htspg-cauchy-alg1` alone: a note that + constant guidance keeps the
    weight it was tuned with at the old winner, and how to tune it again."""
    tune(
        "hopper", tmp_path, executor=_Scored(), write_to=tmp_path / "hopper.json",
        progress=False, only=("hopper/htspg-cauchy-alg1",),
    )  # fmt: skip
    err = capsys.readouterr().err
    assert "note: hopper/htspg-cauchy-constant-guidance keeps the values" in err
    assert "add --entry hopper/htspg-cauchy-constant-guidance" in err
    assert "gaussian-constant-guidance" not in err


def test_hopper_figure_writes_its_panels_finals_and_comparisons(tmp_path: Path) -> None:
    """A tiny `hopper` (every entry, variants included, trained) writes the usual outputs,
    the Hopper metrics PNG, the final-policy table in both modes and the eleven comparisons."""
    fig = _tiny(catalog.figure("hopper"), max_env_steps=300, eval_every_steps=150)
    results = run_figure(fig, tmp_path, seeds=(0, 1), progress=False)
    assert (tmp_path / "hopper-metrics.png").stat().st_size > 10_000
    final = results["hopper"]["at_common_end"]
    assert set(final) == {e.display() for e in fig.entries}
    assert "eval_episode_length" in next(iter(final.values()))
    assert len(results["comparisons"]["pairs"]) == len(fig.comparisons) == 11
    md = (tmp_path / "hopper.md").read_text()
    assert "| HT-SPG (Cauchy), Algorithm 1 | deterministic | 2 |" in md
    assert "| HT-SPG (Gaussian) + adam (variant) | stochastic | 2 |" in md
    bc = json.loads((tmp_path / "runs/hopper/htspg-cauchy-alg1/seed_0/bc.json").read_text())
    assert bc["holdout"]["steps"] > 0 and bc["patience"] == 200
    # iteration 0 of every configuration: the warm start's own evaluation, both modes
    start = results["hopper"]["start"]
    assert set(start) == set(final)
    assert "## Iteration 0: each policy before its first update" in md
    firsts = [
        read_progress(tmp_path / f"runs/hopper/htspg-cauchy-alg1/seed_{s}/progress.csv")[0]
        for s in (0, 1)
    ]
    survived = start["HT-SPG (Cauchy), Algorithm 1"]["deterministic"]["episode_length"]
    assert firsts[0]["iteration"] == 0
    expected = np.mean([r["eval_det_episode_length"] for r in firsts])
    assert survived["mean"] == pytest.approx(expected)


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
    assert "hopper-heavy-tailed" not in catalog.reproduce_all()
    assert {(e.algo, e.policy) for e in fig.entries} == {
        (a, f) for a in ("logo", "trpo") for f in ("gaussian", "cauchy", "student-t")
    }
    assert len({e.panel for e in fig.entries}) == 2
    assert {e.overrides["max_env_steps"] for e in fig.entries} == {500_000}
    assert {e.overrides["eval_every_steps"] for e in fig.entries} == {25_000}
    assert {e.overrides["min_batch_steps"] for e in fig.entries} == {5000}
    keys = {entry_key(e) for e in fig.entries}
    assert fig.comparisons and all(set(pair) <= keys for pair in fig.comparisons)
    quick = catalog.figure("hopper-heavy-tailed", quick=True)
    assert {e.overrides["max_env_steps"] for e in quick.entries} == {50_000}
    candidates = [Tuning().candidates(e) for e in fig.entries]
    assert all(c == candidates[0] for c in candidates)
    assert candidates[0][0] == {"sigma": 1.0}  # LOGO's own σ0 first: it wins ties
    jobs = tuning_jobs("hopper-heavy-tailed", Path("unused"), TUNING_SEEDS)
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
            for which, seed in replays.extreme_seeds(folder).items():
                filmed[f"{label}, {which}"] = seed
        return {"strip_png": str(out / f"{name}-frames.png")}

    monkeypatch.setattr(replays, "extremes_strip", film)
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
    picked = replays.extreme_seeds(tmp_path)
    assert picked == {"best (seed 1)": tmp_path / "seed_1", "worst (seed 0)": tmp_path / "seed_0"}


def test_long_figure_runs_hoppers_algorithm_1_and_logo_at_three_million_steps() -> None:
    """`hopper-long`: `hopper`'s Algorithm 1 of each family and its LOGO, with `hopper`'s
    tuned values, at 3·10⁶ steps a seed and an evaluation every 10⁵ steps."""
    fig = catalog.figure("hopper-long")
    hopper = {entry_key(e): e for e in catalog.figure("hopper").entries}
    assert [entry_key(e) for e in fig.entries] == [
        "hopper/htspg-cauchy-alg1",
        "hopper/htspg-gaussian-alg1",
        "hopper/logo-gaussian",
    ]
    budget = ("max_env_steps", "eval_every_steps")
    for entry in fig.entries:
        assert entry.overrides["max_env_steps"] == 3_000_000
        assert entry.overrides["eval_every_steps"] == 100_000
        same = hopper[entry_key(entry)]
        assert {k: v for k, v in entry.overrides.items() if k not in budget} == {
            k: v for k, v in same.overrides.items() if k not in budget
        }
    keys = {entry_key(e) for e in fig.entries}
    assert fig.comparisons and all(set(pair) <= keys for pair in fig.comparisons)
    assert catalog.declared("hopper-long").tuned_source == "hopper"
