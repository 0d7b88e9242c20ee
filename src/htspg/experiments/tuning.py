"""Equal-budget tuning of every entry of a figure on seeds that are never reported.

Each entry gets the same number of candidates (:func:`catalog.tuning_candidates`), each run
on the tuning seeds with a quarter of the figure's step budget (``beyond-paper``, whose budgets
are small already: all of it, :data:`catalog.FULL_BUDGET_TUNING`; ``hopper-heavy-tailed``:
half, :data:`catalog.TUNING_FACTORS`); the SB3 peers are not
tuned (they run SB3's defaults, or rl-zoo3's tuned values); the candidate with the highest
mean final success rate wins (ties: the higher mean final return, then the first listed).
The result, with every candidate's score and the command that produced it, is written to
``src/htspg/experiments/tuned/<figure>.json``, which ``htspg reproduce`` then applies.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Any

import numpy as np

from htspg.errors import HtspgError
from htspg.experiments import catalog
from htspg.experiments.config import make_config
from htspg.experiments.executors import Executor, InProcessExecutor
from htspg.experiments.grid import Job, split_jobs
from htspg.experiments.learners import PEERS
from htspg.experiments.store import write_json
from htspg.experiments.tuned_values import TUNED_DIR


def tuning_jobs(
    name: str, out: Path, seeds: tuple[int, ...]
) -> list[tuple[str, int, dict[str, Any], Job]]:
    """(entry key, candidate index, candidate, job) for every candidate of every entry."""
    reduced = name not in catalog.FULL_BUDGET_TUNING
    fig = catalog.figure(name, quick=reduced, tuned=False, tuning=reduced)
    jobs = []
    for entry in (e for e in fig.entries if e.algo not in PEERS):
        for i, candidate in enumerate(catalog.tuning_candidates(entry)):
            tag = "-".join(x for x in (entry.overrides.get("tag", ""), f"cand{i}") if x)
            overrides = {**entry.overrides, **candidate, "tag": tag}
            config = make_config(entry.env, entry.algo, entry.policy, seeds=seeds, **overrides)
            for job in split_jobs(config, out / "runs", None):
                jobs.append((catalog.entry_key(entry), i, candidate, job))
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
) -> dict[str, Any]:
    """Tune figure ``name``; write and return the chosen values with every candidate's score."""
    if set(seeds) & set(catalog.REPORT_SEEDS):
        raise HtspgError(
            f"tuning seeds {list(seeds)} overlap the reported seeds {list(catalog.REPORT_SEEDS)}"
        )
    out = Path(out)
    executor = executor or InProcessExecutor()
    # one job per candidate, its tuning seeds stepped together: many jobs for every worker
    planned = tuning_jobs(name, out, seeds)
    results = executor.run([job for *_, job in planned], progress=progress)
    failed = [r for r in results if r.status == "failed"]
    if failed:
        raise HtspgError(f"{len(failed)} tuning jobs failed; first: {failed[0].error}")
    scores: dict[str, dict[int, dict[str, Any]]] = {}
    for (key, index, candidate, _), res in zip(planned, results, strict=True):
        slot = scores.setdefault(key, {}).setdefault(
            index, {"overrides": candidate, "success": [], "return": []}
        )
        for s in (res.result or {})["seeds"]:
            slot["success"].append(s["final_success_rate"])
            slot["return"].append(s["final_mean_return"])
    entries = {key: _choose(by_index) for key, by_index in scores.items()}
    record = {
        "figure": name,
        "command": command or f"htspg tune {name}",
        "date": dt.date.today().isoformat(),
        "tuning_seeds": list(seeds),
        "budget": tuning_budget(name),
        "score": "mean final success rate over the tuning seeds (ties: mean final return)",
        "entries": entries,
    }
    write_json(write_to or TUNED_DIR / f"{name}.json", record)
    return record


def tuning_budget(name: str) -> str:
    """What share of figure ``name``'s step budget per seed its tuning runs, in words."""
    if name in catalog.FULL_BUDGET_TUNING:
        return "the figure's environment-step budget per seed"
    entry = catalog.figure(name, tuned=False).entries[0]
    share = catalog.TUNING_FACTORS.get(name, catalog.quick_factor(entry.env, name))
    words = {0.5: "half", 0.25: "a quarter", 0.1: "a tenth"}.get(share, f"{share:g}")
    return f"{words} of the figure's environment-step budget per seed"


def _choose(by_index: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """An entry's candidates with their mean scores, and the winner: the highest mean final
    success rate (ties: the higher mean final return, then the first listed)."""
    candidates = []
    for index in sorted(by_index):
        slot = by_index[index]
        candidates.append(
            {
                "overrides": slot["overrides"],
                "mean_final_success_rate": float(np.mean(slot["success"])),
                "mean_final_return": float(np.mean(slot["return"])),
            }
        )
    best = max(
        range(len(candidates)),
        key=lambda i: (
            candidates[i]["mean_final_success_rate"],
            candidates[i]["mean_final_return"],
            -i,
        ),
    )
    return {"chosen": candidates[best]["overrides"], "candidates": candidates}
