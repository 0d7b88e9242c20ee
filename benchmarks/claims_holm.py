"""The claims table of docs/results.md re-read under Holm's correction, from the committed
docs/figures/*.results.json (every seed's final summary is stored there).

    PYTHONPATH=src .venv/bin/python benchmarks/claims_holm.py [--figures docs/figures]

A figure that declares comparisons (``Figure.comparisons``) has its family: every declared pair
× every measure of :data:`htspg.figures.comparisons.MEASURES`, as its page's table lists
them. Each comparison's p is the two-sided Mann–Whitney U test of P(X > Y) = ½
(:func:`htspg.stats.rank_test`, the test whose statistic is the probability of improvement),
and Holm–Bonferroni adjusts it over the family (:func:`htspg.stats.holm`). A figure that
declares none (the 1-D figures, ``peers-heavy-tailed``) gets as its family the contrasts the
claims table draws from it (below, :data:`CLAIMS`); a claim's contrast that a declared family
lacks joins that family. Steps to the threshold compare lower as better, a seed that never
reached it as the slowest.

Prints each family (raw and Holm-adjusted p, the corrected verdict at a family-wise 0.05),
then each claim's contrasts. Reads only the JSON files; a few seconds.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from htspg.figures.comparisons import MEASURES
from htspg.stats import FAMILY_ALPHA, holm_family, probability_of_improvement

#: a stored measure that is better when lower: steps to the threshold (never: ∞)
STEPS = "steps_to_threshold"
HEADINGS = {**dict(MEASURES), STEPS: "steps to the threshold (fewer is better)"}


@dataclass(frozen=True)
class Contrast:
    """Configuration ``x`` against ``y`` of ``figure`` on ``measure`` (a summary key or
    :data:`STEPS`), keys ``<env>/<algo>-<policy>[-<tag>]``."""

    figure: str
    x: str
    y: str
    measure: str = "final_success_rate"


@dataclass(frozen=True)
class Claim:
    """A row of the claims table and the contrasts its verdict rests on (none: it rests on
    something no rank test of two configurations decides, said in ``note``)."""

    row: str
    contrasts: tuple[Contrast, ...] = ()
    note: str = ""


def _sigma(family: str, sigma: str) -> str:
    return f"mario/htspg-{family}-sigma{sigma}"


P, S = "parametrization", "sparse-1d"
CLAIMS = (
    Claim(
        "Cauchy performs best among the families on 1D Mario",
        tuple(
            Contrast(P, _sigma("cauchy", "0.01"), _sigma(f, "0.01"))
            for f in ("gaussian", "laplace", "student-t", "logistic", "gen-gaussian", "gumbel")
        )
        + tuple(
            Contrast(P, _sigma("cauchy", "0.01"), _sigma(f, "0.01"), STEPS)
            for f in ("student-t", "logistic")
        )
        + (Contrast(P, _sigma("cauchy", "0.05"), _sigma("gaussian", "0.05"), STEPS),),
    ),
    Claim(
        "HT-SPG achieves the highest return in all environments",
        (
            Contrast(S, "mario/htspg-cauchy", "mario/rpg-cauchy", "final_mean_return"),
            Contrast(S, "mario/htspg-cauchy", "mario/rpg-gaussian", "final_mean_return"),
            Contrast(S, "mario/htspg-cauchy", "mario/storm-pg-gaussian", "final_mean_return"),
            Contrast(S, "pmc/htspg-cauchy", "pmc/rpg-cauchy", "final_mean_return"),
            Contrast(S, "pmc/htspg-cauchy", "pmc/rpg-gaussian", "final_mean_return"),
            Contrast(S, "pmc/htspg-cauchy", "pmc/storm-pg-gaussian", "final_mean_return"),
        ),
    ),
    Claim(
        "RPG (Cauchy) has high variance, which HT-SPG's tracking corrects",
        note="rests on the late-run fluctuation's mean interval; results.json keeps only "
        "that interval, not each seed's value",
    ),
    Claim(
        "HT-SPG learns with fewer samples",
        (
            Contrast(S, "mario/htspg-cauchy", "mario/rpg-cauchy", STEPS),
            Contrast(S, "pmc/htspg-cauchy", "pmc/rpg-cauchy", STEPS),
            Contrast(S, "mario/htspg-cauchy", "mario/rpg-gaussian", STEPS),
            Contrast(S, "pmc/htspg-cauchy", "pmc/rpg-gaussian", STEPS),
        ),
    ),
    Claim(
        "Heavy-tailed policies avoid PMC's spurious goal",
        (
            Contrast(S, "pmc/htspg-cauchy", "pmc/rpg-gaussian"),
            Contrast(S, "pmc/rpg-cauchy", "pmc/storm-pg-gaussian"),
        ),
    ),
    Claim(
        "Sparse Hopper: HT-SPG outperforms LOGO",
        tuple(
            Contrast("hopper", f"hopper/htspg-{f}-alg1", "hopper/logo-gaussian", m)
            for f in ("cauchy", "gaussian")
            for m in ("final_mean_return", "final_det_mean_return")
        ),
    ),
    Claim(
        "Sparse Hopper: the final Cauchy policy hops longer than the Gaussian",
        tuple(
            Contrast("hopper-snapshots", f"hopper/htspg-{f}-alg1", "hopper/htspg-gaussian-alg1", m)
            for f in ("cauchy",)
            for m in ("final_mean_return", "final_det_mean_return")
        ),
    ),
    Claim(
        "A heavy-tailed policy helps LOGO",
        tuple(
            Contrast("hopper-heavy-tailed", f"hopper/logo-{f}", "hopper/logo-gaussian", m)
            for f in ("student-t", "cauchy")
            for m in ("final_success_rate", "final_det_success_rate")
        ),
    ),
    Claim(
        "A heavy-tailed policy lets TRPO find the sparse reward",
        tuple(
            Contrast("hopper-heavy-tailed", f"hopper/trpo-{f}", "hopper/trpo-gaussian")
            for f in ("student-t", "cauchy")
        ),
    ),
    Claim(
        "Some method learns Sparse Pendulum at 10⁷ steps",
        note="rests on every method's level against the reference policies and 0/10 seeds "
        "reaching 0.9, not on a comparison of two methods",
    ),
    Claim(
        "Heavy tails help PPO on the sparse 1-D tasks",
        tuple(
            Contrast("peers-heavy-tailed", f"{env}/sb3-ppo-{f}", f"{env}/sb3-ppo-gaussian")
            for env in ("pmc", "mario", "pendulum")
            for f in ("cauchy", "student-t")
        ),
    ),
    Claim(
        "HT-SPG is the sample-efficient choice (against heavy-tailed PPO at 10⁵ steps)",
        tuple(
            Contrast("peers-heavy-tailed", f"{env}/sb3-ppo-cauchy", f"{env}/htspg-cauchy")
            for env in ("mario", "pmc")
        ),
    ),
    Claim(
        "Heavy tails let default PPO solve MountainCarContinuous",
        tuple(
            Contrast("beyond-paper", f"mcc/sb3-ppo-{f}", "mcc/sb3-ppo-gaussian", m)
            for f in ("cauchy", "student-t")
            for m in ("final_success_rate", "final_det_success_rate")
        ),
    ),
    Claim(
        "Heavy tails help SAC on MountainCarContinuous",
        tuple(
            Contrast("beyond-paper", f"mcc/sb3-sac-{f}", "mcc/sb3-sac-gaussian", m)
            for f in ("student-t", "cauchy")
            for m in ("final_success_rate", "final_det_success_rate")
        ),
    ),
    Claim(
        "Heavy tails help SAC on Sparse Pendulum",
        tuple(
            Contrast("beyond-paper", f"pendulum/sb3-sac-{f}", "pendulum/sb3-sac-gaussian", m)
            for f in ("student-t", "cauchy")
            for m in ("final_success_rate", "final_det_success_rate")
        ),
    ),
)


def entry_key(config: dict) -> str:
    """``<env>/<algo>-<policy>[-<tag>]`` of a stored configuration."""
    tag = f"-{config['tag']}" if config.get("tag") else ""
    return f"{config['env']}/{config['algo']}-{config['policy']}{tag}"


def seed_values(entry: dict, measure: str) -> list[float]:
    """Each seed's value of ``measure``, oriented so that larger is better."""
    if measure == STEPS:
        return [-np.inf if s is None else -float(s) for s in entry[STEPS]]
    return [float(s[measure]) for s in entry["seeds"]]


def families(folder: Path) -> dict[str, list[tuple[Contrast, dict]]]:
    """Per figure, its family of comparisons, each with its Holm-corrected result."""
    extra: dict[str, list[Contrast]] = {}
    for claim in CLAIMS:
        for c in claim.contrasts:
            extra.setdefault(c.figure, []).append(c)
    out = {}
    for figure in sorted(extra.keys() | {p.name.split(".")[0] for p in _declaring(folder)}):
        results = json.loads((folder / f"{figure}.results.json").read_text())
        entries = {entry_key(e["config"]): e for e in results["entries"]}
        declared = [
            Contrast(figure, p["key"], p["versus"], key)
            for p in results.get("comparisons", {}).get("pairs", [])
            for key, _ in MEASURES
            if p.get(key) is not None
        ]
        members = declared + [c for c in dict.fromkeys(extra.get(figure, [])) if c not in declared]
        raw = []
        for c in members:
            x, y = (seed_values(entries[k], c.measure) for k in (c.x, c.y))
            raw.append(probability_of_improvement(x, y))
        stored = {(c.x, c.y, c.measure): None for c in declared}
        for p in results.get("comparisons", {}).get("pairs", []):
            for key, _ in MEASURES:
                if p.get(key) is not None:
                    stored[(p["key"], p["versus"], key)] = p[key]["probability"]
        for c, r in zip(members, raw, strict=True):
            want = stored.get((c.x, c.y, c.measure))
            if want is not None and abs(want - r["probability"]) > 1e-9:
                raise SystemExit(f"{figure}: {c} gives P = {r['probability']}, stored {want}")
        out[figure] = list(zip(members, holm_family(raw), strict=True))
    return out


def _declaring(folder: Path) -> list[Path]:
    return [
        p
        for p in sorted(folder.glob("*.results.json"))
        if "-quick" not in p.name and json.loads(p.read_text()).get("comparisons")
    ]


def _p(value: float) -> str:
    return f"{value:.2g}" if value < 0.01 else f"{value:.2f}"


def _line(c: Contrast, r: dict) -> str:
    return (
        f"| {c.x} | {c.y} | {HEADINGS[c.measure]} | {r['probability']:.2f} "
        f"[{r['ci95'][0]:.2f}, {r['ci95'][1]:.2f}] | {_p(r['p'])} | {_p(r['p_holm'])} "
        f"| {r['verdict']} |"
    )


HEAD = (
    "| X | Y | measure | P(X > Y) [95% CI] | p | Holm p | verdict |\n|---|---|---|---|---|---|---|"
)


def main() -> None:
    """Print every family, then every claim's contrasts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figures", type=Path, default=Path("docs/figures"))
    args = parser.parse_args()
    fams = families(args.figures)
    print(f"Holm–Bonferroni over each figure's family, family-wise α = {FAMILY_ALPHA:g}\n")
    for figure, members in fams.items():
        print(f"## {figure}: a family of {len(members)} comparisons\n\n{HEAD}")
        for c, r in members:
            print(_line(c, r))
        print()
    print("## The claims table's rows\n")
    found = {c: r for members in fams.values() for c, r in members}
    for claim in CLAIMS:
        print(f"### {claim.row}\n")
        if not claim.contrasts:
            print(f"No rank test: {claim.note}.\n")
            continue
        print(HEAD)
        for c in claim.contrasts:
            print(_line(c, found[c]).replace("| ", f"| {c.figure}: ", 1))
        print()


if __name__ == "__main__":
    main()
