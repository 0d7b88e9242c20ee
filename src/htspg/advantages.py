"""Advantage estimates for the trust-region baselines (docs/design.md §4 ``trpo``, ``logo``).

Generalized advantage estimation (Schulman et al. 2016) over trajectories laid out one after
another, and a value network V_w(s) fitted to the GAE returns by L-BFGS with an L2 penalty,
as LOGO's TRPO does (25 iterations, penalty 1e-3 ‖w‖²). The value network is an
:class:`~htspg.policies.MLPLocation` with one output, so its weights are one flat array per
seed, like θ, and live in the algorithm's checkpointed state.
"""

from __future__ import annotations

import numpy as np
import scipy.optimize
import scipy.signal
import torch
from numpy.typing import NDArray

from htspg.policies import MLPLocation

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


class ValueFunction:
    """V_w(s) = MLP(s) (tanh hidden layers), fitted by L-BFGS to regression targets."""

    def __init__(self, obs_dim: int, hidden: tuple[int, ...] = (64, 64)) -> None:
        self.network = MLPLocation(obs_dim, 1, hidden)
        self.num_params = self.network.num_params

    def initial_params(self, rng: np.random.Generator) -> Array:
        """Fan-in uniform weights, the output layer scaled by 0.01 (V ≈ 0 at the start)."""
        return self.network.initial_params(rng)

    def _forward(self, params: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        rows = np.zeros(len(obs), dtype=np.int64)
        return self.network.torch_location(params[None], obs, rows)[:, 0]

    def predict(self, params: Array, obs: Array) -> Array:
        """V_w(s) for each row of ``obs``."""
        with torch.no_grad():
            return self._forward(torch.from_numpy(params), torch.from_numpy(obs)).numpy()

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
            loss = (self._forward(w_t, obs_t) - target_t).pow(2).mean() + l2 * w_t.pow(2).sum()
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
