"""Evaluation in two modes: the stochastic policy and the deterministic one (its location),
each on its own random stream."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from htspg.envs import make_task
from htspg.runs.config import make_config, make_policy
from htspg.runs.evaluation import (
    MODES,
    evaluate,
    evaluate_deterministic,
    evaluate_modes,
)
from htspg.runs.folder import MODE_STREAMS, STREAMS, TrainOptions, progress_columns
from htspg.runs.native import train


def _policy(sigma: float):  # noqa: ANN202
    config = make_config("mcc", "rpg", "cauchy", sigma=sigma)
    task = make_task("mcc")
    return task, make_policy(config, task)


def test_the_deterministic_mode_plays_the_location_whatever_the_scale() -> None:
    """Noise all zeros: the result depends on μ alone, not on σ; with σ → 0 the stochastic
    policy plays the same episodes (the same initial states are drawn first)."""
    task, wide = _policy(0.5)
    _, narrow = _policy(1e-12)
    theta = wide.initial_params(np.random.default_rng(0))[None] + 0.3
    runs = [
        evaluate_deterministic(task, p, theta, [np.random.default_rng(1)], 7)
        for p in (wide, narrow)
    ]
    assert runs[0].mean_return == runs[1].mean_return
    assert runs[0].success_rate == runs[1].success_rate
    stochastic = evaluate(task, narrow, theta, [np.random.default_rng(1)], 7)
    np.testing.assert_allclose(stochastic.mean_return, runs[0].mean_return)
    noisy = evaluate(task, wide, theta, [np.random.default_rng(1)], 7)
    assert noisy.mean_return != runs[0].mean_return  # the noise costs 0.1 a² a step


def test_evaluate_modes_gives_each_mode_its_own_stream() -> None:
    """Mode m draws from rngs[m] only: the stochastic result is what evaluate gives alone."""
    task, policy = _policy(0.5)
    theta = policy.initial_params(np.random.default_rng(0))[None]
    both = evaluate_modes(
        task,
        policy,
        theta,
        {"": [np.random.default_rng(2)], "det_": [np.random.default_rng(3)]},
        5,
    )
    assert set(both) == set(MODES) == set(MODE_STREAMS)
    alone = evaluate(task, policy, theta, [np.random.default_rng(2)], 5)
    assert both[""].mean_return == alone.mean_return
    det = evaluate_deterministic(task, policy, theta, [np.random.default_rng(3)], 5)
    assert both["det_"].mean_return == det.mean_return


def test_a_runs_stochastic_columns_are_those_of_its_eval_stream_alone(tmp_path: Path) -> None:
    """Row 0 of a native run: its eval_* cells are the evaluation of θ0 on the seed's ``eval``
    stream as if nothing else were evaluated; its eval_det_* cells and final_det_* keys
    exist."""
    config = make_config("mario", "rpg", "cauchy", seeds=(4,), iterations=2, eval_every=1,
                         eval_episodes=6, final_eval_episodes=8, sigma=0.05)  # fmt: skip
    train(config, tmp_path, TrainOptions(progress=False))
    folder = tmp_path / "mario" / "rpg-cauchy" / "seed_4"
    with open(folder / "progress.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == progress_columns(make_task("mario"))
    task = make_task("mario")
    policy = make_policy(config, task)
    streams = dict(zip(STREAMS, np.random.SeedSequence(4).spawn(len(STREAMS)), strict=True))
    theta0 = policy.initial_params(np.random.Generator(np.random.PCG64(streams["init"])))
    ev = evaluate(
        task, policy, theta0[None], [np.random.Generator(np.random.PCG64(streams["eval"]))], 6
    )
    assert float(rows[0]["eval_mean_return"]) == float(ev.mean_return[0])
    assert float(rows[0]["eval_success_rate"]) == float(ev.success_rate[0])
    det = evaluate_deterministic(
        task, policy, theta0[None], [np.random.Generator(np.random.PCG64(streams["eval_det"]))], 6
    )
    assert float(rows[0]["eval_det_mean_return"]) == float(det.mean_return[0])
    assert all(r["eval_det_success_rate"] != "" for r in rows)
    summary = json.loads((folder / "summary.json").read_text())
    assert {"final_det_success_rate", "final_det_mean_return", "final_det_episode_length"} <= set(
        summary
    )
