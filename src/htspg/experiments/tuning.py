"""Equal-budget tuning of every entry of a figure on seeds that are never reported.

Each tuned entry gets the same candidates (:func:`catalog.tuning_candidates`), each run on
the tuning seeds with a quarter of the figure's step budget (``beyond-paper``, whose budgets
are small already: all of it, :data:`catalog.FULL_BUDGET_TUNING`; ``hopper-heavy-tailed``:
half, :data:`catalog.TUNING_FACTORS`; ``hopper``: 200 iterations,
:data:`catalog.TUNING_ITERATIONS`). The SB3 peers are not tuned (they run SB3's defaults, or
rl-zoo3's tuned values), nor are a figure's :data:`catalog.NOT_TUNED` entries (which run
another entry's tuned values, or their own settings). A search may have stages: a later
stage's candidates are built around the best of the earlier ones (``hopper``: the policy
scale first, then the step size at that scale), and a candidate run before is not run
again. The candidate with the highest mean final success rate wins (ties: the higher mean
final return, then the first listed; ``hopper``: the return first,
:data:`catalog.TUNING_SCORES`). The result, with every candidate's score and the command that
produced it, is written to ``src/htspg/experiments/tuned/<figure>.json``, which
``htspg reproduce`` then applies.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Any

import numpy as np

from htspg.errors import HtspgError
from htspg.experiments import catalog
from htspg.experiments.config import make_config
from htspg.experiments.executors import Executor, InProcessExecutor, JobResult
from htspg.experiments.grid import Job, split_jobs
from htspg.experiments.store import write_json
from htspg.experiments.tuned_values import TUNED_DIR

#: the words for a score key in a tuning record
SCORE_WORDS = {
    "final_success_rate": "mean final success rate",
    "final_mean_return": "mean final return",
}
Planned = list[tuple[str, int, dict[str, Any], Job]]


def tuning_jobs(
    name: str,
    out: Path,
    seeds: tuple[int, ...],
    stage: int = 0,
    earlier: dict[str, dict[str, Any]] | None = None,
    seeds_per_job: int | None = None,
) -> Planned:
    """(entry key, candidate index, candidate, job) for every new candidate of every tuned
    entry at ``stage``: after stage 0, around each entry's best so far (``earlier``: entry
    key → its record, :func:`_choose`), leaving out candidates it has run. A candidate's index
    counts on across the stages, so its tag (``cand<i>``) names one run folder. A job trains
    ``seeds_per_job`` of the seeds together (None: all of them)."""
    reduced = name not in catalog.FULL_BUDGET_TUNING
    fig = catalog.figure(name, quick=reduced, tuned=False, tuning=reduced)
    earlier = earlier or {}
    jobs = []
    for entry in catalog.tuned_entries(fig):
        key = catalog.entry_key(entry)
        before = [c["overrides"] for c in earlier.get(key, {}).get("candidates", [])]
        winner = earlier.get(key, {}).get("chosen")
        if stage and winner is None:
            continue
        fresh = catalog.tuning_candidates(entry, name, stage, winner)
        fresh = [c for c in fresh if c not in before]
        for i, candidate in enumerate(fresh, start=len(before)):
            tag = "-".join(x for x in (entry.overrides.get("tag", ""), f"cand{i}") if x)
            overrides = {**entry.overrides, **candidate, "tag": tag}
            config = make_config(entry.env, entry.algo, entry.policy, seeds=seeds, **overrides)
            for job in split_jobs(config, out / "runs", seeds_per_job):
                jobs.append((key, i, candidate, job))
    return jobs


def tune(
    name: str,
    out: Path | str,
    *,
    seeds: tuple[int, ...] = catalog.TUNING_SEEDS,
    executor: Executor | None = None,
    command: str = "",
    write_to: Path | None = None,
    progress: bool = True,
    seeds_per_job: int | None = None,
) -> dict[str, Any]:
    """Tune figure ``name``, stage after stage; write and return the chosen values with
    every candidate's score."""
    if set(seeds) & set(catalog.REPORT_SEEDS):
        raise HtspgError(
            f"tuning seeds {list(seeds)} overlap the reported seeds {list(catalog.REPORT_SEEDS)}"
        )
    if name in catalog.TUNED_FROM:
        source = catalog.TUNED_FROM[name]
        raise HtspgError(f"{name} runs the tuned values of {source}: run htspg tune {source}")
    out = Path(out)
    executor = executor or InProcessExecutor()
    score = catalog.TUNING_SCORES.get(name, catalog.DEFAULT_TUNING_SCORE)
    scores: dict[str, dict[int, dict[str, Any]]] = {}
    entries: dict[str, dict[str, Any]] = {}
    stage = 0
    # by default one job per candidate, its tuning seeds stepped together: many jobs for
    # every worker
    while planned := tuning_jobs(name, out, seeds, stage, entries, seeds_per_job):
        results = executor.run([job for *_, job in planned], progress=progress)
        _collect(planned, results, scores, stage, score)
        entries = {key: _choose(by_index, score) for key, by_index in scores.items()}
        stage += 1
    words = [SCORE_WORDS.get(key, key) for key in score]
    record = {
        "figure": name,
        "command": command or f"htspg tune {name}",
        "date": dt.date.today().isoformat(),
        "tuning_seeds": list(seeds),
        "budget": tuning_budget(name),
        "score": f"{words[0]} over the tuning seeds (ties: {words[1]})",
        "entries": entries,
    }
    write_json(write_to or TUNED_DIR / f"{name}.json", record)
    return record


def _collect(
    planned: Planned,
    results: list[JobResult],
    scores: dict[str, dict[int, dict[str, Any]]],
    stage: int,
    score: tuple[str, ...],
) -> None:
    """Add each finished job's seeds to its candidate's slot of ``scores`` (entry key →
    candidate index → the candidate, its stage and the per-seed values of each score key)."""
    failed = [r for r in results if r.status == "failed"]
    if failed:
        raise HtspgError(f"{len(failed)} tuning jobs failed; first: {failed[0].error}")
    # every record keeps both the success rate and the return, whichever ranks first
    recorded = tuple(dict.fromkeys((*catalog.DEFAULT_TUNING_SCORE, *score)))
    for (key, index, candidate, _), res in zip(planned, results, strict=True):
        slot = scores.setdefault(key, {}).setdefault(
            index, {"overrides": candidate, "stage": stage, "values": {k: [] for k in recorded}}
        )
        for s in (res.result or {})["seeds"]:
            for k in recorded:
                slot["values"][k].append(s[k])


def tuning_budget(name: str) -> str:
    """What share of figure ``name``'s step budget per seed its tuning runs, in words."""
    if name in catalog.FULL_BUDGET_TUNING:
        return "the figure's environment-step budget per seed"
    if name in catalog.TUNING_ITERATIONS:
        return f"{catalog.TUNING_ITERATIONS[name]} iterations per seed"
    entry = catalog.figure(name, tuned=False).entries[0]
    share = catalog.TUNING_FACTORS.get(name, catalog.quick_factor(entry.env, name))
    words = {0.5: "half", 0.25: "a quarter", 0.1: "a tenth"}.get(share, f"{share:g}")
    return f"{words} of the figure's environment-step budget per seed"


def _choose(by_index: dict[int, dict[str, Any]], score: tuple[str, ...]) -> dict[str, Any]:
    """An entry's candidates with their stages and mean scores, and the winner: the highest
    mean of the first ``score`` key (ties: of the next, then the first listed)."""
    candidates = []
    for index in sorted(by_index):
        slot = by_index[index]
        means = {f"mean_{k}": float(np.mean(v)) for k, v in slot["values"].items()}
        candidates.append({"overrides": slot["overrides"], "stage": slot["stage"], **means})
    best = max(
        range(len(candidates)),
        key=lambda i: (*(candidates[i][f"mean_{k}"] for k in score), -i),
    )
    return {"chosen": candidates[best]["overrides"], "candidates": candidates}
