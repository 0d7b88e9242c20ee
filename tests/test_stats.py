"""Statistics over seeds: bootstrap intervals of any aggregate and their coverage, Wilson and
cluster intervals, the rank test and Holm's correction, the per-seed summaries of evaluation
curves."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.stats

from htspg.stats import (
    MEAN_INTERVAL_COVERAGE,
    bootstrap_ci,
    cluster_interval,
    holm,
    holm_family,
    holm_verdict,
    interval_coverage,
    interval_estimate,
    iqm,
    late_fluctuation,
    mean_interval,
    probability_of_improvement,
    proportion_ci,
    rank_test,
    seed_fraction,
    steps_to_threshold,
)


def _values(seeds: int = 7, points: int = 5) -> np.ndarray:
    return np.random.default_rng(3).standard_cauchy((seeds, points))


def test_iqm_is_the_mean_of_the_middle_half() -> None:
    assert iqm(np.array([0.0, 1.0, 2.0, 3.0, 100.0, -100.0, 1.5, 2.5])) == pytest.approx(1.75)
    assert iqm(_values(), axis=0).shape == (5,)


@pytest.mark.parametrize("aggregate", [np.mean, iqm, np.median])
def test_interval_estimate_is_scipys_percentile_bootstrap_over_seeds(aggregate) -> None:
    """Any aggregate: its value over axis 0, and scipy's percentile bootstrap at seed 0 with
    2000 resamples, to the bit."""
    values = _values()
    point, lo, hi = interval_estimate(values, aggregate)
    res = scipy.stats.bootstrap(
        (values,),
        lambda x, axis: aggregate(x, axis=axis),
        axis=0,
        vectorized=True,
        confidence_level=0.95,
        n_resamples=2000,
        method="percentile",
        random_state=np.random.default_rng(0),
    )
    np.testing.assert_array_equal(point, aggregate(values, axis=0))
    np.testing.assert_array_equal(lo, res.confidence_interval.low)
    np.testing.assert_array_equal(hi, res.confidence_interval.high)
    assert np.all(lo <= hi)
    other = interval_estimate(values, aggregate, seed=1, resamples=500, confidence=0.5)
    assert not np.array_equal(other[1], lo)


def test_bootstrap_ci_names_the_mean_and_the_iqm() -> None:
    values = _values()
    for name, fn in (("mean", np.mean), ("iqm", iqm)):
        got, want = bootstrap_ci(values, name), interval_estimate(values, fn)
        for a, b in zip(got, want, strict=True):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="median"):
        bootstrap_ci(values, "median")


def test_the_interval_collapses_for_one_seed_or_identical_seeds() -> None:
    for values in (np.array([[0.3, 0.7]]), np.tile([0.3, 0.7], (4, 1))):
        point, lo, hi = bootstrap_ci(values)
        np.testing.assert_array_equal(point, [0.3, 0.7])
        np.testing.assert_array_equal(lo, point)
        np.testing.assert_array_equal(hi, point)
        assert lo is not point and hi is not point  # copies, safe to change


def test_mean_interval_is_json() -> None:
    out = mean_interval([1.0, 2.0, 3.0, 10.0])
    point, lo, hi = bootstrap_ci(np.array([1.0, 2.0, 3.0, 10.0]))
    assert out == {"mean": 4.0, "ci95": [float(lo), float(hi)]}
    assert all(type(x) is float for x in (out["mean"], *out["ci95"]))
    assert mean_interval([2.0]) == {"mean": 2.0, "ci95": [2.0, 2.0]}


def test_proportion_and_seed_fraction_use_wilson_intervals() -> None:
    lo, hi = proportion_ci(0, 10)
    assert lo == 0.0 and 0.2 < hi < 0.35
    lo, hi = proportion_ci(10, 10)
    assert hi == pytest.approx(1.0) and 0.65 < lo < 0.8
    frac = seed_fraction([0.2, 0.5, 0.9, 0.49])
    assert frac == {"fraction": 0.5, "seeds": 2, "of": 4, "ci95": list(proportion_ci(2, 4))}
    assert type(frac["seeds"]) is int and type(frac["fraction"]) is float
    assert seed_fraction([0.2, 0.5, 0.9], at_least=0.9)["seeds"] == 1


def test_cluster_interval_resamples_whole_groups() -> None:
    """The point is the mean over all values (groups weigh by their size); groups with the
    same mean give no spread however their values spread within them."""
    groups = [np.array([1.0, 3.0]), np.array([2.0, 2.0, 2.0, 2.0]), np.array([0.0, 4.0])]
    assert cluster_interval(groups) == {"mean": 2.0, "ci95": [2.0, 2.0]}
    uneven = [np.array([0.0]), np.array([10.0, 10.0, 10.0])]
    out = cluster_interval(uneven)
    assert out["mean"] == 7.5 and out["ci95"][0] == 0.0 and out["ci95"][1] == 10.0
    spread = list(np.random.default_rng(1).normal(size=(6, 3)))
    out = cluster_interval(spread)
    assert out == cluster_interval(spread)  # seeded: the same every time
    assert out["ci95"][0] < out["mean"] < out["ci95"][1]
    assert out != cluster_interval(spread, seed=1)
    assert cluster_interval(spread, resamples=10) != out


def test_steps_to_threshold_and_late_fluctuation_of_raw_runs() -> None:
    x = np.array([0.0, 10.0, 20.0, 30.0])
    runs = [(x, np.array([0.0, 0.5, 0.95, 0.9])), (x, np.array([0.0, 0.1, 0.2, 0.3]))]
    reach = steps_to_threshold(runs, 0.9)
    assert reach[0] == 20.0 and np.isnan(reach[1])
    assert steps_to_threshold([(x.tolist(), [1.0, 1.0, 1.0, 1.0])], 0.9).tolist() == [0.0]
    late = late_fluctuation(runs)
    np.testing.assert_allclose(late, [np.std([0.95, 0.9]), np.std([0.2, 0.3])])
    assert late_fluctuation(runs, fraction=0.25).tolist() == [0.0, 0.0]


def test_stats_and_plots_sit_below_the_runs() -> None:
    """htspg.stats loads neither plotting nor the runs; htspg.figures.plots not the runs."""
    code = (
        "import sys, htspg.stats; a = set(sys.modules)\n"
        "import htspg.figures.plots; b = set(sys.modules)\n"
        "print(any(m.startswith(('htspg.runs', 'htspg.engine', 'matplotlib', 'torch'))"
        " for m in a))\n"
        "print(any(m.startswith(('htspg.runs', 'htspg.engine')) for m in b))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_probability_of_improvement_counts_pairs_with_ties_as_halves() -> None:
    """U / (n·m) is the share of pairs (x, y) with x > y, a tie counting ½ (brute force); the
    bootstrap interval holds it; identical samples give 0.5 with a collapsed interval."""
    rng = np.random.default_rng(0)
    x, y = rng.integers(0, 4, 10).astype(float), rng.integers(0, 3, 8).astype(float)
    pairs = [(a > b) + 0.5 * (a == b) for a in x for b in y]
    result = probability_of_improvement(x, y)
    assert result["probability"] == pytest.approx(np.mean(pairs))
    lo, hi = result["ci95"]
    assert 0.0 <= lo <= result["probability"] <= hi <= 1.0 and lo < hi
    assert (result["n"], result["m"]) == (10, 8)
    same = probability_of_improvement([0.0] * 10, [0.0] * 10)
    assert same["probability"] == 0.5 and same["ci95"] == [0.5, 0.5]
    assert probability_of_improvement([1.0] * 10, [0.0] * 10)["ci95"] == [1.0, 1.0]
    with pytest.raises(ValueError, match="at least one value"):
        probability_of_improvement([], [1.0])


#: the seeds' values of the coverage simulations: a draw and the population mean
POPULATIONS = {
    "normal": (lambda rng, shape: rng.normal(size=shape), 0.0),
    "exponential": (lambda rng, shape: rng.exponential(size=shape), 1.0),
}


@pytest.mark.parametrize("population", sorted(MEAN_INTERVAL_COVERAGE))
def test_the_mean_interval_covers_what_the_pages_say(population: str) -> None:
    """1000 samples of 10 seeds: the share whose "95%" interval holds the true mean is the
    stated coverage (within 3 binomial standard errors, 0.03), well short of 95%."""
    draw, truth = POPULATIONS[population]
    measured = interval_coverage(draw, truth, seeds=10, simulations=1000, seed=1)
    assert measured == pytest.approx(MEAN_INTERVAL_COVERAGE[population], abs=0.03)
    assert measured < 0.93


def test_bca_would_not_cover_much_more() -> None:
    """scipy's BCa interval of the same 1000 normal samples of 10 covers about as often as
    the percentile one (why the pages label the percentile intervals instead of switching)."""
    draw, truth = POPULATIONS["normal"]
    values = draw(np.random.default_rng(1), (10, 1000))
    res = scipy.stats.bootstrap(
        (values,), np.mean, axis=0, method="BCa", n_resamples=2000,
        random_state=np.random.default_rng(1),
    )  # fmt: skip
    low, high = res.confidence_interval
    bca = float(np.mean((low <= truth) & (truth <= high)))
    assert bca == pytest.approx(MEAN_INTERVAL_COVERAGE["normal"], abs=0.03)


def test_rank_test_is_scipys_two_sided_mann_whitney() -> None:
    x, y = [0.0, 0.1, 0.3, 0.9, 1.0], [0.2, 0.4, 0.5, 0.6, 0.8, 0.7]
    want = scipy.stats.mannwhitneyu(x, y, alternative="two-sided").pvalue
    assert rank_test(x, y) == pytest.approx(want)
    assert rank_test([1.0] * 10, [1.0] * 10) == 1.0
    assert rank_test([1.0] * 10, [0.0] * 10) < 1e-3  # separated, all tied within: asymptotic
    assert probability_of_improvement(x, y)["p"] == rank_test(x, y)


def test_holm_steps_down_and_stays_monotone() -> None:
    """Holm 1979 by hand: sorted p (0.01, 0.02, 0.03, 0.5) times (4, 3, 2, 1) is (0.04, 0.06,
    0.06, 0.5) after the running maximum; the order of the input is kept."""
    adjusted = holm([0.5, 0.03, 0.01, 0.02])
    assert adjusted == pytest.approx([0.5, 0.06, 0.04, 0.06])
    assert holm([0.4, 0.9]) == pytest.approx([0.8, 0.9])
    assert holm([0.7, 0.8, 0.9]).max() == 1.0  # capped


def test_holm_controls_the_family_wise_error_under_the_null() -> None:
    """20 true nulls (uniform p) per family, 2000 families: Holm rejects anything in at most
    about 5% of them; unadjusted, most families have a false rejection."""
    p = np.random.default_rng(0).uniform(size=(2000, 20))
    any_holm = np.mean([np.any(holm(row) < 0.05) for row in p])
    assert any_holm <= 0.05 + 3 * np.sqrt(0.05 * 0.95 / 2000)
    assert np.mean(np.any(p < 0.05, axis=1)) > 0.6


def test_holm_family_gives_each_comparison_its_corrected_verdict() -> None:
    strong = probability_of_improvement([1.0] * 10, [0.0] * 10)
    weak = probability_of_improvement([1, 1, 1, 0, 0, 1, 1, 0, 1, 1], [0.0] * 5 + [1.0] * 5)
    worse = probability_of_improvement([0.0] * 10, [1.0] * 10)
    family = holm_family([strong, weak, worse])
    assert [c["verdict"] for c in family] == ["X better", "not established", "Y better"]
    assert all(c["family"] == 3 for c in family)
    # the weak one has the largest p: Holm's multiplier for it is 1, for the smallest 3
    assert family[1]["p_holm"] == pytest.approx(weak["p"])
    assert family[0]["p_holm"] == pytest.approx(3 * strong["p"])
    assert holm_verdict(0.5, 0.0) == "not established"
    assert holm_family([]) == []
