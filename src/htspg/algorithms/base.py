"""What every algorithm shares: the sampler it draws gradient estimates from, and its shape.

An algorithm is a small update rule. Each iteration it asks the :class:`Sampler` for
trajectories and gradient estimates, and returns its new state (a dict of arrays with a
leading seed axis, so it can be checkpointed) and an :class:`IterationStats`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from numpy.typing import NDArray

from htspg.envs.base import BatchedTask
from htspg.errors import HtspgError
from htspg.estimators import GradientEstimate, random_horizon_gradient
from htspg.policies import Policy
from htspg.rollout import Batch, RolloutNoise, draw_noise, rollout

if TYPE_CHECKING:
    from htspg.demos import Demonstrations

Array = NDArray[np.float64]
State = dict[str, Array]
#: b(s_t) at every step of a batch, from a baseline fixed before the batch was drawn
Baseline = Callable[[Batch], Array]


@dataclass
class Sampler:
    """Draws trajectories for every seed from its own generator and estimates gradients.

    Attributes:
        task: the batched dynamics.
        policy: the policy family, location and scale.
        rngs: one training generator per seed.
        batch_size: trajectories per seed and batch (B).
        gamma: discount factor γ; horizons are ``Geom(1 - γ^½)``.
        demonstrations: the demonstrations an algorithm learns from (LOGO, HT-SPG's
            guidance), as arrays; None when the run has none.
        backend: how trajectories are played (:func:`htspg.rollout.rollout`): "compiled"
            where the task has a compiled form, else numpy; or "numpy".
    """

    task: BatchedTask
    policy: Policy
    rngs: list[np.random.Generator]
    batch_size: int
    gamma: float
    demonstrations: Demonstrations | None = None
    backend: str = "compiled"

    def draw(self, batch_size: int | None = None, horizon: int | None = None) -> RolloutNoise:
        """Fresh randomness ξ for one batch per seed: random horizons, or ``horizon`` steps.

        ``batch_size`` defaults to the sampler's B.
        """
        size = batch_size or self.batch_size
        if horizon is not None:
            return draw_noise(self.task, self.policy.family, self.rngs, size, horizon=horizon)
        return draw_noise(self.task, self.policy.family, self.rngs, size, gamma=self.gamma)

    def observe(self, theta: Array, batch: Batch) -> Array:
        """``theta`` with an ``obs_norm`` location's observation statistics merged with the
        observations of ``batch`` (a training batch), each seed's with its own; ``theta``
        itself for any other policy."""
        return self.policy.observe(theta, batch.obs, batch.seed)

    def redraw(self, xi: RolloutNoise) -> RolloutNoise:
        """Fresh reset states and action noise for the trajectories of ``xi``, keeping their
        horizons T (HT-SPG's independent-batches ablation: Algorithm 1 line 2 samples both
        trajectories of a pair with the same length T_k)."""
        return draw_noise(
            self.task, self.policy.family, self.rngs, xi.batch_size, horizons=xi.horizon
        )

    def sample(self, theta: Array, xi: RolloutNoise) -> Batch:
        """The trajectories of ``xi`` played under ``theta``."""
        return rollout(self.task, self.policy, theta, xi, self.backend)

    def estimate(
        self, theta: Array, xi: RolloutNoise, baseline: Baseline | None = None
    ) -> GradientEstimate:
        """Play ``xi`` under ``theta`` and return the eq. 9 gradient of every seed."""
        return self.gradient(theta, self.sample(theta, xi), baseline)

    def gradient(
        self, theta: Array, batch: Batch, baseline: Baseline | None = None
    ) -> GradientEstimate:
        """The eq. 9 gradient of every seed from ``batch`` (whose rewards may carry a
        guidance term), checked finite; with ``baseline``, b(s_t) of the batch's steps is
        subtracted from their reward-to-go."""
        values = None if baseline is None else baseline(batch)
        grad = random_horizon_gradient(self.policy, theta, batch, self.gamma, values)
        check_finite("gradient estimate", grad)
        return GradientEstimate(grad, batch)


def check_finite(what: str, values: Array) -> None:
    """Raise a clear error naming the seeds whose ``values`` hold a NaN or an infinity."""
    bad = ~np.isfinite(values).reshape(len(values), -1).all(axis=1)
    if bad.any():
        raise HtspgError(
            f"{what} is not finite for seed index(es) {np.flatnonzero(bad).tolist()}; "
            "lower the step size (--lr) or raise the scale (--sigma)"
        )


@dataclass(frozen=True)
class IterationStats:
    """What one iteration did, per seed.

    Attributes:
        env_steps: environment steps simulated this iteration (all batches).
        trajectories: trajectories simulated this iteration (all batches).
        batch: the on-policy batch at the current parameters, for training curves.
        estimate_norm: ‖ĝ(θ_k)‖ of the fresh estimate.
        direction_norm: ‖g_k‖ of the step actually taken.
    """

    env_steps: NDArray[np.int64]
    trajectories: NDArray[np.int64]
    batch: Batch
    estimate_norm: Array
    direction_norm: Array


def norms(values: Array) -> Array:
    """Euclidean norm of each seed's row."""
    return np.linalg.norm(values.reshape(len(values), -1), axis=1)


class Algorithm(ABC):
    """An update rule over the shared sampler and estimator.

    Subclasses are dataclasses whose fields are the algorithm's hyperparameters, each with a
    docstring under it (:mod:`htspg.params`: the field is the config value, the help text and
    the ``htspg train`` flag) and checked in ``__post_init__``.
    """

    name: ClassVar[str]
    #: whether the update rule merges each training batch into an ``obs_norm`` location's
    #: observation statistics (HT-SPG and RPG)
    updates_observation_stats: ClassVar[bool] = False

    def needs_demonstrations(self) -> bool:
        """Whether :attr:`Sampler.demonstrations` must be given (LOGO, guided HT-SPG)."""
        return False

    @abstractmethod
    def initial_state(self, theta0: Array) -> State:
        """The state before the first iteration, from θ0 ``[S, d]``."""

    @abstractmethod
    def iterate(self, state: State, sampler: Sampler) -> tuple[State, IterationStats]:
        """One iteration: sample, estimate, update. Returns the new state and its stats."""
