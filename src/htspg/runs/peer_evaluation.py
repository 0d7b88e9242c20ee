"""How a peer's policy is evaluated: fresh fixed-length episodes of the batched task, played by
the model's stochastic policy or its deterministic action, on the seed's own evaluation
streams, without moving anything its training draws (torch's generator, SBX's keys, a coloured
or pink-noise-rl process). :mod:`htspg.runs.sb3_trainer` calls it on the runner's schedule."""

from __future__ import annotations

import copy
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from typing import Any

import numpy as np
import torch

from htspg.envs.base import BatchedTask
from htspg.runs.evaluation import Evaluation
from htspg.runs.folder import MODE_STREAMS
from htspg.runs.peer_checkpoint import jax_keys_seeded, uses_jax


def evaluate_model(
    model: Any,
    task: BatchedTask,
    rng: np.random.Generator,
    episodes: int,
    deterministic: bool = False,
) -> Evaluation:
    """Play ``episodes`` fixed-length episodes of ``task`` with the SB3 model's stochastic
    policy, or with ``deterministic`` its ``predict(obs, deterministic=True)`` action.

    Initial states come from ``rng``; the actions are sampled under a torch generator seeded
    from ``rng`` and restored afterwards. A model trained on normalized observations
    (``VecNormalize``, as rl-zoo3's ``normalize: true``) sees them normalized by its training
    statistics. Results are shaped ``[1]`` (one seed), as
    :func:`~htspg.runs.evaluation.evaluate` gives them.

    Coloured noise: each episode its own sequence of a fresh process (:func:`_act`);
    pink-noise-rl's process, shared by the episodes, is put back after (:func:`_pink_kept`).
    SBX samples from its policy's JAX keys: they are seeded from ``rng`` too, and put back
    after (:func:`htspg.runs.peer_checkpoint.jax_keys_seeded`).
    """
    normalizer = model.get_vec_normalize_env()
    state = task.initial_state(rng, episodes)
    active = np.arange(episodes)
    total_return = np.zeros(episodes)
    length = np.zeros(episodes)
    totals = {name: np.zeros(episodes) for name in task.event_reduce}
    colour = None if deterministic else colour_of(model)
    # one row per episode: coloured sequences stay with their episodes, and a jitted (SBX)
    # policy sees one batch shape, compiled once, instead of one per number still running
    rows = episodes if colour is not None or uses_jax(model) else 0
    with torch.random.fork_rng(devices=[]), _pink_kept(model), ExitStack() as stack:
        seed = int(rng.integers(2**62))
        torch.manual_seed(seed)
        stack.enter_context(jax_keys_seeded(model, seed))
        if colour is not None:
            stack.enter_context(colour.fresh(episodes, seed))
        for _ in range(task.max_episode_steps):
            obs = task.observe(state).astype(np.float32)
            if normalizer is not None:
                obs = normalizer.normalize_obs(obs)
            action = _act(model, obs, deterministic, active, rows)
            tr = task.step(state, np.asarray(action, np.float64).reshape(len(active), -1))
            total_return[active] += tr.reward
            length[active] += 1
            for name, values in tr.events.items():
                totals[name][active] += values
            keep = ~tr.terminated
            active, state = active[keep], tr.next_state[keep]
            if not active.size:
                break
    events = _episode_events(task, totals, length)
    return Evaluation(
        success_rate=events[task.success_event],
        mean_return=np.array([total_return.mean()]),
        events=events,
        episode_length=np.array([length.mean()]),
    )


def _episode_events(
    task: BatchedTask, totals: dict[str, np.ndarray], length: np.ndarray
) -> dict[str, np.ndarray]:
    """Each event's mean over the episodes, ``[1]``-shaped, reduced per episode as the task
    says: ``any`` (it happened), ``mean`` (per step) or the total."""
    events = {}
    for name, reduce in task.event_reduce.items():
        if reduce == "any":
            per_episode = (totals[name] > 0).astype(np.float64)
        elif reduce == "mean":
            per_episode = totals[name] / length
        else:
            per_episode = totals[name]
        events[name] = np.array([per_episode.mean()])
    return events


def _act(
    model: Any, obs: np.ndarray, deterministic: bool, active: np.ndarray, episodes: int
) -> Any:
    """The model's actions at ``obs``, the observations of the unfinished episodes
    ``active``; with ``episodes`` > 0 the model sees one row per episode, the finished ones
    padded, so that each row keeps its episode's coloured sequence (from the process of
    ``episodes`` sequences that :func:`evaluate_model` seeds like its torch generator, and
    puts away afterwards, so that training's process continues as if untouched)."""
    if not episodes:
        return model.predict(obs, deterministic=deterministic)[0]
    padded = np.zeros((episodes, *obs.shape[1:]), np.float32)
    padded[active] = obs
    return model.predict(padded, deterministic=deterministic)[0][active]


def colour_of(model: Any) -> Any:
    """The policy's coloured exploration (:class:`htspg.sb3.ColoredExploration`), if any."""
    exploration = getattr(model.policy, "exploration", None)
    return None if exploration is None else exploration()


def _pink_process_owner(model: Any) -> Any:
    """The action distribution holding pink-noise-rl's process (its ``gen``), if any."""
    dist = getattr(getattr(model.policy, "actor", None), "action_dist", None)
    return dist if type(dist).__module__.startswith("pink.") else None


@contextmanager
def _pink_kept(model: Any) -> Iterator[None]:
    """Restore pink-noise-rl's process (its distribution's ``gen``) on leaving: evaluating the
    model does not move the noise its training draws. Inside, ``PinkNoiseDist`` acts as
    shipped: every episode gets the same value of its one sequence."""
    owner = _pink_process_owner(model)
    saved = None if owner is None else copy.deepcopy(owner.gen)
    try:
        yield
    finally:
        if owner is not None:
            owner.gen = saved


def evaluate_modes(
    model: Any, task: BatchedTask, rngs: dict[str, np.random.Generator], episodes: int
) -> dict[str, Evaluation]:
    """:func:`evaluate_model` in both modes (stochastic ``""``, deterministic ``"det_"``),
    each on its own stream."""
    return {
        mode: evaluate_model(model, task, rngs[mode], episodes, deterministic=mode == "det_")
        for mode in MODE_STREAMS
    }


__all__ = ["colour_of", "evaluate_model", "evaluate_modes", "uses_jax"]
