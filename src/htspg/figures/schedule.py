"""The order a figure's jobs are handed out in: the behaviour-cloning fits they share are
made once (:mod:`htspg.runs.bc_cache` stores them; this module schedules the jobs that make
them ahead of those that load them)."""

from __future__ import annotations

import json
from collections.abc import Sequence

from htspg.engine.grid import Job
from htspg.runs.bc_cache import fit_settings


def fits_first(jobs: Sequence[Job]) -> list[Job]:
    """``jobs`` with the first job to need each fit moved to the front (their order kept).

    A parallel executor hands out jobs in order. In the given order a job that loads a fit
    can start while another worker is still making it, and then makes it a second time
    (``hopper --quick`` with 3 seeds: 110 s of a core, 8% of the figure's). With the jobs
    that make fits first, no fit is made twice and every number is unchanged. Jobs are
    grouped by their seeds and :data:`~htspg.runs.bc_cache.FIT_FIELDS`, what θ0 and the fit
    depend on; a wrong group would cost time, never a number, since
    :func:`~htspg.runs.bc_cache.fit_key` decides what is loaded.
    """
    makers: list[Job] = []
    rest: list[Job] = []
    seen: set[tuple[tuple[int, ...], str]] = set()
    for job in jobs:
        config = job.config
        group = (config.seeds, json.dumps(fit_settings(config), sort_keys=True, default=list))
        if config.bc_warm_start and group not in seen:
            seen.add(group)
            makers.append(job)
        else:
            rest.append(job)
    return makers + rest
