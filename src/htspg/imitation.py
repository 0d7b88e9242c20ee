"""Behaviour cloning: a warm start of a policy from demonstrations (HT-SPG with demonstrations).

The policy's parameters are moved to maximize the mean log-likelihood of the demonstrated
actions, ``(1/N) Σ log π_θ(a_i | s_i)``, by full-batch Adam from the given initial
parameters. Full batches and no sampling make the fit a deterministic function of θ0 and the
demonstrations, so a seed's warm start depends on that seed's θ0 alone. The actions are those
the environment received (clipped to [-1, 1], Hopper's action bounds), as LOGO's discriminator
sees them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from numpy.typing import NDArray

from htspg.demos import DEFAULT_PATH, Demonstrations
from htspg.errors import HtspgError
from htspg.policies import Policy

Array = NDArray[np.float64]


def load_demonstrations(path: str | Path = "") -> Demonstrations:
    """The demonstrations at ``path`` (empty: the packaged Sparse Hopper demonstrations)."""
    return Demonstrations.load(path or DEFAULT_PATH)


def demo_log_likelihood(policy: Policy, theta: Array, demos: Demonstrations) -> float:
    """Mean log-likelihood of the demonstrations' clipped actions under ``theta[d]``."""
    obs, action = _tensors(policy, demos)
    with torch.no_grad():
        rows = np.zeros(len(obs), dtype=np.int64)
        return float(policy.log_prob(torch.from_numpy(theta)[None], obs, action, rows).mean())


def behaviour_clone(
    policy: Policy, theta0: Array, demos: Demonstrations, steps: int = 300, lr: float = 1e-3
) -> Array:
    """``theta0`` after ``steps`` full-batch Adam steps on the demonstrations' log-likelihood."""
    obs, action = _tensors(policy, demos)
    theta = torch.tensor(theta0, dtype=torch.float64, requires_grad=True)
    optimizer = torch.optim.Adam([theta], lr=lr)
    rows = np.zeros(len(obs), dtype=np.int64)
    for _ in range(steps):
        optimizer.zero_grad()
        loss = -policy.log_prob(theta[None], obs, action, rows).mean()
        loss.backward()  # type: ignore[no-untyped-call]
        optimizer.step()
    out = theta.detach().numpy().copy()
    if not np.all(np.isfinite(out)):
        raise HtspgError("behaviour cloning diverged; lower --bc-steps or raise --sigma")
    return out


def _tensors(policy: Policy, demos: Demonstrations) -> tuple[torch.Tensor, torch.Tensor]:
    if demos.action.shape[1] != policy.act_dim:
        raise HtspgError(
            f"demonstrations have actions of {demos.action.shape[1]} entries; the policy "
            f"has {policy.act_dim}"
        )
    action = np.clip(demos.action, -1.0, 1.0)
    return (
        torch.from_numpy(np.ascontiguousarray(demos.obs, dtype=np.float64)),
        torch.from_numpy(np.ascontiguousarray(action, dtype=np.float64)),
    )
