"""Behaviour-cloning fits shared by the runs of one output folder."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from htspg.imitation import CloneFit, FitQuality, clone, unseen_quality
from htspg.runs import bc_cache
from htspg.runs.bc_cache import CACHE_FOLDER, cached_fit, fit_key
from htspg.runs.config import TrainConfig, make_config
from htspg.runs.files import read_progress
from htspg.runs.native import build
from htspg.runs.train import train

SMALL = dict(
    iterations=1, batch_size=1, hidden=(8,), eval_every=1, eval_episodes=1,
    final_eval_episodes=1, bc_warm_start=True, bc_steps=30, bc_holdout=0.2, bc_patience=5,
)  # fmt: skip


def _fit(theta: np.ndarray, holdout: bool = True) -> CloneFit:
    quality = FitQuality(episodes=[0, 1], steps=7, log_likelihood=-1.25, mse=0.1 + 0.2)
    return CloneFit(theta, 12, 9, quality, quality if holdout else None)


def test_the_key_follows_what_the_fit_depends_on_and_nothing_else() -> None:
    """Same inputs, same key; σ, the family, the BC settings, θ0 or the data change it; the
    run's tag, learning rate, algorithm and seeds (after the warm start) do not."""
    config = make_config("hopper", "htspg", "cauchy", **SMALL)
    comp = build(config)
    assert comp.demonstrations is not None
    demos = comp.demonstrations
    theta0 = comp.policy.initial_params(np.random.default_rng(0))
    key = fit_key(config, theta0, demos)
    assert key == fit_key(config, theta0.copy(), demos)

    def variant(algo: str = "htspg", **changes: object) -> TrainConfig:
        return make_config("hopper", algo, "cauchy", **{**SMALL, **changes})

    for same in (variant(tag="other", lr=3e-3, seeds=(4, 5)), variant("rpg")):
        assert fit_key(same, theta0, demos) == key
    gaussian = make_config("hopper", "htspg", "gaussian", **SMALL)
    assert fit_key(gaussian, theta0, demos) != key
    for changed in (
        {"sigma": 0.05}, {"learn_sigma": True}, {"bc_steps": 31},
        {"bc_holdout": 0.4}, {"bc_patience": 6}, {"obs_norm": True}, {"hidden": (9,)},
    ):  # fmt: skip
        assert fit_key(variant(**changed), theta0, demos) != key, changed
    assert fit_key(config, theta0 + 1e-12, demos) != key
    shifted = type(demos)(**{**vars(demos), "obs": demos.obs + 1e-9})
    assert fit_key(config, theta0, shifted) != key


def test_a_stored_fit_is_loaded_bit_for_bit_instead_of_fitted(tmp_path: Path) -> None:
    """The first call fits and stores; the second returns the same parameters and record
    without fitting, with or without a held-out set."""
    for holdout in (True, False):
        theta = np.random.default_rng(1).standard_normal(17) / 3
        first = cached_fit(tmp_path, f"k{holdout}", lambda: _fit(theta, holdout))  # noqa: B023

        def never() -> CloneFit:
            raise AssertionError("fitted again")

        again = cached_fit(tmp_path, f"k{holdout}", never)
        assert again.theta.dtype == np.float64 and np.array_equal(again.theta, first.theta)
        assert again.record(a=1) == first.record(a=1)


@pytest.mark.parametrize("damage", [b"", b"not a zip", None])
def test_a_damaged_or_foreign_fit_is_fitted_again_and_replaced(
    tmp_path: Path, damage: bytes | None, capsys: pytest.CaptureFixture[str]
) -> None:
    """An empty, garbled or other key's file gives one note naming it and a fresh fit,
    which replaces it."""
    theta = np.arange(5.0)
    path = tmp_path / "key.npz"
    if damage is None:  # a valid file that holds another key's fit
        cached_fit(tmp_path, "other", lambda: _fit(theta * 2))
        (tmp_path / "other.npz").rename(path)
    else:
        path.write_bytes(damage)
    fit = cached_fit(tmp_path, "key", lambda: _fit(theta))
    assert np.array_equal(fit.theta, theta)
    assert f"the stored fit {path} cannot be read; fitting again" in capsys.readouterr().err
    assert np.array_equal(cached_fit(tmp_path, "key", lambda: _fit(-theta)).theta, theta)


def test_runs_sharing_a_warm_start_fit_it_once_with_the_same_numbers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two runs of one output folder that differ after the warm start (their tag and step
    size) fit it once; each has the bc.json and iteration 0 of a run with no cache, and a
    run with another σ gets a fit of its own."""
    fits: list[float] = []
    real = bc_cache.cached_fit

    def counting(folder: Path, key: str, fit):  # type: ignore[no-untyped-def]
        def counted() -> CloneFit:
            fits.append(1.0)
            return fit()

        return real(folder, key, counted)

    monkeypatch.setattr("htspg.runs.native.cached_fit", counting)
    shared = tmp_path / "shared"
    for tag, lr in (("a", 1e-4), ("b", 3e-4)):
        train(
            make_config("hopper", "htspg", "cauchy", tag=tag, lr=lr, **SMALL),
            shared,
            progress=False,
        )
    assert len(fits) == 1 and len(list((shared / "hopper" / CACHE_FOLDER).glob("*.npz"))) == 1
    alone = tmp_path / "alone"
    train(
        make_config("hopper", "htspg", "cauchy", tag="b", lr=3e-4, **SMALL), alone, progress=False
    )
    name = Path("hopper") / "htspg-cauchy-b" / "seed_0"
    assert (shared / name / "bc.json").read_text() == (alone / name / "bc.json").read_text()
    rows = [read_progress(out / name / "progress.csv")[0] for out in (shared, alone)]
    assert rows[0]["theta_norm"] == rows[1]["theta_norm"]
    assert rows[0]["eval_mean_return"] == rows[1]["eval_mean_return"]
    train(
        make_config("hopper", "htspg", "cauchy", tag="c", sigma=0.05, **SMALL),
        shared,
        progress=False,
    )
    assert len(fits) == 3  # the run alone, then σ = 0.05


def test_the_cached_fit_is_the_fit(tmp_path: Path) -> None:
    """What a run stores is :func:`clone`'s result for its θ0, with the score of its rule on
    an unseen episode (:func:`unseen_quality`): nothing else is cached."""
    config = make_config("hopper", "htspg", "cauchy", **SMALL)
    train(config, tmp_path, progress=False)
    stored = next((tmp_path / "hopper" / CACHE_FOLDER).glob("*.npz"))
    comp = build(config)
    assert comp.demonstrations is not None
    seed = np.random.SeedSequence(0).spawn(6)[0]
    theta0 = comp.policy.initial_params(np.random.Generator(np.random.PCG64(seed)))
    args = (comp.policy, theta0, comp.demonstrations, 30, 0.2, 5)
    fit = clone(*args).with_unseen(unseen_quality(*args))
    loaded = cached_fit(stored.parent, stored.stem, lambda: pytest.fail("not stored"))
    assert np.array_equal(loaded.theta, fit.theta) and loaded.record() == fit.record()


def test_figures_of_one_output_folder_share_their_fits(tmp_path: Path) -> None:
    """`share_fits` turns two figures' caches into links to one folder of the output root:
    the fits each had are kept (one file per key), a fit stored through one figure's link is
    found through the other's, and sharing again changes nothing."""
    theta = np.random.default_rng(2).standard_normal(9)
    shared = tmp_path / CACHE_FOLDER
    figures = [tmp_path / name / "runs" for name in ("hopper-snapshots", "hopper")]
    for i, runs in enumerate(figures):  # each figure's own cache, as before sharing
        cached_fit(runs / "hopper" / CACHE_FOLDER, "both", lambda: _fit(theta))
        cached_fit(runs / "hopper" / CACHE_FOLDER, f"only{i}", lambda: _fit(theta))
    (figures[0] / "hopper" / CACHE_FOLDER / ".only0.npz.x7.tmp").write_bytes(b"half")

    def never() -> CloneFit:
        raise AssertionError("fitted again")

    for _ in range(2):
        for runs in figures:
            bc_cache.share_fits(runs, shared, ["hopper"])
            link = runs / "hopper" / CACHE_FOLDER
            assert link.is_symlink() and link.resolve() == (shared / "hopper").resolve()
        assert sorted(p.name for p in (shared / "hopper").iterdir()) == [
            "both.npz", "only0.npz", "only1.npz",
        ]  # fmt: skip
    cached_fit(figures[0] / "hopper" / CACHE_FOLDER, "new", lambda: _fit(theta))
    loaded = cached_fit(figures[1] / "hopper" / CACHE_FOLDER, "new", never)
    assert np.array_equal(loaded.theta, theta)


def test_reproduce_shares_the_fits_of_a_figure_with_demonstrations(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`htspg reproduce hopper --out OUT` links OUT/hopper/runs/hopper/.bc-fits to
    OUT/.bc-fits/hopper before it trains; a figure without a warm start gets no link."""
    from htspg import cli
    from htspg.figures import reproduce

    ran: list[Path] = []

    def run_figure(fig: reproduce.Figure, out: Path, **kwargs: object) -> None:
        ran.append(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / f"{fig.name}.md").write_text("")

    monkeypatch.setattr(reproduce, "run_figure", run_figure)
    for name in ("hopper", "sparse-1d"):
        assert cli.main(["reproduce", name, "--quick", "--out", str(tmp_path)]) == 0
    assert ran == [tmp_path / "hopper", tmp_path / "sparse-1d"]
    link = tmp_path / "hopper" / "runs" / "hopper" / CACHE_FOLDER
    assert link.is_symlink() and link.resolve() == (tmp_path / CACHE_FOLDER / "hopper").resolve()
    assert not (tmp_path / "sparse-1d" / "runs").exists()
