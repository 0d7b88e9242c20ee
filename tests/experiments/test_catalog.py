"""Figure definitions: pendulum-long's budget and tuned values, the backend override."""

from __future__ import annotations

from htspg.experiments import catalog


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
