"""LOGO's discriminator D(s, a) and the Adam step that trains it (docs/design.md §4 ``logo``).

D is an MLP (128-128 tanh) with a sigmoid output, trained by binary cross-entropy with the
labels of LOGO's code: the policy's own (s, a) pairs 1, the demonstrations' pairs 0. The
guidance reward ``−log D(s, a)`` is then large where the policy acts like the demonstrator.
The weights are one flat array per seed and Adam's moments are arrays too, so the whole
discriminator lives in an algorithm's checkpointed state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray

from htspg.policies import ScalarMLP

Array = NDArray[np.float64]


@dataclass(frozen=True)
class AdamState:
    """Adam's first and second moments and its step count for one parameter vector."""

    m: Array
    v: Array
    step: int


def adam_step(
    params: Array,
    grad: Array,
    state: AdamState,
    lr: float,
    betas: tuple[float, float] = (0.9, 0.999),
    eps: float = 1e-8,
) -> tuple[Array, AdamState]:
    """One step of Adam (Kingma & Ba 2015, as ``torch.optim.Adam``) descending ``grad``."""
    b1, b2 = betas
    step = state.step + 1
    m = b1 * state.m + (1 - b1) * grad
    v = b2 * state.v + (1 - b2) * grad * grad
    m_hat = m / (1 - b1**step)
    v_hat = v / (1 - b2**step)
    return params - lr * m_hat / (np.sqrt(v_hat) + eps), AdamState(m, v, step)


class Discriminator(ScalarMLP):
    """D(x) = sigmoid(MLP(x)) over concatenated (observation, action) rows; the network's
    output is D's logit (near 0 at the start, so D ≈ ½)."""

    def __init__(self, input_dim: int, hidden: tuple[int, ...] = (128, 128)) -> None:
        super().__init__(input_dim, hidden)

    def probability(self, params: Array, x: Array) -> Array:
        """D(x) for each row."""
        with torch.no_grad():
            return torch.sigmoid(self.output(torch.from_numpy(params), torch.from_numpy(x))).numpy()

    def guidance_reward(self, params: Array, x: Array) -> Array:
        """``−log D(x)``: LOGO's reward for acting like the demonstrations."""
        with torch.no_grad():
            logit = self.output(torch.from_numpy(params), torch.from_numpy(x))
            return torch.nn.functional.softplus(-logit).numpy()

    def loss_and_grad(self, params: Array, policy_x: Array, demo_x: Array) -> tuple[float, Array]:
        """``BCE(D(policy), 1) + BCE(D(demos), 0)`` (each a mean over its rows) and its
        gradient."""
        w = torch.from_numpy(params).requires_grad_(True)
        bce = torch.nn.functional.binary_cross_entropy_with_logits
        policy_logit = self.output(w, torch.from_numpy(policy_x))
        demo_logit = self.output(w, torch.from_numpy(demo_x))
        loss = bce(policy_logit, torch.ones_like(policy_logit)) + bce(
            demo_logit, torch.zeros_like(demo_logit)
        )
        (grad,) = torch.autograd.grad(loss, w)
        return float(loss.detach()), grad.numpy().astype(np.float64)
