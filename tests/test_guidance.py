"""The guidance shared by LOGO and HT-SPG (docs/design.md §4): LOGO's δ schedule."""

from __future__ import annotations

import numpy as np
import pytest

from htspg.algorithms import LOGO
from htspg.guidance import delta_schedule, initial_history


def test_history_starts_as_logos_deque() -> None:
    """``deque([0], maxlen=10)``: a zero, then empty slots."""
    history = initial_history(10)
    assert history[0] == 0.0 and np.isnan(history[1:]).all()


def test_no_decay_during_warmup() -> None:
    """Up to iteration K_δ = 50, δ stays δ0 however the returns improve."""
    delta, history = 0.01, initial_history(10)
    for k in range(51):
        delta, history = delta_schedule(delta, history, k, float(k + 1))
        assert delta == 0.01


def test_decay_when_the_return_beats_the_recent_mean() -> None:
    """After warm-up, δ ← 0.95 δ when this return exceeds the mean of the last ten, else it
    stays."""
    history = np.arange(10, dtype=np.float64)  # mean 4.5
    delta, after = delta_schedule(0.01, history, 51, 5.0)
    assert delta == pytest.approx(0.0095)
    np.testing.assert_array_equal(after, [*range(1, 10), 5.0])  # oldest out, newest in
    delta, _ = delta_schedule(0.01, history, 51, 4.5)
    assert delta == 0.01
    delta, _ = delta_schedule(0.01, history, 51, 4.0)
    assert delta == 0.01


def test_history_mean_ignores_empty_slots_but_counts_the_initial_zero() -> None:
    """With history [0, 2, NaN…] the mean is 1: a return of 1.5 decays δ."""
    history = initial_history(10)
    history[1] = 2.0
    delta, after = delta_schedule(0.01, history, 60, 1.5)
    assert delta == pytest.approx(0.0095)
    np.testing.assert_array_equal(after[:3], [0.0, 2.0, 1.5])


def test_decay_stops_at_the_floor() -> None:
    """δ never falls below 5e-7; LOGO's guidance step stops once δ ≤ 6e-7."""
    delta, history = 6e-7, np.zeros(10)
    for k in range(51, 60):
        delta, history = delta_schedule(delta, history, k, 1e9)
    assert delta == 5e-7
    assert LOGO().delta_off == 6e-7 and delta <= LOGO().delta_off
