"""The across-task aggregates: min-max normalization, the stratified bootstrap, the IQM's
interval and performance profiles."""

from __future__ import annotations

import numpy as np
import pytest

from htspg.aggregate import (
    aggregate_interval,
    min_max_normalize,
    performance_profile,
    stratified_bootstrap,
)
from htspg.stats import iqm


def test_min_max_normalize_maps_each_tasks_low_to_0_and_high_to_1() -> None:
    scores = np.array([[0.0, 10.0], [1.0, 30.0]])
    out = min_max_normalize(scores, low=[0.0, 10.0], high=[1.0, 30.0])
    np.testing.assert_allclose(out, [[0.0, 0.0], [1.0, 1.0]])
    with pytest.raises(ValueError, match="high != low"):
        min_max_normalize(scores, low=[0.0, 5.0], high=[1.0, 5.0])


def test_the_bootstrap_resamples_runs_within_each_task_only() -> None:
    """Task A's runs all score 0 and task B's all 1: a stratified resample always holds ten of
    each, so the IQM over all runs is 0.5 in every resample; pooling the tasks would not be."""
    scores = np.column_stack([np.zeros(10), np.ones(10)])
    result = aggregate_interval(scores)
    assert result["mean"] == 0.5 and result["ci95"] == [0.5, 0.5]


def test_the_iqm_interval_holds_its_point_and_matches_scipys_iqm() -> None:
    rng = np.random.default_rng(1)
    scores = rng.uniform(size=(10, 3))
    result = aggregate_interval(scores, resamples=500)
    assert result["mean"] == pytest.approx(float(iqm(scores.reshape(-1))))
    low, high = result["ci95"]
    assert low < result["mean"] < high
    # one task: the stratified bootstrap is the ordinary one over its runs
    point, low1, high1 = stratified_bootstrap(scores[:, :1], lambda m: m.mean(), resamples=500)
    assert point == pytest.approx(scores[:, 0].mean()) and low1 < point < high1


def test_a_performance_profile_is_the_fraction_of_runs_above_each_threshold() -> None:
    scores = np.array([[0.0, 0.5], [1.0, 0.25]])
    profile = performance_profile(scores, taus=[-0.1, 0.2, 0.6, 1.0], resamples=200)
    assert profile["fraction"] == [1.0, 0.75, 0.25, 0.0]
    assert all(
        lo <= f <= hi
        for lo, f, hi in zip(profile["low"], profile["fraction"], profile["high"], strict=True)
    )
    with pytest.raises(ValueError, match="runs, tasks"):
        performance_profile(np.zeros(3), taus=[0.5])
