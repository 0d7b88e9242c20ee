"""Figure definitions: pendulum-long's budget and tuned values, the backend override, and
the tuning machinery the figures share (one or more stages, entries that take another's
tuned values)."""

from __future__ import annotations

from pathlib import Path

import pytest

from htspg.errors import HtspgError
from htspg.figures import catalog
from htspg.figures.tuning import tune, tuning_budget, tuning_jobs


def test_pendulum_long_is_the_sparse_1d_pendulum_panel_at_ten_times_the_budget() -> None:
    """The same entries with the same tuned values as sparse-1d's Pendulum panel, 10⁷
    steps per seed (a fortieth of that with --quick), evaluations spaced as ever (40 a run)."""
    panel = [e for e in catalog.figure("sparse-1d").entries if e.env == "pendulum"]
    long = catalog.figure("pendulum-long").entries
    assert [(e.algo, e.policy, e.label) for e in long] == [
        (e.algo, e.policy, e.label) for e in panel
    ]
    for short, entry in zip(panel, long, strict=True):
        tuned = {
            k: v
            for k, v in short.overrides.items()
            if k not in catalog.budget_overrides("pendulum", False)
        }
        assert {k: entry.overrides[k] for k in tuned} == tuned
        assert entry.overrides["max_env_steps"] == 10 * short.overrides["max_env_steps"] == 10**7
        assert entry.overrides["eval_every_steps"] == 10**7 // 40
    quick = catalog.figure("pendulum-long", quick=True)
    assert {e.overrides["max_env_steps"] for e in quick.entries} == {250_000}
    assert "a fortieth" in quick.description
    assert "pendulum-long" not in catalog.FIGURE_NAMES  # not part of `reproduce all`


def test_with_backend_sets_every_entry() -> None:
    fig = catalog.with_backend(catalog.figure("sparse-1d", quick=True), "numpy")
    assert {e.overrides["backend"] for e in fig.entries} == {"numpy"}


def test_one_stage_figures_keep_their_six_candidates_and_budget() -> None:
    """The staged search is `hopper`'s alone: `sparse-1d` still tunes every entry with six
    candidates at a quarter of its budget, in one stage, ranked by success first."""
    fig = catalog.figure("sparse-1d", tuned=False)
    jobs = tuning_jobs("sparse-1d", Path("unused"), catalog.TUNING_SEEDS)
    assert len(jobs) == 6 * len(fig.entries) == 6 * len(catalog.tuned_entries(fig))
    assert tuning_budget("sparse-1d").startswith("a quarter of the figure's")
    earlier = {
        key: {"chosen": candidate, "candidates": [{"overrides": candidate}]}
        for key, _, candidate, _ in jobs
    }
    assert tuning_jobs("sparse-1d", Path("unused"), catalog.TUNING_SEEDS, 1, earlier) == []
    assert "sparse-1d" not in catalog.TUNING_SCORES  # success rate first, then the return


def test_tuned_overrides_are_an_entrys_own_or_shared_or_none(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """An entry runs its own tuned values; a NOT_TUNED one the named values of its source
    entry, or none at all."""
    chosen = {"a": {"chosen": {"sigma": 0.02, "lr": 1e-8}}, "b": {"chosen": {"lr": 5.0}}}
    monkeypatch.setitem(catalog.NOT_TUNED, "fig", {"b": ("a", ("sigma",)), "c": None})
    assert catalog.tuned_overrides("fig", "a", chosen) == {"sigma": 0.02, "lr": 1e-8}
    assert catalog.tuned_overrides("fig", "b", chosen) == {"sigma": 0.02}
    assert catalog.tuned_overrides("fig", "c", chosen) == {}
    assert catalog.tuned_overrides("other", "b", chosen) == {"lr": 5.0}


def test_a_figure_that_takes_anothers_tuning_is_not_tuned_itself(tmp_path: Path) -> None:
    with pytest.raises(HtspgError, match="htspg tune sparse-1d"):
        tune("pendulum-long", tmp_path)


def test_tune_command_passes_its_seeds_per_job(monkeypatch: pytest.MonkeyPatch) -> None:
    """`htspg tune hopper --seeds-per-job 1` (one tuning seed a job, for two workers) reaches
    the tuning; without the flag a job trains all five seeds of a candidate; `--entry`, given
    twice, names its entry once."""
    from htspg import cli
    from htspg.figures import tuning

    calls: list[tuple[object, object]] = []

    def fake_tune(name: str, out: Path, **kwargs: object) -> dict[str, object]:
        calls.append((kwargs["seeds_per_job"], kwargs["only"]))
        return {"entries": {}}

    monkeypatch.setattr(tuning, "tune", fake_tune)
    assert cli.main(["tune", "hopper", "--out", "unused", "--seeds-per-job", "1"]) == 0
    assert cli.main(["tune", "hopper", "--out", "unused"]) == 0
    key = "hopper/htspg-cauchy-constant-guidance"
    assert cli.main(["tune", "hopper", "--out", "unused", "--entry", key, "--entry", key]) == 0
    assert calls == [(1, ()), (None, ()), (None, (key,))]
