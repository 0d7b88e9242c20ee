"""A figure's comparisons: per configuration both evaluation modes, the seeds that ever
succeed (Wilson), steps to the threshold, wall time; per pair the probability of improvement,
its rank test and Holm's correction."""

from __future__ import annotations

import numpy as np
import pytest

from htspg.figures.comparisons import (
    MEASURES,
    Compared,
    comparison_tables,
    entry_row,
    ever_succeeded,
    pair_row,
)
from htspg.figures.curves import SeedCurves
from htspg.stats import holm, probability_of_improvement, proportion_ci


def _curves(label: str, finals: list[float], det: bool = True, peak: float = 0.0) -> SeedCurves:
    """Seeds whose evaluations ramp to ``peak`` at the middle and end at ``finals``."""
    steps = np.array([0.0, 50.0, 100.0])
    raw = [(steps, np.array([0.0, peak, f])) for f in finals]
    values = np.stack([y for _, y in raw])
    summaries = [
        {"final_success_rate": f, "final_mean_return": 100 * f, "wall_s": 2.0 + i,
         **({"final_det_success_rate": f / 2, "final_det_mean_return": 50 * f} if det else {})}
        for i, f in enumerate(finals)
    ]  # fmt: skip
    det_values = values / 2 if det else None
    return SeedCurves(label, steps, values, values, summaries, raw, det_values, det_values)


def test_ever_succeeded_looks_at_every_evaluation_of_either_mode() -> None:
    """A seed counts when any periodic or final evaluation, stochastic or deterministic, is
    above zero."""
    curves = _curves("x", [0.0, 0.0, 1.0], peak=0.0)
    assert ever_succeeded(curves).tolist() == [False, False, True]
    peaked = _curves("x", [0.0, 0.0], peak=0.5)
    assert ever_succeeded(peaked).tolist() == [True, True]


def test_entry_row_and_pair_row_use_wilson_and_mann_whitney() -> None:
    heavy = Compared("mcc/sb3-ppo-cauchy", "MCC", _curves("Cauchy", [1.0, 1.0, 0.0, 1.0]))
    gauss = Compared("mcc/sb3-ppo-gaussian", "MCC", _curves("Gaussian", [0.0, 0.0, 0.0, 0.5]))
    row = entry_row(heavy, 0.9)
    assert row["seeds_ever_succeeding"] == {
        "seeds": 3, "of": 4, "ci95": list(proportion_ci(3, 4))
    }  # fmt: skip
    assert row["median_steps_to_threshold"] == 100.0
    assert row["wall_s_per_run"] == {"mean": 3.5, "max": 5.0}
    assert row["final_det_success_rate"]["mean"] == pytest.approx(0.375)
    pair = pair_row(heavy, gauss)
    expected = probability_of_improvement([1.0, 1.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.5])
    assert pair["final_success_rate"] == expected
    assert (pair["key"], pair["versus"]) == (heavy.key, gauss.key)


def test_tables_list_every_configuration_and_the_pairs_present() -> None:
    """One row per configuration with a finished seed; a pair naming a missing one is left
    out; a configuration without deterministic results shows "–"."""
    compared = [
        Compared("a/x", "A", _curves("X", [1.0, 0.0])),
        Compared("a/y", "A", _curves("Y", [0.0, 0.0], det=False)),
    ]
    text, numbers = comparison_tables(compared, [("a/x", "a/y"), ("a/x", "a/missing")], 0.9)
    assert len(numbers["entries"]) == 2 and len(numbers["pairs"]) == 1
    assert "| A | Y | 2 | 0.00 [0.00, 0.00] | – |" in text
    assert "never" in text and "| A | X | Y |" in text
    assert numbers["pairs"][0]["final_det_success_rate"] is None


def test_pairs_are_holm_corrected_over_the_figures_family() -> None:
    """Every pair × measure is one member of the family: each carries its rank test's p,
    Holm's p over all of them and the verdict, and the table prints them."""
    compared = [
        Compared("a/x", "A", _curves("X", [1.0] * 6)),
        Compared("a/y", "A", _curves("Y", [0.0] * 6)),
        Compared("a/z", "A", _curves("Z", [1.0, 0.0] * 3)),
    ]
    text, numbers = comparison_tables(compared, [("a/x", "a/y"), ("a/z", "a/y")], 0.9)
    cells = [p[k] for p in numbers["pairs"] for k, _ in MEASURES if p[k] is not None]
    assert {c["family"] for c in cells} == {len(cells)}
    assert [c["p_holm"] for c in cells] == pytest.approx(list(holm([c["p"] for c in cells])))
    assert numbers["pairs"][0]["final_success_rate"]["verdict"] == "X better"
    assert numbers["pairs"][1]["final_success_rate"]["verdict"] == "not established"
    assert f"family of {len(cells)} comparisons" in text and "Holm" in text
