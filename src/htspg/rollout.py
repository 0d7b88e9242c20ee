"""Batched sampling of trajectories for all seeds at once (docs/design.md §3).

All the randomness of a batch — initial states, horizons ``T ~ Geom(1 - γ^½)`` on {0, 1, …}
and the standardized action noise — is drawn up front into a :class:`RolloutNoise`, one seed
at a time from that seed's own generator. Playing the same noise under two parameters gives
the coupled trajectory pair ξ_k(θ_k), ξ_k(θ_{k-1}) of HT-SPG (docs/design.md §4).

The step loop advances only the trajectories still running (their horizon not reached, not
terminated), so the work and the reported ``env_steps`` are the steps actually simulated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from htspg import compiled
from htspg.distributions import Family
from htspg.envs.base import BatchedTask
from htspg.errors import HtspgError
from htspg.policies import Policy

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class RolloutNoise:
    """The randomness ξ of a batch of ``num_seeds × batch_size`` trajectories.

    Trajectory ``j = s·batch_size + b`` belongs to seed ``s``; its step ``t`` uses the
    standardized action noise ``noise[offset[j] + t]``.
    """

    num_seeds: int
    batch_size: int
    initial_state: Array
    horizon: IntArray
    offset: IntArray
    noise: Array


def draw_horizons(rng: np.random.Generator, gamma: float, size: int) -> IntArray:
    """``T ~ Geom(1 - γ^½)`` on {0, 1, …}, so that ``P(T ≥ t) = γ^{t/2}``."""
    return rng.geometric(1.0 - np.sqrt(gamma), size).astype(np.int64) - 1


def draw_noise(
    task: BatchedTask,
    family: Family,
    rngs: list[np.random.Generator],
    batch_size: int,
    *,
    gamma: float | None = None,
    horizon: int | None = None,
    horizons: IntArray | None = None,
) -> RolloutNoise:
    """Draw a batch's randomness from each seed's generator, in a fixed order per seed.

    Exactly one of ``gamma`` (random horizons, eq. 9), ``horizon`` (every trajectory runs
    ``horizon`` steps: evaluation, fixed-horizon estimators) and ``horizons`` (these last
    time indices T, one per trajectory, seed by seed: another batch's, whose reset states and
    action noise are drawn afresh) must be given. Seed ``s`` draws only from ``rngs[s]``, so
    its trajectories do not depend on the other seeds.
    """
    if sum(x is not None for x in (gamma, horizon, horizons)) != 1:
        raise ValueError("give exactly one of gamma, horizon and horizons")
    states, t_maxes, noises = [], [], []
    for s, rng in enumerate(rngs):
        states.append(task.initial_state(rng, batch_size))
        if gamma is not None:
            t_max = draw_horizons(rng, gamma, batch_size)
        elif horizons is not None:
            t_max = np.asarray(horizons[s * batch_size : (s + 1) * batch_size], dtype=np.int64)
        else:
            t_max = np.full(batch_size, horizon - 1, dtype=np.int64)
        t_maxes.append(t_max)
        noises.append(family.standard_noise(rng, (int(np.sum(t_max + 1)), task.act_dim)))
    horizon_all = np.concatenate(t_maxes)
    lengths = horizon_all + 1
    offset = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    return RolloutNoise(
        num_seeds=len(rngs),
        batch_size=batch_size,
        initial_state=np.concatenate(states),
        horizon=horizon_all,
        offset=offset,
        noise=np.concatenate(noises),
    )


@dataclass(frozen=True)
class Batch:
    """Trajectories of all seeds, their steps laid out trajectory by trajectory.

    Per step (length ``env_steps``): ``obs``, the unclipped ``action``, ``reward``, the time
    index ``t``, the ``trajectory`` index and its ``seed``. Per trajectory (length
    ``num_seeds × batch_size``): ``length`` (steps simulated), ``episode_return``
    (undiscounted), ``terminated`` and the task's episode ``events``.
    """

    num_seeds: int
    batch_size: int
    obs: Array
    action: Array
    reward: Array
    t: IntArray
    trajectory: IntArray
    seed: IntArray
    length: IntArray
    episode_return: Array
    terminated: NDArray[np.bool_]
    events: dict[str, Array]

    @property
    def env_steps(self) -> int:
        """Environment steps simulated for the whole batch."""
        return len(self.reward)

    def steps_per_seed(self) -> IntArray:
        """Environment steps simulated for each seed."""
        return self.length.reshape(self.num_seeds, self.batch_size).sum(1)

    def per_seed(self, values: Array) -> Array:
        """Mean over each seed's trajectories of a per-trajectory quantity."""
        return values.reshape(self.num_seeds, self.batch_size).mean(1)

    def seed_slices(self) -> list[slice]:
        """The contiguous range of steps of each seed (steps are laid out seed by seed)."""
        ends = np.cumsum(self.steps_per_seed())
        return [slice(int(e - n), int(e)) for e, n in zip(ends, self.steps_per_seed(), strict=True)]

    def suffix_sums(self, values: Array) -> Array:
        """``Σ_{t' ≥ t} values_{t'}`` within each trajectory, at every step.

        Summed inside each trajectory, never as a difference of sums over the whole batch: a
        huge value in one trajectory (an importance weight of 1e17, say) cannot then wipe out
        another's, and a seed's sums never depend on the seeds beside it.
        """
        table, inside = self._per_trajectory(values)
        return np.cumsum(table[:, ::-1], axis=1)[:, ::-1][inside]

    def prefix_sums(self, values: Array) -> Array:
        """``Σ_{t' ≤ t} values_{t'}`` within each trajectory, at every step (summed inside
        each trajectory, as :meth:`suffix_sums`)."""
        table, inside = self._per_trajectory(values)
        return np.cumsum(table, axis=1)[inside]

    def _per_trajectory(self, values: Array) -> tuple[Array, NDArray[np.bool_]]:
        """Per-step ``values`` as a ``[trajectories, longest]`` table padded with zeros (which
        leave every sum exact), and the mask of its real steps."""
        longest = int(self.length.max()) if len(self.length) else 0
        inside = np.arange(longest) < self.length[:, None]
        table = np.zeros(inside.shape)
        table[inside] = values  # steps are laid out trajectory by trajectory, in time order
        return table, inside

    def reward_to_go(self, discount: float) -> Array:
        """``Σ_{t' ≥ t} discount^{t'} r_{t'}`` within each trajectory, at every step.

        With ``discount = γ^½`` this is the weight of ∇log π(a_t|s_t) in eq. 9.
        """
        return self.suffix_sums(discount ** self.t.astype(np.float64) * self.reward)


def check_parameters(theta: Array) -> None:
    """Refuse parameters ``theta[S, d]`` holding a NaN or an infinity, naming the seed
    indices and the entries: no rollout evaluates them (the numpy path would carry NaN
    actions into the dynamics, and a clipped or saturated NaN would look like an action)."""
    bad = ~np.isfinite(theta)
    if bad.any():
        seeds = np.flatnonzero(bad.any(axis=1)).tolist()
        entries = np.flatnonzero(bad[seeds[0]])
        shown = ", ".join(str(i) for i in entries[:5]) + (", …" if len(entries) > 5 else "")
        raise HtspgError(
            f"policy parameters θ are not finite for seed index(es) {seeds} "
            f"(seed index {seeds[0]}: {len(entries)} of {theta.shape[1]} entries, θ[{shown}]); "
            "a diverged update (lower the step size, --lr) or a damaged parameter file "
            "(train that seed again)"
        )


#: rollout backends: "compiled" (htspg.compiled, where it can run; else numpy), "numpy"
BACKENDS = ("compiled", "numpy")


def rollout(
    task: BatchedTask,
    policy: Policy,
    theta: Array,
    xi: RolloutNoise,
    backend: str = "compiled",
) -> Batch:
    """Play the noise ``xi`` under parameters ``theta[S, d]``: every seed, every trajectory.

    ``backend="compiled"`` plays it through :mod:`htspg.compiled` where that can run (numba
    installed, a task with a compiled form, a linear or MLP location), and through the numpy
    step loop otherwise; ``"numpy"`` always takes the numpy loop, the reference.
    """
    check_parameters(theta)
    if backend == "compiled" and compiled.supports(task, policy):
        return _compiled_batch(task, xi, compiled.play(task, policy, theta, xi))
    if backend not in BACKENDS:
        raise ValueError(f"unknown rollout backend {backend!r}; allowed: {', '.join(BACKENDS)}")
    n_traj = xi.num_seeds * xi.batch_size
    actor = policy.numpy_actor(theta)
    # Arrays of the running trajectories only; they shrink as trajectories end.
    active = np.arange(n_traj)
    state = xi.initial_state.copy()
    offset, horizon, seed = xi.offset.copy(), xi.horizon.copy(), active // xi.batch_size
    steps: list[tuple[IntArray, Array, Array, Array, NDArray[np.bool_], dict[str, Array]]] = []
    t = 0
    while active.size:
        obs = task.observe(state)
        action = actor(obs, seed, xi.noise[offset + t])
        tr = task.step(state, action)
        steps.append((active, obs, action, tr.reward, tr.terminated, tr.events))
        keep = horizon > t
        keep &= ~tr.terminated
        if keep.all():
            state = tr.next_state
        else:
            active, state = active[keep], tr.next_state[keep]
            offset, horizon, seed = offset[keep], horizon[keep], seed[keep]
        t += 1
    return _collect(task, xi, steps)


def _compiled_batch(task: BatchedTask, xi: RolloutNoise, played: tuple[Array, ...]) -> Batch:
    """The :class:`Batch` of the compiled kernel's arrays (already trajectory by trajectory)."""
    obs, action, reward, t_index, length, episode_return, terminated, totals = played
    trajectory = np.repeat(np.arange(len(length)), length)
    return Batch(
        num_seeds=xi.num_seeds,
        batch_size=xi.batch_size,
        obs=obs,
        action=action,
        reward=reward,
        t=t_index,
        trajectory=trajectory,
        seed=trajectory // xi.batch_size,
        length=length,
        episode_return=episode_return,
        terminated=terminated,
        events=_reduce_events(task, totals.T, length),
    )


def _reduce_events(task: BatchedTask, totals: Array, length: IntArray) -> dict[str, Array]:
    """Each event's per-trajectory totals reduced as the task says ("any", "mean", "sum")."""
    events = {}
    for total, (name, reduce) in zip(totals, task.event_reduce.items(), strict=True):
        if reduce == "any":
            events[name] = (total > 0).astype(np.float64)
        elif reduce == "mean":
            events[name] = total / length
        else:
            events[name] = total
    return events


def _collect(task: BatchedTask, xi: RolloutNoise, steps: list) -> Batch:  # type: ignore[type-arg]
    """Lay the recorded steps out trajectory by trajectory and reduce per-trajectory results."""
    n_traj = xi.num_seeds * xi.batch_size
    traj = np.concatenate([step[0] for step in steps])
    reward = np.concatenate([step[3] for step in steps])
    length = np.bincount(traj, minlength=n_traj).astype(np.int64)
    totals = np.array(
        [
            np.bincount(traj, np.concatenate([step[5][name] for step in steps]), n_traj)
            for name in task.event_reduce
        ]
    )
    events = _reduce_events(task, totals, length)
    terminated = np.bincount(traj, np.concatenate([step[4] for step in steps]), n_traj) > 0
    t_index = np.concatenate([np.full(len(step[0]), k) for k, step in enumerate(steps)])
    order = np.argsort(traj, kind="stable")  # trajectory-major, time order kept within each
    traj = traj[order]
    return Batch(
        num_seeds=xi.num_seeds,
        batch_size=xi.batch_size,
        obs=np.concatenate([step[1] for step in steps])[order],
        action=np.concatenate([step[2] for step in steps])[order],
        reward=reward[order],
        t=t_index[order],
        trajectory=traj,
        seed=traj // xi.batch_size,
        length=length,
        episode_return=np.bincount(traj, reward[order], n_traj),
        terminated=terminated,
        events=events,
    )
