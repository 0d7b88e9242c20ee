"""The policy tables of a Sparse Hopper figure: every Hopper measure in both evaluation modes
for the final policies, with the seeds that ever earned a sparse reward, and for the policies
at iteration 0 (before any update: the behaviour-cloning warm start where there is one).

The final policy of each seed is evaluated on ``final_eval_episodes`` fresh episodes, once
sampling its actions (stochastic) and once acting on its location (deterministic); a
measure's row is the mean over seeds with its 95% percentile-bootstrap interval. A seed
*ever earned a sparse reward* when any episode it recorded got 2.0 past its start: a training
batch (``progress.csv``'s on-policy batch of each iteration — for TRPO and LOGO the first
chunk of B episodes), any periodic evaluation or the final one, in either mode; its share of
the seeds has a Wilson interval, and the environment steps of a seed's first such record are
given. So the count includes every seed the comparison table counts as ever succeeding (its
evaluations, :func:`htspg.figures.comparisons.ever_succeeded`) and the seeds that earned
only in a training batch.

Iteration 0 is each seed's first evaluation (``progress.csv``'s first row: ``eval_episodes``
fresh episodes per mode, the same measures), so a final row can be read against where its
configuration started.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from htspg.figures.curves import seed_folders
from htspg.runs.files import read_progress, read_summary
from htspg.stats import mean_interval, proportion_ci

#: the final-policy measures: summary key (after ``final_`` or ``final_det_``), heading, digits
FINAL_MEASURES = (
    ("success_rate", "success", 2),
    ("mean_return", "sparse return", 1),
    ("dense_reward_rate", "dense return", 0),
    ("episode_length", "steps survived", 0),
    ("forward_distance_rate", "forward distance", 2),
)
MODES = (("final_", "stochastic"), ("final_det_", "deterministic"))
#: the same measures in a progress.csv evaluation row, by mode
EVAL_MODES = (("eval_", "stochastic"), ("eval_det_", "deterministic"))
#: the progress.csv columns that record whether an episode earned a sparse reward
EARNED_COLUMNS = ("success_rate", "eval_success_rate", "eval_det_success_rate")
#: the summary.json keys that record it for the final evaluations
EARNED_FINAL_KEYS = ("final_success_rate", "final_det_success_rate")


def first_earned(seed_dir: Path, summary: dict[str, Any]) -> float | None:
    """The environment steps of a finished seed's first record of an episode that earned a
    sparse reward (training batch, periodic or final evaluation, either mode), or None if
    none did; ``summary`` is the seed's summary.json (the final evaluations, at its end)."""
    for row in read_progress(seed_dir / "progress.csv"):
        if any((row.get(c) or 0.0) > 0 for c in EARNED_COLUMNS):
            return float(row["env_steps"] or 0.0)
    if any((summary.get(k) or 0.0) > 0 for k in EARNED_FINAL_KEYS):
        return float(summary["env_steps"])
    return None


def configuration_finals(config_dir: Path) -> dict[str, Any]:
    """One configuration's finished seeds: each measure in each mode (mean, 95% CI), and the
    seeds that ever earned a sparse reward (Wilson 95%) with the steps of their first."""
    done = _finished(config_dir)
    summaries = [read_summary(d / "summary.json") for d in done]
    out: dict[str, Any] = {"seeds": len(summaries), **_by_mode(summaries, MODES)}
    firsts = [first_earned(d, s) for d, s in zip(done, summaries, strict=True)]
    earned = sum(f is not None for f in firsts)
    out["ever_earned"] = {
        "seeds": earned,
        "of": len(firsts),
        "ci95": list(proportion_ci(earned, len(firsts))) if firsts else None,
        "first_steps": firsts,
    }
    return out


def configuration_start(config_dir: Path) -> dict[str, Any]:
    """One configuration's finished seeds at iteration 0 (their first evaluation row): each
    measure in each mode (mean, 95% CI)."""
    rows = [read_progress(d / "progress.csv")[0] for d in _finished(config_dir)]
    return {"seeds": len(rows), **_by_mode(rows, EVAL_MODES)}


def _finished(config_dir: Path) -> list[Path]:
    return [d for d in seed_folders(config_dir) if (d / "summary.json").exists()]


def _by_mode(
    records: list[dict[str, Any]], modes: tuple[tuple[str, str], ...]
) -> dict[str, dict[str, Any]]:
    """Each mode whose every record holds every measure: measure → mean and 95% CI."""
    out = {}
    for prefix, mode in modes:
        keys = [f"{prefix}{key}" for key, _, _ in FINAL_MEASURES]
        if records and all(r.get(k) is not None for r in records for k in keys):
            out[mode] = {
                key: mean_interval([r[f"{prefix}{key}"] for r in records])
                for key, _, _ in FINAL_MEASURES
            }
    return out


def _cell(stat: dict[str, Any], digits: int) -> str:
    lo, hi = stat["ci95"]
    return f"{stat['mean']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def finals_table(folders: dict[str, Path]) -> tuple[str, dict[str, Any]]:
    """The markdown table of every configuration's final policies (one row per
    configuration and mode) and its numbers, by label."""
    numbers = {label: configuration_finals(folder) for label, folder in folders.items()}
    heads = "".join(f" {h} [95% CI] |" for _, h, _ in FINAL_MEASURES)
    lines = [
        "| configuration | mode | seeds |" + heads + " seeds ever earning a sparse reward "
        "[Wilson 95%] | steps at the first (median) |",
        "|---|---|---|" + "---|" * len(FINAL_MEASURES) + "---|---|",
    ]
    for label, n in numbers.items():
        ever = n["ever_earned"]
        firsts = [f for f in ever["first_steps"] if f is not None]
        ci = ever["ci95"] or [0.0, 1.0]
        earned = (
            f" {ever['seeds']}/{ever['of']} [{ci[0]:.2f}, {ci[1]:.2f}] "
            f"| {f'{np.median(firsts):.3g}' if firsts else 'never'} |"
        )
        lines += _mode_rows(label, n, [earned, " | |"])  # a seed counts once per configuration
    return "\n".join(lines) + "\n", numbers


def start_table(folders: dict[str, Path]) -> tuple[str, dict[str, Any]]:
    """The markdown table of every configuration's policies at iteration 0 (one row per
    configuration and mode) and its numbers, by label."""
    numbers = {label: configuration_start(folder) for label, folder in folders.items()}
    heads = "".join(f" {h} [95% CI] |" for _, h, _ in FINAL_MEASURES)
    lines = [
        "| configuration | mode | seeds |" + heads,
        "|---|---|---|" + "---|" * len(FINAL_MEASURES),
    ]
    for label, n in numbers.items():
        lines += _mode_rows(label, n, ["", ""])
    return "\n".join(lines) + "\n", numbers


def _mode_rows(label: str, n: dict[str, Any], tails: list[str]) -> list[str]:
    """A configuration's row per recorded mode; the k-th row written ends with ``tails[k]``."""
    lines = []
    for _, mode in MODES:
        if mode in n:
            cells = "".join(
                f" {_cell(n[mode][key], digits)} |" for key, _, digits in FINAL_MEASURES
            )
            lines.append(f"| {label} | {mode} | {n['seeds']} |{cells}{tails[len(lines)]}")
    return lines


__all__ = [
    "FINAL_MEASURES",
    "configuration_finals",
    "configuration_start",
    "finals_table",
    "first_earned",
    "start_table",
]
