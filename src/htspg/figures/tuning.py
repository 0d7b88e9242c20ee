"""Equal-budget tuning of every entry of a figure on seeds that are never reported.

A figure declares how it is tuned (``Figure.tuning``, a :class:`~htspg.figures.figure.Tuning`)
and at what budget (its ``budget`` at size ``tuning``: most figures their ``--quick`` one).
Each tuned entry gets the same candidates (:meth:`Tuning.candidates`), each run on the
tuning seeds. The SB3 peers are not tuned (they run SB3's defaults, or rl-zoo3's tuned
values), nor are the figure's ``not_tuned`` entries (which run another entry's tuned
values, or their own settings). A search may have stages: a later stage's candidates are
built around the best of the earlier ones (``hopper``: the policy scale first, then the
step size at that scale), and a candidate run before is not run again. An entry of the
tuning's ``after`` is searched after its source, at the source's winner (``hopper``: +
constant guidance's weight). ``only`` (``htspg tune FIG --entry KEY``) tunes some entries
again and keeps the others' stored records. The candidate with the best mean of the
tuning's first ``score`` key wins (ties: the second, then the first listed). The result,
with every candidate's score and the command that produced it, is written to
``src/htspg/data/tuned/<figure>.json``, which ``htspg reproduce`` then applies.
"""

from __future__ import annotations

import datetime as dt
import sys
from pathlib import Path
from typing import Any

import numpy as np

from htspg.engine.executors import Executor, InProcessExecutor, JobResult
from htspg.engine.grid import Job, split_jobs
from htspg.errors import HtspgError
from htspg.figures import catalog
from htspg.figures.figure import (
    DEFAULT_TUNING_SCORE,
    REPORT_SEEDS,
    TUNING_SEEDS,
    Tuning,
    entry_key,
)
from htspg.runs.config import make_config
from htspg.runs.defaults import TUNED_DIR, read_tuned
from htspg.runs.files import write_json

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
    keys: list[str] | None = None,
) -> Planned:
    """(entry key, candidate index, candidate, job) for every new candidate of every tuned
    entry at ``stage`` (only those of ``keys``, when given): after stage 0, around each
    entry's best so far (``earlier``: entry key → its record, :func:`_choose`), leaving out
    candidates it has run; an entry of the tuning's ``after`` at its source's winner in
    ``earlier``. A candidate's index counts on across the stages, so its tag (``cand<i>``)
    names one run folder. A job trains ``seeds_per_job`` of the seeds together (None: all)."""
    tuning = tuning_of(name)
    fig = catalog.figure(name, tuned=False, tuning=True)
    earlier = earlier or {}
    jobs = []
    for entry in tuning.tuned(fig.entries):
        key = entry_key(entry)
        if keys is not None and key not in keys:
            continue
        if tuning.missing_source(key, earlier):
            continue  # it waits for its source's winner
        inherited = tuning.inherited(key, earlier)
        before = [c["overrides"] for c in earlier.get(key, {}).get("candidates", [])]
        winner = earlier.get(key, {}).get("chosen")
        if stage and winner is None:
            continue
        fresh = tuning.candidates(entry, stage, winner)
        fresh = [c for c in fresh if c not in before]
        for i, candidate in enumerate(fresh, start=len(before)):
            tag = "-".join(x for x in (entry.overrides.get("tag", ""), f"cand{i}") if x)
            overrides = {**entry.overrides, **inherited, **candidate, "tag": tag}
            config = make_config(entry.env, entry.algo, entry.policy, seeds=seeds, **overrides)
            for job in split_jobs(config, out / "runs", seeds_per_job):
                jobs.append((key, i, candidate, job))
    return jobs


def tune(
    name: str,
    out: Path | str,
    *,
    seeds: tuple[int, ...] = TUNING_SEEDS,
    executor: Executor | None = None,
    command: str = "",
    write_to: Path | None = None,
    progress: bool = True,
    seeds_per_job: int | None = None,
    only: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Tune figure ``name``, stage after stage; write and return the chosen values with
    every candidate's score. ``only`` (entry keys) tunes those entries again and keeps the
    other entries' stored records; each retuned record then carries its own command and date."""
    if set(seeds) & set(REPORT_SEEDS):
        raise HtspgError(
            f"tuning seeds {list(seeds)} overlap the reported seeds {list(REPORT_SEEDS)}"
        )
    tuning = tuning_of(name)
    write_to = write_to or TUNED_DIR / f"{name}.json"
    stored = read_tuned(write_to) if only else {}
    keys = _tuned_keys(name, tuning, only)
    entries = {k: v for k, v in stored.get("entries", {}).items() if k not in only}
    score = tuning.score
    executor = executor or InProcessExecutor()
    for round_keys in tuning.rounds(list(only) or keys):
        _check_sources(name, tuning, round_keys, entries)
        entries.update(
            _search(
                name,
                Path(out),
                seeds,
                round_keys,
                entries,
                executor,
                seeds_per_job,
                score,
                progress,
            )
        )
    words = [SCORE_WORDS.get(key, key) for key in score]
    record = {
        "figure": name,
        "command": command or f"htspg tune {name}",
        "date": dt.date.today().isoformat(),
        "tuning_seeds": list(seeds),
        "budget": tuning_budget(name),
        "score": f"{words[0]} over the tuning seeds (ties: {words[1]})",
        "entries": {k: entries[k] for k in (*keys, *entries) if k in entries},
    }
    if only:
        for key in only:
            record["entries"][key].update(command=record["command"], date=record["date"])
        record.update({k: stored[k] for k in ("command", "date") if k in stored})
    write_json(write_to, record)
    return record


def tuning_of(name: str) -> Tuning:
    """How figure ``name`` is tuned; a figure that takes the tuned values of another, or none,
    is an error naming what to tune instead."""
    fig = catalog.declared(name)
    if fig.tuned_from:
        source = fig.tuned_from
        raise HtspgError(f"{name} runs the tuned values of {source}: run htspg tune {source}")
    if fig.tuning is None:
        raise HtspgError(
            f"{name} is not tuned (its entries run their defaults or another figure's tuned "
            f"values); the figures tuned are {', '.join(catalog.tunable())}"
        )
    return fig.tuning


def _tuned_keys(name: str, tuning: Tuning, only: tuple[str, ...]) -> list[str]:
    """The keys of figure ``name``'s tuned entries, in its order; ``only`` must name some."""
    keys = [entry_key(e) for e in tuning.tuned(catalog.figure(name, tuned=False).entries)]
    unknown = [k for k in only if k not in keys]
    if unknown:
        raise HtspgError(
            f"--entry {unknown[0]} is not a tuned entry of {name}; its tuned entries are "
            f"{', '.join(keys)}"
        )
    after = tuning.after
    for key in (k for k, a in after.items() if a.source in only and k not in only):
        print(
            f"htspg: note: {key} keeps the values it was tuned with at the earlier winner of "
            f"{after[key].source}; add --entry {key} to tune it again at the new one",
            file=sys.stderr,
        )
    return keys


def _check_sources(
    name: str, tuning: Tuning, keys: list[str], entries: dict[str, dict[str, Any]]
) -> None:
    """Every entry of ``keys`` tuned after another needs its source's winner."""
    for key in keys:
        source = tuning.missing_source(key, entries)
        if source:
            raise HtspgError(
                f"{key} is tuned at the winner of {source}, which has none stored: run "
                f"htspg tune {name} --entry {source} first"
            )


def _search(
    name: str,
    out: Path,
    seeds: tuple[int, ...],
    keys: list[str],
    earlier: dict[str, dict[str, Any]],
    executor: Executor,
    seeds_per_job: int | None,
    score: tuple[str, ...],
    progress: bool,
) -> dict[str, dict[str, Any]]:
    """Search the entries ``keys`` of figure ``name`` stage after stage (``earlier``: the
    records they may build on); return each key's record."""
    scores: dict[str, dict[int, dict[str, Any]]] = {}
    records: dict[str, dict[str, Any]] = {}
    stage = 0
    # by default one job per candidate, its tuning seeds stepped together: many jobs for
    # every worker
    while planned := tuning_jobs(
        name, out, seeds, stage, {**earlier, **records}, seeds_per_job, keys
    ):
        results = executor.run([job for *_, job in planned], progress=progress)
        _collect(planned, results, scores, stage, score)
        records = {key: _choose(by_index, score) for key, by_index in scores.items()}
        stage += 1
    return records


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
    recorded = tuple(dict.fromkeys((*DEFAULT_TUNING_SCORE, *score)))
    for (key, index, candidate, _), res in zip(planned, results, strict=True):
        slot = scores.setdefault(key, {}).setdefault(
            index, {"overrides": candidate, "stage": stage, "values": {k: [] for k in recorded}}
        )
        for s in (res.result or {})["seeds"]:
            for k in recorded:
                slot["values"][k].append(s[k])


def tuning_budget(name: str) -> str:
    """What share of figure ``name``'s step budget per seed its tuning runs, in words."""
    fig = catalog.declared(name)
    return fig.budget.words(fig.entries[0].env, "tuning")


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
