"""Behaviour cloning: a warm start of a policy from demonstrations (HT-SPG with demonstrations).

The policy's parameters are moved to maximize the mean log-likelihood of the demonstrated
actions, ``(1/N) Σ log π_θ(a_i | s_i)``, by full-batch Adam from the given initial
parameters. Full batches and no sampling make the fit a deterministic function of θ0 and the
demonstrations, so a seed's warm start depends on that seed's θ0 alone. The actions are those
the environment received (clipped to [-1, 1], Hopper's action bounds), as LOGO's discriminator
sees them.

Two modes (docs/design.md §4, "HT-SPG with demonstrations"): a fixed number of Adam steps
on every demonstration step (the default), or fitted to convergence: the last episodes are
held out whole, Adam runs on the others until the held-out log-likelihood has not improved
for ``patience`` steps (at most ``steps``), and the parameters with the best held-out
log-likelihood are kept. Episodes, not steps, are held out because the steps of one episode
are nearly copies of their neighbours: a held-out step would be predicted by its neighbour in
the fit, and the held-out score would only repeat the training score.

The held-out score of such a fit is optimistic: its episodes chose the step kept. The honest
one, :func:`unseen_quality`, re-runs the same rule with the last fitted episode left out too
and scores that episode, which neither moved the parameters nor chose the step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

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
    return _log_likelihood(policy, theta, obs, action)


def behaviour_clone(
    policy: Policy, theta0: Array, demos: Demonstrations, steps: int = 300, lr: float = 1e-3
) -> Array:
    """``theta0`` after ``steps`` full-batch Adam steps on the demonstrations' log-likelihood."""
    return clone(policy, theta0, demos, steps, lr=lr).theta


@dataclass(frozen=True)
class FitQuality:
    """How well parameters fit a set of demonstration steps."""

    episodes: list[int]
    """the demonstration episodes of the set (0-based, in the file's order)"""
    steps: int
    """their steps"""
    log_likelihood: float
    """mean log π_θ(a|s) of the clipped demonstrated actions"""
    mse: float
    """mean squared difference between the location μ_θ(s) and the clipped demonstrated
    action, over steps and action entries"""


@dataclass(frozen=True)
class CloneFit:
    """A behaviour-cloning fit: the parameters kept and how the fit went (``bc.json``)."""

    theta: Array
    """the warm-start parameters"""
    steps_run: int
    """Adam steps taken"""
    best_step: int
    """the step whose parameters were kept (the last one without a held-out set)"""
    train: FitQuality
    """the fit on the steps Adam saw"""
    holdout: FitQuality | None
    """the fit on the held-out episodes, which chose the step kept (None: nothing held
    out)"""
    unseen: FitQuality | None = None
    """:func:`unseen_quality`: the rule's score on an episode that chose nothing (None: not
    measured, or too few episodes)"""

    def record(self, **settings: Any) -> dict[str, Any]:
        """A JSON-ready record of the fit, ``settings`` first."""
        held = None if self.holdout is None else vars(self.holdout)
        return {
            **settings,
            "steps_run": self.steps_run,
            "best_step": self.best_step,
            "train": vars(self.train),
            "holdout": held,
            "unseen": None if self.unseen is None else vars(self.unseen),
        }

    def with_unseen(self, unseen: FitQuality | None) -> CloneFit:
        """This fit with its :func:`unseen_quality` recorded (its parameters unchanged)."""
        return replace(self, unseen=unseen)


def clone(
    policy: Policy,
    theta0: Array,
    demos: Demonstrations,
    steps: int,
    holdout: float = 0.0,
    patience: int = 100,
    lr: float = 1e-3,
) -> CloneFit:
    """Behaviour-clone ``theta0``: ``steps`` Adam steps on every demonstration step
    (``holdout = 0``), or, with ``holdout`` > 0, on all but the last ``round(holdout × E)``
    of the E episodes (at least one, never all), stopped when the held-out log-likelihood
    has not improved for ``patience`` steps or after ``steps``, keeping its best parameters."""
    obs, action = _tensors(policy, demos)
    episode = np.repeat(np.arange(demos.episodes), demos.episode_length)
    held_out = held_out_episodes(demos.episodes, holdout)
    fit_rows = torch.from_numpy(~np.isin(episode, held_out))
    train_set, held_set = (obs, action), None  # the fixed mode fits every step
    if held_out:
        train_set = (obs[fit_rows], action[fit_rows])
        held_set = (obs[~fit_rows], action[~fit_rows])
    theta, steps_run, best_step = _adam_fit(
        policy, theta0, train_set, held_set, steps, patience, lr
    )
    if not np.all(np.isfinite(theta)):
        raise HtspgError("behaviour cloning diverged; lower --bc-steps or raise --sigma")
    all_episodes = list(range(demos.episodes))
    train = _quality(policy, theta, *train_set, [e for e in all_episodes if e not in held_out])
    held = None if held_set is None else _quality(policy, theta, *held_set, held_out)
    return CloneFit(theta, steps_run, best_step, train, held)


def unseen_quality(
    policy: Policy,
    theta0: Array,
    demos: Demonstrations,
    steps: int,
    holdout: float,
    patience: int = 100,
    lr: float = 1e-3,
) -> FitQuality | None:
    """An honest held-out score of :func:`clone`'s converged fit (``holdout`` > 0): the same
    rule — Adam from ``theta0``, stopped on the same held-out episodes with the same
    ``patience`` and cap — fitted without the last of its fitted episodes, then scored on that
    episode, which neither moved the parameters nor chose the step kept. It measures the rule
    on an unseen episode (with one episode fewer to fit), not the parameters :func:`clone`
    keeps, which no episode of the file can score without bias. None without a held-out set
    or with fewer than two fitted episodes."""
    held_out = held_out_episodes(demos.episodes, holdout)
    fitted = [e for e in range(demos.episodes) if e not in held_out]
    if not held_out or len(fitted) < 2:
        return None
    unseen_episode = fitted[-1]
    obs, action = _tensors(policy, demos)
    episode = np.repeat(np.arange(demos.episodes), demos.episode_length)
    fit_rows = torch.from_numpy(np.isin(episode, fitted[:-1]))
    held_rows = torch.from_numpy(np.isin(episode, held_out))
    unseen_rows = torch.from_numpy(episode == unseen_episode)
    theta, _, _ = _adam_fit(
        policy,
        theta0,
        (obs[fit_rows], action[fit_rows]),
        (obs[held_rows], action[held_rows]),
        steps,
        patience,
        lr,
    )
    if not np.all(np.isfinite(theta)):
        raise HtspgError("behaviour cloning diverged; lower --bc-steps or raise --sigma")
    return _quality(policy, theta, obs[unseen_rows], action[unseen_rows], [unseen_episode])


def held_out_episodes(episodes: int, holdout: float) -> list[int]:
    """The episodes held out for a fraction ``holdout``: the last ``round(holdout × E)``, at
    least one and at most E − 1 (none for ``holdout = 0``). The same split for every seed,
    and no random draw, so the seeds' streams are untouched."""
    if holdout <= 0:
        return []
    if episodes < 2:
        raise HtspgError(
            f"bc_holdout={holdout} needs at least 2 demonstration episodes (one to fit, one "
            f"to hold out); these have {episodes}"
        )
    count = min(max(1, round(holdout * episodes)), episodes - 1)
    return list(range(episodes - count, episodes))


def _adam_fit(
    policy: Policy,
    theta0: Array,
    train: tuple[torch.Tensor, torch.Tensor],
    held: tuple[torch.Tensor, torch.Tensor] | None,
    steps: int,
    patience: int,
    lr: float,
) -> tuple[Array, int, int]:
    """Full-batch Adam on ``train``'s log-likelihood; the parameters kept, the steps run and
    the step kept. Without ``held``: all ``steps`` steps, the last parameters. With it: the
    parameters (θ0 included, as step 0) of the best held-out log-likelihood, stopping once
    ``patience`` steps have not improved on it."""
    obs, action = train
    theta = torch.tensor(theta0, dtype=torch.float64, requires_grad=True)
    optimizer = torch.optim.Adam([theta], lr=lr)
    rows = np.zeros(len(obs), dtype=np.int64)
    best_theta, best_step, best = np.array(theta0, dtype=np.float64), 0, -math.inf
    if held is not None:
        best = _log_likelihood(policy, best_theta, *held)
    step = 0
    for step in range(1, steps + 1):
        optimizer.zero_grad()
        loss = -policy.log_prob(theta[None], obs, action, rows).mean()
        loss.backward()  # type: ignore[no-untyped-call]
        optimizer.step()
        if held is None:
            continue
        current = theta.detach().numpy().copy()
        score = _log_likelihood(policy, current, *held)
        if score > best:
            best_theta, best_step, best = current, step, score
        elif step - best_step >= patience:
            break
    if held is None:
        return theta.detach().numpy().copy(), steps, steps
    return best_theta, step, best_step


def _log_likelihood(
    policy: Policy, theta: Array, obs: torch.Tensor, action: torch.Tensor
) -> float:
    with torch.no_grad():
        rows = np.zeros(len(obs), dtype=np.int64)
        return float(policy.log_prob(torch.from_numpy(theta)[None], obs, action, rows).mean())


def _quality(
    policy: Policy, theta: Array, obs: torch.Tensor, action: torch.Tensor, episodes: list[int]
) -> FitQuality:
    rows = np.zeros(len(obs), dtype=np.int64)
    mean = policy.numpy_mean_action(theta[None], obs.numpy(), rows)
    return FitQuality(
        episodes=episodes,
        steps=len(obs),
        log_likelihood=_log_likelihood(policy, theta, obs, action),
        mse=float(np.mean((mean - action.numpy()) ** 2)),
    )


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
