"""Policies π_θ(a|s): a family (docs/design.md §2) around a location μ_θ(s), with a scale σ.

Parameters of every seed are one flat vector, stacked as ``theta[S, d]``: seeds are an array
axis. A location maps ``(theta, obs, seed_index)`` to ``μ`` for each observation row, where
``seed_index[i]`` says which seed's parameters row ``i`` uses. The rollout calls the numpy
form step by step; the estimator calls the torch form once per batch.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray

from htspg.distributions import Family
from htspg.errors import HtspgError

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]
#: ``(obs, seed_index) -> μ`` with parameters already bound
NumpyLocation = Callable[[Array, IntArray], Array]
#: ``(obs, seed_index, ε) -> a`` with parameters already bound
NumpyActor = Callable[[Array, IntArray, Array], Array]


class Location(ABC):
    """A location function μ_θ(s) with a flat parameter vector of length ``num_params``."""

    obs_dim: int
    act_dim: int
    num_params: int

    @abstractmethod
    def initial_params(self, rng: np.random.Generator) -> Array:
        """Initial parameters of one seed, drawn from ``rng`` when random."""

    @abstractmethod
    def torch_location(
        self, theta: torch.Tensor, obs: torch.Tensor, seed: IntArray
    ) -> torch.Tensor:
        """μ for each row of ``obs`` ``[n, obs_dim]`` under ``theta[seed[i]]``: ``[n, act_dim]``."""

    def numpy_location(self, theta: Array) -> NumpyLocation:
        """:meth:`torch_location` without gradients, on numpy arrays, with ``theta`` bound.

        The rollout calls the returned function at every step, so a location may precompute
        from ``theta`` whatever makes that call cheap.
        """
        theta_t = torch.from_numpy(np.ascontiguousarray(theta))

        def location(obs: Array, seed: IntArray) -> Array:
            with torch.no_grad():
                return self.torch_location(theta_t, torch.from_numpy(obs), seed).numpy()

        return location


class LinearLocation(Location):
    """μ = θᵀ φ(s) with φ(s) = [s, 1] (the paper's Gaussian and Cauchy policies); θ0 = 0."""

    def __init__(self, obs_dim: int, act_dim: int) -> None:
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.num_params = (obs_dim + 1) * act_dim

    def initial_params(self, rng: np.random.Generator) -> Array:
        """θ0 = 0: the paper starts from a policy centred on the zero action."""
        return np.zeros(self.num_params)

    def torch_location(
        self, theta: torch.Tensor, obs: torch.Tensor, seed: IntArray
    ) -> torch.Tensor:
        """θ[seed]ᵀ [s, 1]."""
        w = theta[torch.from_numpy(seed)].view(-1, self.act_dim, self.obs_dim + 1)
        return torch.einsum("nad,nd->na", w[..., :-1], obs) + w[..., -1]

    def numpy_location(self, theta: Array) -> NumpyLocation:
        """θ[seed]ᵀ [s, 1] in numpy (the rollout's hot path)."""
        w = theta.reshape(len(theta), self.act_dim, self.obs_dim + 1)
        if self.obs_dim == 1 and self.act_dim == 1:
            slope, intercept = w[:, :, 0], w[:, :, 1]
            return lambda obs, seed: slope[seed] * obs + intercept[seed]
        weights, bias = w[..., :-1], w[..., -1]
        return lambda obs, seed: np.einsum("nad,nd->na", weights[seed], obs) + bias[seed]


class MLPLocation(Location):
    """μ = MLP(s): tanh hidden layers (default 64-64), a linear output layer.

    Initialization: uniform ±1/√fan_in (PyTorch's ``nn.Linear`` default) for the hidden layers
    and ±0.01/√fan_in for the output, so that the initial policy is centred near the zero
    action, as the linear policy's θ0 = 0 is.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (64, 64)) -> None:
        if not hidden or any(h <= 0 for h in hidden):
            raise HtspgError(f"hidden layer sizes {hidden} must be positive integers")
        self.obs_dim, self.act_dim, self.hidden = obs_dim, act_dim, tuple(hidden)
        sizes = (obs_dim, *hidden, act_dim)
        self.layers = list(zip(sizes[:-1], sizes[1:], strict=True))
        self.num_params = sum(i * o + o for i, o in self.layers)

    def initial_params(self, rng: np.random.Generator) -> Array:
        """Uniform fan-in initialization, the output layer scaled by 0.01."""
        parts = []
        for k, (fan_in, fan_out) in enumerate(self.layers):
            bound = (0.01 if k == len(self.layers) - 1 else 1.0) / np.sqrt(fan_in)
            parts.append(rng.uniform(-bound, bound, fan_in * fan_out + fan_out))
        return np.concatenate(parts)

    def _forward(self, flat: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        x, offset = obs, 0
        for k, (fan_in, fan_out) in enumerate(self.layers):
            w = flat[offset : offset + fan_in * fan_out].view(fan_in, fan_out)
            offset += fan_in * fan_out
            b = flat[offset : offset + fan_out]
            offset += fan_out
            x = x @ w + b
            if k < len(self.layers) - 1:
                x = torch.tanh(x)
        return x

    def torch_location(
        self, theta: torch.Tensor, obs: torch.Tensor, seed: IntArray
    ) -> torch.Tensor:
        """Each seed's network on its own rows (rows of one seed need not be contiguous)."""
        if len(seed) and (seed == seed[0]).all():
            return self._forward(theta[int(seed[0])], obs)
        out = obs.new_empty((len(obs), self.act_dim))
        pieces = []
        for s in np.unique(seed):
            rows = torch.from_numpy(np.flatnonzero(seed == s))
            pieces.append((rows, self._forward(theta[int(s)], obs[rows])))
        rows = torch.cat([r for r, _ in pieces])
        values = torch.cat([v for _, v in pieces])
        return out.index_copy(0, rows, values)

    def numpy_location(self, theta: Array) -> NumpyLocation:
        """The networks in numpy, weights unpacked once. Each seed's rows go through its own
        network as one block; rows sorted by seed (the rollout's) need no reordering."""
        nets = []
        for flat in theta:
            layers, offset = [], 0
            for fan_in, fan_out in self.layers:
                w = flat[offset : offset + fan_in * fan_out].reshape(fan_in, fan_out)
                offset += fan_in * fan_out
                layers.append((w, flat[offset : offset + fan_out]))
                offset += fan_out
            nets.append(layers)
        last = len(self.layers) - 1

        def forward(layers: list[tuple[Array, Array]], x: Array) -> Array:
            for k, (w, b) in enumerate(layers):
                x = x @ w + b
                if k < last:
                    x = np.tanh(x)
            return x

        def location(obs: Array, seed: IntArray) -> Array:
            out = np.empty((len(obs), self.act_dim))
            if len(seed) > 1 and (seed[1:] < seed[:-1]).any():
                # Rows not sorted by seed (not the rollout's case): sort, evaluate, put back.
                order = np.argsort(seed, kind="stable")
                out[order] = location(obs[order], seed[order])
                return out
            bounds = np.searchsorted(seed, np.arange(len(nets) + 1))
            for s in range(len(nets)):
                lo, hi = bounds[s], bounds[s + 1]
                if hi > lo:
                    out[lo:hi] = forward(nets[s], obs[lo:hi])
            return out

        return location


#: standardized observations are clipped to ±this (Stable-Baselines3's VecNormalize default)
NORMALIZED_CLIP = 10.0
#: added to the variance under the square root (VecNormalize's ε)
NORMALIZED_EPS = 1e-8


class ScalarMLP:
    """One number per row, ``MLP(x)``: an :class:`MLPLocation` with one output whose weights
    are one flat array (one row per seed in an algorithm's checkpointed state), shared by the
    value network of :mod:`htspg.advantages` and LOGO's discriminator."""

    def __init__(self, input_dim: int, hidden: tuple[int, ...]) -> None:
        self.network = MLPLocation(input_dim, 1, hidden)
        self.input_dim = input_dim
        self.num_params = self.network.num_params

    def initial_params(self, rng: np.random.Generator) -> Array:
        """Fan-in uniform weights, the output layer scaled by 0.01 (an output near 0 at the
        start)."""
        return self.network.initial_params(rng)

    def output(self, params: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """The network's output ``[N]`` for the rows ``x`` ``[N, input_dim]`` under ``params``."""
        rows = np.zeros(len(x), dtype=np.int64)
        return self.network.torch_location(params[None], x, rows)[:, 0]


class NormalizedLocation(Location):
    """μ_θ(s) = inner(clip((s − m)/√(v + ε), ±10)): another location on observations
    standardized by running statistics (the ``obs_norm`` option, docs/design.md §2).

    The statistics of each seed — the mean m, the variance v (one per observation entry) and
    the count n of observations merged so far — are the last ``2·obs_dim + 1`` entries of
    its parameters, so they are checkpointed, written to summary.json and evaluated with θ.
    They are not learned: the location reads them detached, so their gradient is 0 and every
    update rule leaves them where they are; :meth:`observe` merges new observations into
    them. Before any observation m = 0, v = 1, n = 0.
    """

    def __init__(self, inner: Location) -> None:
        self.inner = inner
        self.obs_dim, self.act_dim = inner.obs_dim, inner.act_dim
        self.num_params = inner.num_params + 2 * inner.obs_dim + 1

    def initial_params(self, rng: np.random.Generator) -> Array:
        """The inner location's (drawn from ``rng`` as without normalization), m = 0, v = 1,
        n = 0."""
        d = self.obs_dim
        return np.concatenate([self.inner.initial_params(rng), np.zeros(d), np.ones(d), [0.0]])

    def statistics(self, theta: Array) -> tuple[Array, Array, Array]:
        """Each seed's mean ``[S, obs_dim]``, variance ``[S, obs_dim]`` and count ``[S]``."""
        n, d = self.inner.num_params, self.obs_dim
        return theta[:, n : n + d], theta[:, n + d : n + 2 * d], theta[:, n + 2 * d]

    def torch_location(
        self, theta: torch.Tensor, obs: torch.Tensor, seed: IntArray
    ) -> torch.Tensor:
        """The inner location on the standardized rows; the statistics are detached."""
        n, d = self.inner.num_params, self.obs_dim
        index = torch.from_numpy(seed)
        stats = theta[:, n:].detach()[index]
        x = (obs - stats[:, :d]) / torch.sqrt(stats[:, d : 2 * d] + NORMALIZED_EPS)
        x = x.clamp(-NORMALIZED_CLIP, NORMALIZED_CLIP)
        return self.inner.torch_location(theta[:, :n], x, seed)

    def numpy_location(self, theta: Array) -> NumpyLocation:
        """The inner location's numpy form on the standardized rows."""
        inner = self.inner.numpy_location(theta[:, : self.inner.num_params])
        mean, var, _ = self.statistics(theta)
        scale = np.sqrt(var + NORMALIZED_EPS)
        return lambda obs, seed: inner(
            np.clip((obs - mean[seed]) / scale[seed], -NORMALIZED_CLIP, NORMALIZED_CLIP), seed
        )

    def observe(self, theta: Array, obs: Array, seed: IntArray) -> Array:
        """``theta`` with each seed's statistics merged with its rows of ``obs`` (Chan et al.'s
        parallel form of Welford's update, exact for any split of the data into batches)."""
        out = theta.copy()
        mean, var, count = (np.array(x, dtype=np.float64) for x in self.statistics(theta))
        for s in range(len(theta)):
            rows = obs[seed == s]
            if not len(rows):
                continue
            k = len(rows)
            delta = rows.mean(0) - mean[s]
            total = count[s] + k
            m2 = var[s] * count[s] + rows.var(0) * k + delta**2 * count[s] * k / total
            mean[s], var[s], count[s] = mean[s] + delta * k / total, m2 / total, total
        n, d = self.inner.num_params, self.obs_dim
        out[:, n : n + d], out[:, n + d : n + 2 * d], out[:, n + 2 * d] = mean, var, count
        return out


@dataclass
class Policy:
    """π_θ(a|s) = family(location μ_θ(s), scale σ).

    With ``learn_scale`` the last ``act_dim`` entries of θ are log σ, learned with the rest;
    otherwise σ stays at ``sigma``. Actions are ``μ + σ ε`` with ``ε`` from the family's
    standard form; they are clipped only when sent to the environment.
    """

    family: Family
    location: Location
    sigma: float
    learn_scale: bool = False

    def __post_init__(self) -> None:
        if not (np.isfinite(self.sigma) and self.sigma > 0):
            raise HtspgError(f"sigma={self.sigma} must be a finite number > 0")

    @property
    def act_dim(self) -> int:
        """Length of an action vector."""
        return self.location.act_dim

    @property
    def num_params(self) -> int:
        """Length of θ for one seed."""
        return self.location.num_params + (self.act_dim if self.learn_scale else 0)

    def initial_params(self, rng: np.random.Generator) -> Array:
        """θ0 of one seed."""
        theta = self.location.initial_params(rng)
        if self.learn_scale:
            theta = np.concatenate([theta, np.full(self.act_dim, np.log(self.sigma))])
        return theta

    def _split(self, theta):  # type: ignore[no-untyped-def]
        n = self.location.num_params
        return theta[:, :n], (theta[:, n:] if self.learn_scale else None)

    def observe(self, theta: Array, obs: Array, seed: IntArray) -> Array:
        """``theta[S, d]`` with the observation statistics of a standardizing location merged
        with ``obs`` (row ``i`` of seed ``seed[i]``); unchanged for any other location."""
        if not isinstance(self.location, NormalizedLocation):
            return theta
        n = self.location.num_params
        out = theta.copy()
        out[:, :n] = self.location.observe(theta[:, :n], obs, seed)
        return out

    def learned_params(self, theta: Array) -> Array:
        """``theta[S, d]`` without a standardizing location's statistics (what updates move)."""
        if not isinstance(self.location, NormalizedLocation):
            return theta
        inner, n = self.location.inner.num_params, self.location.num_params
        return np.concatenate([theta[:, :inner], theta[:, n:]], axis=1)

    def numpy_scale(self, theta: Array) -> Array:
        """σ of every seed, ``[S, act_dim]``."""
        _, log_scale = self._split(theta)
        if log_scale is None:
            return np.full((len(theta), self.act_dim), self.sigma)
        return np.exp(log_scale)

    def numpy_actor(self, theta: Array) -> NumpyActor:
        """``(obs, seed, ε) -> μ_θ(s) + σ ε``: unclipped actions for standardized noise ``ε``."""
        loc_params, log_scale = self._split(theta)
        location = self.location.numpy_location(loc_params)
        if log_scale is None:
            sigma = self.sigma
            return lambda obs, seed, noise: location(obs, seed) + sigma * noise
        scale = np.exp(log_scale)
        return lambda obs, seed, noise: location(obs, seed) + scale[seed] * noise

    def numpy_mean_action(self, theta: Array, obs: Array, seed: IntArray) -> Array:
        """The location μ_θ(s) (the deterministic action)."""
        loc_params, _ = self._split(theta)
        return self.location.numpy_location(loc_params)(obs, seed)

    def distribution(
        self, theta: torch.Tensor, obs: torch.Tensor, seed: IntArray
    ) -> torch.distributions.Distribution:
        """π_θ(·|s) for each row, as a torch distribution with batch shape ``[n, act_dim]``."""
        loc_params, log_scale = self._split(theta)
        mu = self.location.torch_location(loc_params, obs, seed)
        if log_scale is None:
            scale = torch.full_like(mu, self.sigma)
        else:
            scale = torch.exp(log_scale)[torch.from_numpy(seed)]
        return self.family.distribution(mu, scale)

    def log_prob(
        self, theta: torch.Tensor, obs: torch.Tensor, action: torch.Tensor, seed: IntArray
    ) -> torch.Tensor:
        """log π_θ(a|s) per row, summed over action dimensions."""
        return self.distribution(theta, obs, seed).log_prob(action).sum(-1)


def make_location(
    kind: str, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (64, 64)
) -> Location:
    """A location function by name: ``linear`` or ``mlp``."""
    if kind == "linear":
        return LinearLocation(obs_dim, act_dim)
    if kind == "mlp":
        return MLPLocation(obs_dim, act_dim, hidden)
    raise HtspgError(f"unknown location {kind!r}; allowed: linear, mlp")
