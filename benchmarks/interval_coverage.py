"""How often a "95%" interval of a mean over 10 seeds holds the true mean, by simulation.

    OMP_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python benchmarks/interval_coverage.py

For several populations of per-seed values (normal, exponential, lognormal, Bernoulli 0.3,
uniform), draws ``--simulations`` samples of ``--seeds`` values and prints the share whose
interval holds the population mean: htspg's percentile bootstrap
(:func:`htspg.stats.interval_coverage`, the interval every page shows), scipy's BCa bootstrap
on the same samples, and Student's t for comparison. A few seconds a population.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy.stats  # noqa: E402

from htspg.stats import BOOTSTRAP_RESAMPLES, interval_coverage  # noqa: E402

#: ``draw(rng, shape)``: that many independent values of a population
Draw = Callable[[np.random.Generator, tuple[int, int]], np.ndarray]
#: name: (draw, population mean)
POPULATIONS = {
    "normal": (lambda rng, shape: rng.normal(size=shape), 0.0),
    "exponential": (lambda rng, shape: rng.exponential(size=shape), 1.0),
    "lognormal": (lambda rng, shape: rng.lognormal(size=shape), float(np.exp(0.5))),
    "bernoulli 0.3": (lambda rng, shape: (rng.random(shape) < 0.3) * 1.0, 0.3),
    "uniform": (lambda rng, shape: rng.random(shape), 0.5),
}


def bca_coverage(draw: Draw, truth: float, seeds: int, simulations: int, seed: int) -> float:
    """The share of the same samples :func:`interval_coverage` draws whose BCa interval holds
    ``truth`` (samples where BCa is undefined, all values equal, count as misses)."""
    values = draw(np.random.default_rng(seed), (seeds, simulations))
    with np.errstate(all="ignore"):
        res = scipy.stats.bootstrap(
            (values,),
            np.mean,
            axis=0,
            method="BCa",
            n_resamples=BOOTSTRAP_RESAMPLES,
            random_state=np.random.default_rng(seed),
        )
    low, high = res.confidence_interval
    return float(np.mean((low <= truth) & (truth <= high)))


def t_coverage(draw: Draw, truth: float, seeds: int, simulations: int, seed: int) -> float:
    """The same for Student's t interval, mean ± t₀.₉₇₅(n − 1)·s/√n."""
    values = draw(np.random.default_rng(seed), (seeds, simulations))
    half = scipy.stats.t.ppf(0.975, seeds - 1) * values.std(axis=0, ddof=1) / np.sqrt(seeds)
    mean = values.mean(axis=0)
    return float(np.mean((mean - half <= truth) & (truth <= mean + half)))


def main() -> None:
    """Print the coverage of each interval for each population."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--simulations", type=int, default=2000)
    args = parser.parse_args()
    print(f"nominal 95% intervals of a mean over {args.seeds} seeds, {args.simulations} samples\n")
    print("| population | percentile bootstrap (htspg) | BCa bootstrap | Student's t |")
    print("|---|---|---|---|")
    for name, (draw, truth) in POPULATIONS.items():
        cells = [
            f(draw, truth, args.seeds, args.simulations, seed=1)
            for f in (
                lambda d, t, n, s, seed: interval_coverage(d, t, n, s, seed=seed),
                bca_coverage,
                t_coverage,
            )
        ]
        print(f"| {name} | " + " | ".join(f"{c:.3f}" for c in cells) + " |")


if __name__ == "__main__":
    main()
