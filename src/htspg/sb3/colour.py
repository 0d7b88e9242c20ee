"""Coloured exploration for the heavy-tailed SB3 policies: one 1/f^β sequence per
environment through the family's Gaussian copula, and the callback that restarts it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from torch import Tensor, nn

from htspg.colored_noise import ColoredNoise, check_color, gaussian_copula
from htspg.distributions import Family
from htspg.errors import HtspgError

#: ``location [batch, action_dim] -> ε`` of the same shape, dtype and device
NoiseSource = Callable[[Tensor], Tensor]


class ColoredExploration(nn.Module):
    """The coloured exploration noise of a policy: :class:`htspg.colored_noise.ColoredNoise`
    through the family's Gaussian copula, one sequence per environment.

    The process is made at the first action with as many sequences as the batch has rows (the
    number of environments); a batch of another size starts a new process of that size. Its
    state is the module's extra state, so it travels in the policy's ``state_dict`` and SB3's
    ``save``/``load`` continue the same sequences.

    Args:
        beta: the exponent β > 0 of the power spectrum.
        family: the policy family; each step's ``ε`` has its standard distribution.
        action_dim: the action dimensions.
        seq_len: the length of one block of the process (the task's episode length).
        seed: the root of every process this module makes.
    """

    def __init__(
        self, beta: float, family: Family, action_dim: int, seq_len: int, seed: int
    ) -> None:
        super().__init__()
        self.beta, self.action_dim, self.seq_len, self.seed = beta, action_dim, seq_len, seed
        self.marginal = family.scipy()
        self.process: ColoredNoise | None = None
        self.generation = 0  # processes made so far: each is seeded (seed, generation)

    def _new_process(self, n_envs: int, seed: int | np.random.SeedSequence) -> ColoredNoise:
        return ColoredNoise(self.beta, n_envs, self.action_dim, self.seq_len, seed)

    def noise(self, location: Tensor) -> Tensor:
        """The next ``ε`` of every environment's sequence, shaped and typed as ``location``."""
        n_envs = location.shape[0]
        if self.process is None or self.process.n_envs != n_envs:
            seed = np.random.SeedSequence(self.seed, spawn_key=(self.generation,))
            self.process = self._new_process(n_envs, seed)
            self.generation += 1
        eps = gaussian_copula(self.process.sample(), self.marginal)
        return torch.as_tensor(eps, dtype=location.dtype, device=location.device)

    def restart(self, env_indices: Any = None) -> None:
        """New sequences for the environments ``env_indices`` (all if ``None``), e.g. those
        that just started an episode."""
        if self.process is not None:
            self.process.reset(env_indices)

    def restart_where(self, episode_start: Any) -> None:
        """New sequences where the boolean mask ``episode_start`` (one entry per environment)
        is true; a mask of another length than the process is left to :meth:`noise`, which
        starts a process of the new size."""
        mask = np.asarray(episode_start, dtype=bool).ravel()
        if self.process is not None and len(mask) == self.process.n_envs:
            self.process.reset(np.flatnonzero(mask))

    @contextmanager
    def fresh(self, n_envs: int, seed: int) -> Iterator[None]:
        """Inside the block, act from a new process of ``n_envs`` sequences seeded by
        ``seed``; afterwards the previous process continues as if nothing had happened."""
        saved = (self.process, self.generation)
        self.process = self._new_process(n_envs, seed)
        try:
            yield
        finally:
            self.process, self.generation = saved

    def get_extra_state(self) -> dict[str, Any]:
        """The process's state (``None`` before the first action) and how many were made."""
        return {
            "generation": self.generation,
            "process": None if self.process is None else self.process.state(),
        }

    def set_extra_state(self, state: dict[str, Any]) -> None:
        """Continue the process saved by :meth:`get_extra_state`."""
        self.generation = int(state["generation"])
        saved = state["process"]
        self.process = None if saved is None else ColoredNoise.from_state(saved)


def coloured_exploration(
    noise_color: float,
    family: Family,
    action_dim: int,
    noise_seq_len: int,
    noise_seed: int | None,
    owner: str,
) -> ColoredExploration | None:
    """The coloured noise of a policy, or ``None`` for white noise (β = 0: the family's own
    i.i.d. draws, untouched)."""
    beta = check_color(noise_color, f"{owner}: noise_color")
    if beta == 0:
        return None
    seed = int(torch.initial_seed()) if noise_seed is None else int(noise_seed)
    return ColoredExploration(beta, family, action_dim, noise_seq_len, seed)


def default_noise_seed(noise_color: float, noise_seed: int | None) -> int | None:
    """``noise_seed``, or for coloured noise without one the seed of torch's default generator
    (which SB3 sets to the algorithm's ``seed`` before it builds the policy; reading it draws
    nothing, so the networks are initialized as without colour)."""
    if noise_seed is None and check_color(noise_color) > 0:
        return int(torch.initial_seed())
    return None if noise_seed is None else int(noise_seed)


def check_seq_len(noise_seq_len: int, owner: str) -> int:
    """``noise_seq_len`` as an int, or an HtspgError naming ``owner`` unless it is >= 2."""
    if isinstance(noise_seq_len, bool) or not (
        isinstance(noise_seq_len, int | np.integer) and noise_seq_len >= 2
    ):
        raise HtspgError(
            f"{owner}: noise_seq_len={noise_seq_len!r} must be an integer >= 2 (the task's "
            "episode length)"
        )
    return int(noise_seq_len)


class ColoredNoiseCallback(BaseCallback):
    """Restarts the coloured noise of an environment when it starts an episode.

    ``model.learn(n, callback=ColoredNoiseCallback())`` with a policy whose ``noise_color``
    is above 0: after every step of the vectorized environment, the environments whose
    episode ended (SB3's ``dones``, which auto-resets them) get new sequences, so each episode
    starts its own; at the start of a fresh ``learn`` (which resets every environment) all
    sequences restart. With white noise it does nothing.
    """

    def _policy(self) -> Any:
        policy = self.model.policy
        if not hasattr(policy, "restart_noise"):
            raise HtspgError(
                f"ColoredNoiseCallback restarts the noise of htspg's HeavyTailedPolicy and "
                f"HeavyTailedSACPolicy, not of {type(policy).__name__}: leave the callback out"
            )
        return policy

    def _on_training_start(self) -> None:
        if self.model._num_timesteps_at_start == 0:  # learn() has just reset every env
            self._policy().restart_noise()

    def _on_step(self) -> bool:
        self._policy().restart_noise(np.flatnonzero(self.locals["dones"]))
        return True


class ColouredPredict:
    """The ``predict`` and ``restart_noise`` of a policy with coloured exploration (a mixin
    before the framework's policy class; :meth:`exploration` says where the noise lives)."""

    def exploration(self) -> ColoredExploration | None:
        """The policy's coloured noise, ``None`` for white noise."""
        return self.colour  # type: ignore[attr-defined,no-any-return]

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[Any, Any]:
        """The framework's ``predict``; with coloured noise, the environments flagged in
        ``episode_start`` (as SB3's ``evaluate_policy`` passes it) start new sequences."""
        colour = self.exploration()
        if colour is not None and episode_start is not None and not deterministic:
            colour.restart_where(episode_start)
        return super().predict(observation, state, episode_start, deterministic)  # type: ignore[misc]

    def restart_noise(self, env_indices: Any = None) -> None:
        """New coloured sequences for ``env_indices`` (all if ``None``); white noise: nothing."""
        colour = self.exploration()
        if colour is not None:
            colour.restart(env_indices)
