"""Coloured exploration noise: one Gaussian 1/f^β sequence per environment, restarted at
episode starts, and the Gaussian copula that gives it any family's marginal.

The sequences are the process pink-noise-rl draws (Eberhard et al., ICLR 2023): the
``colorednoise`` package's ``powerlaw_psd_gaussian`` (Timmer and König's method, which
pink-noise-rl vendors), one ``[action_dim, seq_len]`` block per environment, a fresh block
when an environment starts an episode or uses up its block. β is the exponent of the power
spectrum ``S(f) ∝ f^(-β)``: 0 white, 1 pink, 2 red (Brownian). Unlike pink-noise-rl, every
step's value is exactly ``N(0, 1)``: ``powerlaw_psd_gaussian`` scales by a standard deviation
that leaves out its random DC term, so its values have variance 1.08 at β = 1 and 1.31 at
β = 2 (``seq_len = 1000``); :func:`marginal_std` is the exact standard deviation, and
:class:`ColoredNoise` divides by it.

:func:`gaussian_copula` maps such a sequence to any continuous marginal,
``ε = F⁻¹(Φ(z))``: each step's ``ε`` then has exactly the family's standard distribution
while the ranks keep the Gaussian sequence's correlation in time. The copula, not a linear
filter of white noise of the family, is what colours a heavy-tailed family here. A linear
filter keeps the marginal only for a stable law (of the registered families, only the Cauchy:
``Σ w_k c_k`` of i.i.d. standard Cauchy ``c_k`` is Cauchy with scale ``Σ |w_k|``), so it
would colour the Cauchy one way and every other family another; and a filtered Cauchy
sequence is a sum of single large shocks each dragged out in the filter's shape, so its
correlation in time would not be the Gaussian sequence's. With the copula, "β" means the same
dependence in time for every family, and the family alone sets how far one step goes.

The module is numpy and scipy only (no torch), so any framework's policy can draw from it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
from colorednoise import powerlaw_psd_gaussian
from numpy.typing import NDArray
from scipy.special import ndtr

from htspg.errors import HtspgError

#: the sequence length when none is given: Gymnasium's usual time limit (MuJoCo tasks)
DEFAULT_SEQ_LEN = 1000


def check_color(beta: float, owner: str = "noise_color") -> float:
    """``beta`` as a float if it is a finite number ≥ 0, else one clear error."""
    try:
        value = float(beta)
    except (TypeError, ValueError):
        value = math.nan
    if isinstance(beta, bool) or not (math.isfinite(value) and value >= 0):
        raise HtspgError(
            f"{owner}={beta!r} must be a finite number >= 0 (0 white, 1 pink, 2 red noise)"
        )
    return value


def marginal_std(beta: float, seq_len: int) -> float:
    """The standard deviation of every value of ``powerlaw_psd_gaussian(beta, seq_len)``.

    The sequence is ``irfft(X) / σ`` with independent Gaussian Fourier coefficients ``X_k`` of
    scale ``s_k = f_k^(-β/2)`` (``s_0 = s_1``: ``fmin = 0`` flattens the spectrum below the
    lowest frequency); the DC and (for even lengths) Nyquist coefficients are real with
    variance ``2 s_k²``, every other one complex with variance ``s_k²`` in each part. So each
    value has variance ``(2 s_0² + 4 Σ s_k² + 2 s_{N/2}²) / N²`` over ``σ²``, the same at every
    step, where ``colorednoise``'s ``σ`` leaves out the DC term.
    """
    n = int(seq_len)
    f = np.fft.rfftfreq(n)
    f[0] = f[1]
    s2 = f ** (-float(beta))
    weights = np.full(len(f), 4.0)
    weights[0] = 2.0
    if n % 2 == 0:
        weights[-1] = 2.0
    variance = float(np.dot(weights, s2)) / n**2
    w2 = s2[1:].copy()
    w2[-1] *= ((1 + n % 2) / 2.0) ** 2
    sigma2 = 4.0 * float(w2.sum()) / n**2
    return math.sqrt(variance / sigma2)


class ColoredNoise:
    """``n_envs`` independent Gaussian 1/f^β sequences of ``action_dim`` dimensions.

    Each :meth:`sample` gives every environment the next value of its own sequence, exactly
    ``N(0, 1)`` in each dimension. Environment ``i`` draws its blocks from its own generator
    (spawned from ``seed``), so its sequence depends only on the seed and on when it was
    reset. A block holds ``seq_len`` steps (set it to the task's episode length, as
    pink-noise-rl advises: the lowest frequency is ``1 / seq_len``); an environment that uses
    its block up starts a new one, as pink-noise-rl's process does.

    Args:
        beta: the spectrum's exponent β ≥ 0.
        n_envs: the number of environments (sequences).
        action_dim: the dimensions of each value.
        seq_len: the length of one block, ≥ 2.
        seed: an integer or a :class:`numpy.random.SeedSequence`.
    """

    def __init__(
        self,
        beta: float,
        n_envs: int,
        action_dim: int,
        seq_len: int = DEFAULT_SEQ_LEN,
        seed: int | np.random.SeedSequence | None = None,
    ) -> None:
        self.beta = check_color(beta)
        for name, value, low in (("n_envs", n_envs, 1), ("action_dim", action_dim, 1)):
            if isinstance(value, bool) or not (
                isinstance(value, int | np.integer) and value >= low
            ):
                raise HtspgError(f"ColoredNoise: {name}={value!r} must be an integer >= {low}")
        if isinstance(seq_len, bool) or not (
            isinstance(seq_len, int | np.integer) and seq_len >= 2
        ):
            raise HtspgError(
                f"ColoredNoise: seq_len={seq_len!r} must be an integer >= 2 (the episode length)"
            )
        self.n_envs, self.action_dim, self.seq_len = int(n_envs), int(action_dim), int(seq_len)
        sequence = (
            seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        )
        self._generators = [np.random.Generator(np.random.PCG64(s)) for s in sequence.spawn(n_envs)]
        self._std = marginal_std(self.beta, self.seq_len)
        self._blocks = np.empty((self.n_envs, self.action_dim, self.seq_len))
        self._index = np.zeros(self.n_envs, dtype=np.int64)
        # each environment's generator state just before it drew its current block
        self._drawn_from: list[dict[str, Any]] = [{} for _ in range(self.n_envs)]
        self.reset()

    def _draw(self, env: int) -> None:
        generator = self._generators[env]
        self._drawn_from[env] = generator.bit_generator.state
        block = powerlaw_psd_gaussian(
            self.beta, (self.action_dim, self.seq_len), random_state=generator
        )
        self._blocks[env] = block / self._std
        self._index[env] = 0

    def reset(self, env_indices: Iterable[int] | NDArray[np.integer] | None = None) -> None:
        """Start new sequences for ``env_indices`` (every environment if ``None``)."""
        indices = range(self.n_envs) if env_indices is None else np.asarray(env_indices).ravel()
        for env in indices:
            env = int(env)
            if not 0 <= env < self.n_envs:
                raise HtspgError(
                    f"ColoredNoise.reset: environment {env} out of range (n_envs={self.n_envs})"
                )
            self._draw(env)

    def sample(self) -> NDArray[np.float64]:
        """The next value of every sequence, ``[n_envs, action_dim]`` standard normals."""
        for env in np.flatnonzero(self._index >= self.seq_len):
            self._draw(int(env))
        values = self._blocks[np.arange(self.n_envs), :, self._index]
        self._index += 1
        return values

    def state(self) -> dict[str, Any]:
        """Everything that determines the continuation, as plain Python values: each
        environment's generator state before its current block, and its position in it."""
        return {
            "beta": self.beta,
            "n_envs": self.n_envs,
            "action_dim": self.action_dim,
            "seq_len": self.seq_len,
            "drawn_from": [dict(s) for s in self._drawn_from],
            "index": [int(i) for i in self._index],
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Continue exactly where :meth:`state` was taken (the blocks are drawn again)."""
        shape = (self.beta, self.n_envs, self.action_dim, self.seq_len)
        saved = (state["beta"], state["n_envs"], state["action_dim"], state["seq_len"])
        if tuple(float(v) for v in saved) != tuple(float(v) for v in shape):
            raise HtspgError(
                f"ColoredNoise.set_state: a state of (beta, n_envs, action_dim, seq_len)={saved} "
                f"does not fit this process's {shape}; build it with ColoredNoise.from_state"
            )
        for env, (drawn_from, index) in enumerate(
            zip(state["drawn_from"], state["index"], strict=True)
        ):
            self._generators[env].bit_generator.state = drawn_from
            self._draw(env)
            self._index[env] = int(index)

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> ColoredNoise:
        """A process continuing from ``state``."""
        process = cls(state["beta"], state["n_envs"], state["action_dim"], state["seq_len"])
        process.set_state(state)
        return process


def gaussian_copula(z: NDArray[np.float64], marginal: Any | None) -> NDArray[np.float64]:
    """``F⁻¹(Φ(z))``: standard normals ``z`` mapped to the continuous distribution
    ``marginal`` (a frozen ``scipy.stats`` distribution; ``None`` or a standard normal leaves
    ``z`` as it is).

    Upper values go through the survival functions (``F̄⁻¹(Φ̄(z))``), so that neither tail
    loses precision to ``Φ(z)`` rounding to 1.
    """
    z = np.asarray(z, dtype=np.float64)
    if marginal is None or _is_standard_normal(marginal):
        return z
    upper = z > 0
    out = np.empty_like(z)
    out[~upper] = marginal.ppf(ndtr(z[~upper]))
    out[upper] = marginal.isf(ndtr(-z[upper]))
    return out


def _is_standard_normal(marginal: Any) -> bool:
    dist = getattr(marginal, "dist", None)
    kwds = getattr(marginal, "kwds", {})
    return (
        getattr(dist, "name", None) == "norm"
        and not getattr(marginal, "args", ())
        and float(kwds.get("loc", 0.0)) == 0.0
        and float(kwds.get("scale", 1.0)) == 1.0
    )


__all__ = ["DEFAULT_SEQ_LEN", "ColoredNoise", "check_color", "gaussian_copula", "marginal_std"]
