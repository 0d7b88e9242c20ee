"""The order of a figure's jobs: those that make a behaviour-cloning fit before those that
load it."""

from __future__ import annotations

from pathlib import Path

from htspg.engine.grid import Job, split_jobs
from htspg.figures.schedule import fits_first
from htspg.runs.config import make_config

SMALL = dict(
    iterations=1, batch_size=1, hidden=(8,), eval_every=1, eval_episodes=1,
    final_eval_episodes=1, bc_warm_start=True, bc_steps=30, bc_holdout=0.2, bc_patience=5,
)  # fmt: skip


def test_the_jobs_making_fits_go_first_and_the_rest_keep_their_order(tmp_path: Path) -> None:
    """A variant that loads seed 1's fit no longer comes up while another worker still
    makes it: each (fit settings, seeds) group's first job is moved ahead, once."""
    def jobs(tag: str, **changes: object) -> list[Job]:
        config = make_config("hopper", "htspg", "cauchy", seeds=(0, 1), tag=tag,
                             **{**SMALL, **changes})  # fmt: skip
        return split_jobs(config, tmp_path, 1)

    order = [
        *jobs("alg1"),
        *jobs("adam", optimizer="adam"),
        *jobs("scratch", bc_warm_start=False),
        *jobs("wider", sigma=0.05),
    ]
    labels = [job.label for job in fits_first(order)]
    assert labels == [
        "hopper htspg-cauchy-alg1 seeds 0",
        "hopper htspg-cauchy-alg1 seeds 1",
        "hopper htspg-cauchy-wider seeds 0",
        "hopper htspg-cauchy-wider seeds 1",
        "hopper htspg-cauchy-adam seeds 0",
        "hopper htspg-cauchy-adam seeds 1",
        "hopper htspg-cauchy-scratch seeds 0",
        "hopper htspg-cauchy-scratch seeds 1",
    ]
    assert fits_first(order[4:6]) == order[4:6]  # no warm start: as given
