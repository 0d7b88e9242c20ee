"""Figure definitions: pendulum-long's budget and tuned values, the backend override, the
tuning machinery the figures share (one or more stages, entries that take another's tuned
values), a figure registered at run time, and the protocol that each figure declares."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from htspg.errors import HtspgError
from htspg.figures import catalog
from htspg.figures.catalog import one_d
from htspg.figures.figure import TUNING_SEEDS, Entry, Figure, StepBudget, Tuning
from htspg.figures.options import with_backend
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
            if k not in StepBudget().task_values("pendulum", "full")
        }
        assert {k: entry.overrides[k] for k in tuned} == tuned
        assert entry.overrides["max_env_steps"] == 10 * short.overrides["max_env_steps"] == 10**7
        assert entry.overrides["eval_every_steps"] == 10**7 // 40
    quick = catalog.figure("pendulum-long", quick=True)
    assert {e.overrides["max_env_steps"] for e in quick.entries} == {250_000}
    assert "a fortieth" in quick.description
    assert "pendulum-long" not in catalog.reproduce_all()  # not part of `reproduce all`
    assert catalog.reproduce_all() == ["parametrization", "sparse-1d"]


def test_with_backend_sets_every_entry() -> None:
    fig = with_backend(catalog.figure("sparse-1d", quick=True), "numpy")
    assert {e.overrides["backend"] for e in fig.entries} == {"numpy"}


def test_one_stage_figures_keep_their_six_candidates_and_budget() -> None:
    """The staged search is `hopper`'s alone: `sparse-1d` still tunes every entry with six
    candidates at a quarter of its budget, in one stage, ranked by success first."""
    fig = catalog.figure("sparse-1d", tuned=False)
    assert fig.tuning is not None
    jobs = tuning_jobs("sparse-1d", Path("unused"), TUNING_SEEDS)
    assert len(jobs) == 6 * len(fig.entries) == 6 * len(fig.tuning.tuned(fig.entries))
    assert tuning_budget("sparse-1d").startswith("a quarter of the figure's")
    earlier = {
        key: {"chosen": candidate, "candidates": [{"overrides": candidate}]}
        for key, _, candidate, _ in jobs
    }
    assert tuning_jobs("sparse-1d", Path("unused"), TUNING_SEEDS, 1, earlier) == []
    assert fig.tuning.score == ("final_success_rate", "final_mean_return")


def test_tuned_values_are_an_entrys_own_or_borrowed_or_none() -> None:
    """An entry runs its own tuned values; a ``not_tuned`` one the named values of its source
    entry, or none at all."""
    chosen = {"a": {"chosen": {"sigma": 0.02, "lr": 1e-8}}, "b": {"chosen": {"lr": 5.0}}}
    tuning = Tuning(not_tuned={"b": ("a", ("sigma",)), "c": None})
    assert tuning.values_for("a", chosen) == {"sigma": 0.02, "lr": 1e-8}
    assert tuning.values_for("b", chosen) == {"sigma": 0.02}
    assert tuning.values_for("c", chosen) == {}
    assert Tuning().values_for("b", chosen) == {"lr": 5.0}


def test_a_figure_that_takes_anothers_tuning_is_not_tuned_itself(tmp_path: Path) -> None:
    with pytest.raises(HtspgError, match="htspg tune sparse-1d"):
        tune("pendulum-long", tmp_path)


def test_a_figure_without_a_tuning_is_refused_by_tune(tmp_path: Path) -> None:
    """``headline`` runs the defaults: tuning it names the figures that are tuned."""
    with pytest.raises(HtspgError, match="headline is not tuned .* parametrization, sparse-1d"):
        tune("headline", tmp_path)
    assert catalog.tunable() == [
        "parametrization", "sparse-1d", "hopper", "hopper-heavy-tailed", "beyond-paper"
    ]  # fmt: skip


def _names_a_figure(node: ast.AST, names: set[str]) -> bool:
    """``name == "hopper"``, ``fig.name in ("a", "b")``, or a table keyed by figure names."""
    if isinstance(node, ast.Compare):
        sides = [node.left, *node.comparators]
        strings = {
            c.value
            for side in sides
            for c in ast.walk(side)
            if isinstance(c, ast.Constant) and isinstance(c.value, str)
        }
        asks = any(
            (isinstance(s, ast.Name) and "name" in s.id)
            or (isinstance(s, ast.Attribute) and s.attr == "name")
            for s in sides
        )
        return asks and bool(strings & names)
    if isinstance(node, ast.Dict):
        keys = {k.value for k in node.keys if isinstance(k, ast.Constant)}
        return len(keys & names) > 1
    return False


def test_nothing_branches_on_a_figure_name() -> None:
    """A figure's protocol is its own fields: no module of src/ compares a name with a
    figure's, nor keeps a table keyed by figure names."""
    names = set(catalog.figures())
    src = Path(catalog.__file__).parents[2]
    found = [
        (path.relative_to(src).as_posix(), node.lineno)
        for path in sorted(src.rglob("*.py"))
        for node in ast.walk(ast.parse(path.read_text()))
        if _names_a_figure(node, names)
    ]
    assert found == []


def test_the_figure_name_check_finds_the_old_branches() -> None:
    """The check itself, on the kinds of code it forbids."""
    names = {"hopper", "beyond-paper"}
    forbidden = ['name == "hopper"', 'fig.name in ("hopper", "x")']
    forbidden.append('{"hopper": 1, "beyond-paper": 2}')
    for code in forbidden:
        assert any(_names_a_figure(n, names) for n in ast.walk(ast.parse(code))), code
    assert not any(_names_a_figure(n, names) for n in ast.walk(ast.parse('task.suite == "hopper"')))


def test_a_registered_figure_runs_like_a_built_in_one() -> None:
    """``register_figure`` adds a figure with its own budget and tuning; a taken name is an
    error."""
    mine = Figure(
        "mine", "Mario at a tenth", (Entry("mario", "rpg", "gaussian"),),
        budget=StepBudget(factor=0.1), in_all=False,
    )  # fmt: skip
    catalog.register_figure(mine)
    try:
        fig = catalog.figure("mine", quick=True)
        assert fig.entries[0].overrides["max_env_steps"] == 25_000  # a quarter of a tenth
        assert fig.description == "Mario at a tenth (quick: a quarter of the step budget)"
        assert "mine" in catalog.tunable()
        with pytest.raises(HtspgError, match="exists already"):
            catalog.register_figure(mine)
    finally:
        del catalog.REGISTERED["mine"]
    assert "mine" not in catalog.figures()


def test_the_quick_versions_are_declared_by_the_figures() -> None:
    """What --quick runs, and how many seeds, come from each figure's own fields."""
    from htspg.figures.catalog import describe

    words = describe.quick_help()
    assert words.startswith("a tenth of the step budget (")  # the Hopper figures and PPO's
    assert "parametrization and sparse-1d: a quarter;" in words
    assert "hopper-snapshots: 40 iterations, not 400" in words
    assert "pendulum-long: a fortieth" in words
    assert describe.quick_seeds_help() == (
        "default 10; with --quick, hopper, hopper-snapshots and hopper-long: 2; beyond-paper: 3"
    )
    assert one_d.sparse_entries("mario")[0] == Entry("mario", "htspg", "cauchy")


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
