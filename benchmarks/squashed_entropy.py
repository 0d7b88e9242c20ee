"""The scale at which a tanh-squashed policy has SAC's target entropy, per family.

    PYTHONPATH=src .venv/bin/python benchmarks/squashed_entropy.py [--target -1]

SB3's SAC tunes its temperature until the policy's entropy, estimated as −E[log π(a | s)], is
``target_entropy`` (−dim A, so −1 on the 1-D tasks). For a squashed policy ``a = tanh(x)``,
``x ~ family(0, σ)``, with SB3's (and htspg.sb3's) ``log π(a) = log p(x) − log(1 − tanh²x + ε)``,
ε = 10⁻⁶, that is H(x) + E[log(1 − tanh²x + ε)] (ε keeps the Cauchy's finite: without it
E|x| = ∞ makes it −∞). This solves it for σ by quadrature and root finding, for the Gaussian
and the Cauchy (location 0; one action dimension). At equal
entropy the two families have different scales, so SAC's rows compare families at the entropy
SAC holds them to, not at one σ.
"""

from __future__ import annotations

import argparse

import numpy as np
import scipy.integrate
import scipy.optimize
import scipy.stats

FAMILIES = {"gaussian": scipy.stats.norm, "cauchy": scipy.stats.cauchy}


#: SB3's epsilon inside the squashing correction's logarithm (htspg.sb3's ``squash_epsilon``)
EPSILON = 1e-6


def squashed_entropy(family: str, sigma: float, epsilon: float = EPSILON) -> float:
    """−E[log π(tanh x)] for x ~ family(0, σ): H(x) + E[log(1 − tanh²x + ε)]."""
    dist = FAMILIES[family](scale=sigma)

    def log_jacobian(x: float) -> float:  # log(sech²x + ε), sech² written stably for large |x|
        log_sech2 = 2.0 * (np.log(2.0) - abs(x) - np.log1p(np.exp(-2.0 * abs(x))))
        return float(np.logaddexp(log_sech2, np.log(epsilon)))

    expectation, _ = scipy.integrate.quad(
        lambda x: dist.pdf(x) * log_jacobian(x), -np.inf, np.inf, limit=500
    )
    return float(dist.entropy()) + expectation


def main() -> None:
    """Print σ at the target entropy for each family."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--target", type=float, default=-1.0, help="SAC's target entropy")
    args = parser.parse_args()
    for family in FAMILIES:
        sigma = scipy.optimize.brentq(
            lambda s, f=family: squashed_entropy(f, s) - args.target, 1e-3, 0.5
        )
        print(f"{family}: σ = {sigma:.3f} at squashed entropy {args.target:g}")


if __name__ == "__main__":
    main()
