"""A figure's pairwise comparisons: for each pair of configurations (a heavy-tailed policy and
the Gaussian one it is compared with), the probability of improvement over seeds with its
bootstrap interval and its rank test, Holm-corrected over all the figure's comparisons (pairs
× measures: the family); and per configuration, both evaluation modes, the seeds that ever succeed
with Wilson intervals, the median steps to the threshold and the wall time per run.

Figures declare their pairs (:attr:`htspg.figures.figure.Figure.comparisons`) by entry
key, ``<env>/<algo>-<policy>[-<tag>]``; the statistics come from :mod:`htspg.stats`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from htspg.figures.seed_curves import SeedCurves
from htspg.stats import (
    FAMILY_ALPHA,
    holm_family,
    mean_interval,
    probability_of_improvement,
    proportion_ci,
    steps_to_threshold,
)

#: the per-seed measures a pair is compared on: summary key, heading
MEASURES = (
    ("final_success_rate", "final success, stochastic"),
    ("final_det_success_rate", "final success, deterministic"),
    ("final_mean_return", "final return, stochastic"),
    ("final_det_mean_return", "final return, deterministic"),
)


@dataclass(frozen=True)
class Compared:
    """One configuration of a figure: its key, panel and curves."""

    key: str
    panel: str
    curves: SeedCurves


def ever_succeeded(curves: SeedCurves) -> np.ndarray:
    """Per seed: whether any evaluation (periodic or final, stochastic or deterministic)
    scored a success above zero."""
    hits = np.array([np.max(y) > 0 for _, y in curves.raw])
    if curves.det_success is not None:
        hits |= curves.det_success.max(axis=1) > 0
    if len(curves.summaries) == len(hits):  # every seed finished: its final evaluations too
        for i, s in enumerate(curves.summaries):
            hits[i] |= s["final_success_rate"] > 0 or s.get("final_det_success_rate", 0.0) > 0
    return hits


def _values(curves: SeedCurves, key: str) -> list[float] | None:
    values = [s.get(key) for s in curves.summaries]
    return None if None in values else [float(v) for v in values]


def entry_row(c: Compared, threshold: float) -> dict[str, Any]:
    """One configuration's statistics (``results.json``) for the comparison table."""
    row: dict[str, Any] = {"key": c.key, "panel": c.panel, "label": c.curves.label}
    row["seeds"] = len(c.curves.summaries)
    for key, _ in MEASURES:
        values = _values(c.curves, key)
        row[key] = None if values is None else mean_interval(values)
    ever = ever_succeeded(c.curves)
    row["seeds_ever_succeeding"] = {
        "seeds": int(ever.sum()),
        "of": len(ever),
        "ci95": list(proportion_ci(int(ever.sum()), len(ever))),
    }
    reach = steps_to_threshold(c.curves.raw, threshold)
    row["median_steps_to_threshold"] = (
        float(np.median(reach[np.isfinite(reach)])) if np.isfinite(reach).any() else None
    )
    walls = [float(s["wall_s"]) for s in c.curves.summaries]
    row["wall_s_per_run"] = {"mean": float(np.mean(walls)), "max": float(np.max(walls))}
    return row


def pair_row(better: Compared, base: Compared) -> dict[str, Any]:
    """The probability that a seed of ``better`` beats one of ``base``, on each measure."""
    row: dict[str, Any] = {"panel": base.panel, "key": better.key, "versus": base.key}
    row["label"], row["versus_label"] = better.curves.label, base.curves.label
    for key, _ in MEASURES:
        x, y = _values(better.curves, key), _values(base.curves, key)
        row[key] = None if x is None or y is None else probability_of_improvement(x, y)
    return row


def corrected(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """:func:`pair_row` results with every measure's comparison Holm-corrected over all the
    rows' comparisons (:func:`htspg.stats.holm_family`)."""
    cells = [(i, key) for i, r in enumerate(rows) for key, _ in MEASURES if r[key] is not None]
    family = holm_family([rows[i][key] for i, key in cells])
    out = [dict(r) for r in rows]
    for (i, key), c in zip(cells, family, strict=True):
        out[i][key] = c
    return out


def _p(value: float) -> str:
    return f"{value:.2g}" if value < 0.01 else f"{value:.2f}"


def _pi_cell(stat: dict[str, Any] | None) -> str:
    if stat is None:
        return "–"
    verdict = stat["verdict"] if stat["verdict"] == "not established" else f"**{stat['verdict']}**"
    return f"{_ci(stat, 'probability', 2)}; p {_p(stat['p'])}, Holm {_p(stat['p_holm'])}: {verdict}"


def _ci(stat: dict[str, Any] | None, point: str, digits: int) -> str:
    if stat is None:
        return "–"
    lo, hi = stat["ci95"]
    return f"{stat[point]:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def comparison_tables(
    compared: Sequence[Compared], pairs: Sequence[tuple[str, str]], threshold: float
) -> tuple[str, dict[str, Any]]:
    """The markdown of both tables and their numbers (``results.json``'s ``comparisons``);
    pairs whose configurations have no finished seed are left out."""
    by_key = {c.key: c for c in compared if c.curves.summaries}
    entries = [entry_row(c, threshold) for c in compared if c.curves.summaries]
    heads = "".join(f" {h} [95% CI] |" for _, h in MEASURES)
    lines = [
        "| panel | configuration | seeds |" + heads + " seeds ever succeeding [Wilson 95%] "
        f"| median steps to {threshold:g} | wall s / run (mean, max) |",
        "|---|---|---|" + "---|" * len(MEASURES) + "---|---|---|",
    ]
    for r in entries:
        digits = [2, 2, 1, 1]
        cells = "".join(
            f" {_ci(r[k], 'mean', d)} |" for (k, _), d in zip(MEASURES, digits, strict=True)
        )
        ever = r["seeds_ever_succeeding"]
        median = r["median_steps_to_threshold"]
        lines.append(
            f"| {r['panel']} | {r['label']} | {r['seeds']} |{cells} {ever['seeds']}/{ever['of']} "
            f"[{ever['ci95'][0]:.2f}, {ever['ci95'][1]:.2f}] "
            f"| {'never' if median is None else f'{median:.3g}'} "
            f"| {r['wall_s_per_run']['mean']:.0f}, {r['wall_s_per_run']['max']:.0f} |"
        )
    rows = corrected(
        [pair_row(by_key[a], by_key[b]) for a, b in pairs if a in by_key and b in by_key]
    )
    family = sum(r[k] is not None for r in rows for k, _ in MEASURES)
    lines += [
        "",
        "Probability of improvement P(X > Y) + ½P(X = Y) over seeds (Mann–Whitney U / nm; "
        "95% percentile bootstrap, seeds resampled within each configuration); p: the "
        "two-sided Mann–Whitney U test of P = ½; Holm: p adjusted by Holm–Bonferroni over "
        f"this figure's family of {family} comparisons (every pair × measure below); a side "
        f"is established where Holm's p < {FAMILY_ALPHA:g}:",
        "",
        "| panel | X | Y |" + "".join(f" {h} |" for _, h in MEASURES),
        "|---|---|---|" + "---|" * len(MEASURES),
    ]
    for r in rows:
        cells = "".join(f" {_pi_cell(r[k])} |" for k, _ in MEASURES)
        lines.append(f"| {r['panel']} | {r['label']} | {r['versus_label']} |{cells}")
    return "\n".join(lines) + "\n", {"entries": entries, "pairs": rows}


__all__ = [
    "MEASURES",
    "Compared",
    "comparison_tables",
    "corrected",
    "entry_row",
    "ever_succeeded",
    "pair_row",
]
