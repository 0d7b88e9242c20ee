"""Advantage estimates for the trust-region baselines (docs/design.md §4 ``trpo``, ``logo``),
and the learned state-value baseline of HT-SPG's and RPG's ``+ baseline`` variant.

Generalized advantage estimation (Schulman et al. 2016) over trajectories laid out one after
another, and a value network V_w(s) fitted to the GAE returns by L-BFGS with an L2 penalty,
as LOGO's TRPO does (25 iterations, penalty 1e-3 ‖w‖²). The value network is an
:class:`~htspg.policies.MLPLocation` with one output, so its weights are one flat array per
seed, like θ, and live in the algorithm's checkpointed state.

:class:`StateBaseline` fits the same network to eq. 9's random-horizon returns and hands the
estimator b(s) = V_w(s) (docs/design.md §3, "A learned baseline").
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.optimize
import scipy.signal
import torch
from numpy.typing import NDArray

from htspg.policies import ScalarMLP
from htspg.rollout import Batch

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]


def gae(
    reward: Array, value: Array, lengths: IntArray, gamma: float, lam: float
) -> tuple[Array, Array]:
    """GAE advantages and returns of consecutive trajectories of the given ``lengths``.

    ``A_t = Σ_l (γλ)^l δ_{t+l}`` with ``δ_t = r_t + γ V(s_{t+1}) − V(s_t)`` inside a
    trajectory; after its last step the value is 0, whether it terminated or reached its
    horizon (as in LOGO's code: the batch keeps no observation past the last step). The
    returns ``A_t + V(s_t)`` are the value network's regression targets.
    """
    if int(np.sum(lengths)) != len(reward) or len(value) != len(reward):
        raise ValueError("reward, value and lengths do not describe the same steps")
    advantage = np.empty_like(reward)
    start = 0
    for n in lengths:
        stop = start + int(n)
        v = value[start:stop]
        next_value = np.append(v[1:], 0.0)
        delta = reward[start:stop] + gamma * next_value - v
        # A_t = δ_t + γλ A_{t+1}: a first-order recursive filter run backwards in time.
        advantage[start:stop] = scipy.signal.lfilter([1.0], [1.0, -gamma * lam], delta[::-1])[::-1]
        start = stop
    return advantage, advantage + value


def standardize(values: Array) -> Array:
    """Zero mean, unit standard deviation; all zeros when the values are constant (a sparse
    reward that paid nothing in the batch gives no direction, not a division by zero)."""
    std = values.std()
    if not std > 0:
        return np.zeros_like(values)
    return (values - values.mean()) / std


class ValueFunction(ScalarMLP):
    """V_w(s) = MLP(s) (tanh hidden layers), fitted by L-BFGS to regression targets."""

    def __init__(self, obs_dim: int, hidden: tuple[int, ...] = (64, 64)) -> None:
        super().__init__(obs_dim, hidden)

    def predict(self, params: Array, obs: Array) -> Array:
        """V_w(s) for each row of ``obs``."""
        with torch.no_grad():
            return self.output(torch.from_numpy(params), torch.from_numpy(obs)).numpy()

    def fit(
        self,
        params: Array,
        obs: Array,
        target: Array,
        iterations: int = 25,
        l2: float = 1e-3,
    ) -> Array:
        """Minimize ``mean (V_w(s) − target)² + l2 ‖w‖²`` from ``params`` by L-BFGS."""
        obs_t, target_t = torch.from_numpy(obs), torch.from_numpy(target)

        def loss_and_grad(w: Array) -> tuple[float, Array]:
            w_t = torch.from_numpy(w).requires_grad_(True)
            loss = (self.output(w_t, obs_t) - target_t).pow(2).mean() + l2 * w_t.pow(2).sum()
            (grad,) = torch.autograd.grad(loss, w_t)
            return float(loss.detach()), grad.numpy().astype(np.float64)

        result = scipy.optimize.minimize(
            loss_and_grad,
            np.array(params, dtype=np.float64),
            jac=True,
            method="L-BFGS-B",
            options={"maxiter": iterations},
        )
        return np.asarray(result.x, dtype=np.float64)


def random_horizon_returns(batch: Batch, gamma: float) -> Array:
    """``Σ_{t' ≥ t} γ^{(t'−t)/2} r_{t'}`` within each trajectory, at every step: the return
    from step t under eq. 9's random horizon. Given s_t (and T ≥ t) the remaining horizon is
    again Geom(1 − γ^½), so its mean is V(s_t) = E Σ_j γ^j r_{t+j}: the baseline's target."""
    return batch.reward_to_go(np.sqrt(gamma)) / np.sqrt(gamma) ** batch.t.astype(np.float64)


class StateBaseline:
    """b(s) = V_w(s), one value network per seed, for eq. 9's reward-to-go.

    Its weights are the algorithm's state key ``baseline`` (``[S, P]``; ``[S, 0]`` until the
    first iteration draws them from each seed's training stream, as the network's size
    depends on the task). The weights an iteration uses were fitted on earlier iterations'
    batches only (:meth:`fit` runs after the gradient), so b never depends on the actions it
    is subtracted against, and the estimate stays unbiased.
    """

    def __init__(self, obs_dim: int, hidden: tuple[int, ...]) -> None:
        self.value = ValueFunction(obs_dim, hidden)

    def ensure(self, weights: Array, rngs: list[np.random.Generator]) -> Array:
        """``weights``, or, before the first iteration (no columns yet), fresh ones from
        each seed's generator."""
        if weights.shape[1]:
            return weights
        return np.stack([self.value.initial_params(rng) for rng in rngs])

    def values(self, weights: Array, batch: Batch) -> Array:
        """b(s_t) at every step of ``batch``, each seed's steps under its own weights."""
        out = np.empty(batch.env_steps)
        for s, steps in enumerate(batch.seed_slices()):
            out[steps] = self.value.predict(weights[s], batch.obs[steps])
        return out

    def bind(self, weights: Array) -> Callable[[Batch], Array]:
        """b(s_t) of a batch under ``weights``, fixed for an iteration (before any of its
        batches is drawn), as :meth:`htspg.algorithms.Sampler.gradient` takes it."""
        return lambda batch: self.values(weights, batch)

    def fit(self, weights: Array, batch: Batch, gamma: float) -> Array:
        """Each seed's weights refitted (from the current ones, L-BFGS as :meth:`ValueFunction.fit`)
        to its steps' :func:`random_horizon_returns`: the baseline of the next iteration."""
        target = random_horizon_returns(batch, gamma)
        fitted = weights.copy()
        for s, steps in enumerate(batch.seed_slices()):
            if steps.stop > steps.start:
                fitted[s] = self.value.fit(weights[s], batch.obs[steps], target[steps])
        return fitted
