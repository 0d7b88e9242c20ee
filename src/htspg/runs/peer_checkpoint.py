"""Checkpoints of a Stable-Baselines3 peer's seed: what determines the rest of its training.

A checkpoint is one file, ``checkpoint.zip`` in the seed folder, written atomically (a
temporary file in the same folder, then a rename) at a rollout boundary — SB3's
``on_rollout_start``, where the previous update is complete, PPO's rollout buffer is empty
and SAC's replay buffer holds every transition so far. It holds:

- ``model.zip``: ``model.save`` (parameters, optimizer states, the step and update counters,
  the last observation, the learning-rate schedule's progress);
- ``replay_buffer.pkl``: ``model.save_replay_buffer``, for a model that has one;
- ``env.pkl``: the training environments (each copy's state, its random generator, its time
  limit's and SB3 Monitor's counts) and a ``VecNormalize``'s statistics and running returns;
- ``random.pkl``: the random states SB3 draws from (:data:`RANDOM_STATES`: Python's
  ``random``, numpy's global generator, torch's, the action space's, gSDE's noise matrices;
  SBX's JAX keys);
- ``record.json``: the trainer's own record (format, fingerprint, budget, counters,
  progress rows, evaluation streams).

Any library with SB3's API (``save``/``load``, ``save_replay_buffer``/``load_replay_buffer``,
``learn(reset_num_timesteps=False)``, SB3's callbacks) is checkpointed by the same functions:
:func:`load_peer_checkpoint` takes the model's class, and a library that draws from a random
state of its own registers its capture and restore in :data:`RANDOM_STATES`.

Restoring takes two steps: :func:`load_peer_checkpoint` rebuilds the model, its buffer and its
environments before ``learn``; the random states are put back by :func:`restore_random_state`
at the first ``on_rollout_start`` of the resumed ``learn``, after everything SB3 draws on the
way there (``load`` reseeds every generator, a rollout with gSDE draws new noise matrices).
"""

from __future__ import annotations

import io
import json
import pickle
import random
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from htspg.atomic import atomic_write_bytes
from htspg.errors import DamagedFileError

#: the checkpoint file of an SB3 peer's seed folder
PEER_CHECKPOINT_NAME = "checkpoint.zip"
#: the layout of ``checkpoint.zip``; a file of another format is refused
PEER_CHECKPOINT_FORMAT = 1
#: the members of ``checkpoint.zip``
MODEL, REPLAY_BUFFER, ENV, RANDOM, RECORD = (
    "model.zip",
    "replay_buffer.pkl",
    "env.pkl",
    "random.pkl",
    "record.json",
)
#: ``VecNormalize`` attributes that change while it trains (its running returns included, which
#: its own pickling leaves out)
VEC_NORMALIZE_STATE = ("obs_rms", "ret_rms", "returns", "old_obs", "old_reward", "training")


def _gsde_noise(model: Any) -> list[dict[str, Any]] | None:
    """The gSDE noise matrices of the model's policy (PPO) or actor (SAC), None without gSDE.

    They are drawn at the start of every rollout, before ``on_rollout_start``: a resumed run
    gets this rollout's matrices back instead of drawing new ones."""
    found = []
    for owner in (model.policy, getattr(model.policy, "actor", None)):
        dist = getattr(owner, "action_dist", None)
        if dist is not None and hasattr(dist, "exploration_mat"):
            found.append(
                {
                    name: getattr(dist, name).detach().clone()
                    for name in ("exploration_mat", "exploration_matrices")
                }
            )
    return found or None


def _set_gsde_noise(model: Any, noise: list[dict[str, Any]] | None) -> None:
    owners = [model.policy, getattr(model.policy, "actor", None)]
    dists = [getattr(o, "action_dist", None) for o in owners]
    dists = [d for d in dists if d is not None and hasattr(d, "exploration_mat")]
    for dist, values in zip(dists, noise or [], strict=True):
        for name, value in values.items():
            setattr(dist, name, value)


def _set_action_space_state(model: Any, state: dict[str, Any]) -> None:
    model.action_space.np_random.bit_generator.state = state


#: SBX's JAX keys, by owner: the algorithm's (its updates' draws) and its policy's (acting:
#: ``noise_key`` is split off ``key`` before each action)
JAX_KEYS = (("model", "key"), ("policy", "key"), ("policy", "noise_key"))


def _key_owners(model: Any) -> dict[str, Any]:
    return {"model": model, "policy": model.policy}


def uses_jax(model: Any) -> bool:
    """Whether the model is SBX's (a JAX policy, acting from its own keys: SBX's policies have
    a ``noise_key``, SB3's none)."""
    return hasattr(model.policy, "noise_key")


def _jax_keys(model: Any) -> dict[str, np.ndarray] | None:
    """SBX's keys (:data:`JAX_KEYS`) as arrays, None for a torch model. ``load`` reseeds the
    algorithm's key from its seed, so a resumed run needs them back."""
    if not uses_jax(model):
        return None
    owners = _key_owners(model)
    return {f"{o}.{k}": np.asarray(getattr(owners[o], k)) for o, k in JAX_KEYS}


def _set_jax_keys(model: Any, keys: dict[str, np.ndarray] | None) -> None:
    if keys is None:
        return
    import jax.numpy as jnp

    owners = _key_owners(model)
    for owner, name in JAX_KEYS:
        setattr(owners[owner], name, jnp.asarray(keys[f"{owner}.{name}"]))


@contextmanager
def jax_keys_seeded(model: Any, seed: int) -> Iterator[None]:
    """Inside, an SBX policy acts from keys derived from ``seed``; on leaving, its keys are
    put back, so that acting inside (an evaluation) never moves what training draws. A torch
    model is left alone."""
    saved = _jax_keys(model)
    if saved is None:
        yield
        return
    import jax

    model.policy.key = model.policy.noise_key = jax.random.PRNGKey(seed % 2**32)
    try:
        yield
    finally:
        _set_jax_keys(model, saved)


#: the random states a peer draws from, each a (capture, restore) pair of functions of the
#: model: SB3 samples actions from torch's generator, SAC's first steps from the action
#: space's, PPO's minibatches and the replay buffer's samples from numpy's global one
RANDOM_STATES: dict[str, tuple[Callable[[Any], Any], Callable[[Any, Any], None]]] = {
    "python": (lambda model: random.getstate(), lambda model, state: random.setstate(state)),
    # SB3 draws from numpy's legacy global generator: its state is what must be kept
    "numpy": (
        lambda model: np.random.get_state(),  # noqa: NPY002
        lambda model, state: np.random.set_state(state),  # noqa: NPY002
    ),
    "torch": (lambda model: torch.get_rng_state(), lambda model, s: torch.set_rng_state(s)),
    "action_space": (
        lambda model: model.action_space.np_random.bit_generator.state,
        _set_action_space_state,
    ),
    "gsde_noise": (_gsde_noise, _set_gsde_noise),
    "jax_keys": (_jax_keys, _set_jax_keys),
}


def capture_random_state(model: Any) -> dict[str, Any]:
    """Every state of :data:`RANDOM_STATES`, as it stands now."""
    return {name: capture(model) for name, (capture, _) in RANDOM_STATES.items()}


def restore_random_state(model: Any, state: dict[str, Any]) -> None:
    """Put back the states :func:`capture_random_state` took (those it has)."""
    for name, (_, restore) in RANDOM_STATES.items():
        if name in state:
            restore(model, state[name])


def _base_env(model: Any) -> Any:
    """The model's vectorized environment under its wrappers (``VecNormalize``)."""
    env = model.get_env()
    while hasattr(env, "venv"):
        env = env.venv
    return env


def env_saved(env: Any) -> bool:
    """Whether the copies of a ``DummyVecEnv`` pickle with their state: not those that pickle
    as their constructor's arguments (Gymnasium's MuJoCo tasks, ``EzPickle``)."""
    from gymnasium.utils import EzPickle

    copies = getattr(env, "envs", None)
    return copies is not None and not any(isinstance(e.unwrapped, EzPickle) for e in copies)


def env_state(model: Any) -> dict[str, Any]:
    """The training environments' state: the copies (when :func:`env_saved`) and the
    ``VecNormalize`` statistics."""
    base = _base_env(model)
    state: dict[str, Any] = {"envs": base.envs if env_saved(base) else None}
    normalizer = model.get_vec_normalize_env()
    if normalizer is not None:
        state["vec_normalize"] = {k: getattr(normalizer, k) for k in VEC_NORMALIZE_STATE}
    return state


def _set_env_state(model: Any, state: dict[str, Any]) -> None:
    base = _base_env(model)
    if state["envs"] is not None:
        for fresh in base.envs:
            fresh.close()
        base.envs = state["envs"]
    normalizer = model.get_vec_normalize_env()
    for name, value in state.get("vec_normalize", {}).items():
        setattr(normalizer, name, value)


def model_bytes(model: Any) -> bytes:
    """``model.save`` into memory (for an atomic write)."""
    buffer = io.BytesIO()
    model.save(buffer)
    return buffer.getvalue()


def save_peer_checkpoint(path: Path, model: Any, record: dict[str, Any]) -> None:
    """Write the checkpoint of ``model`` at a rollout boundary, with the trainer's ``record``
    (JSON), atomically: a reader sees the previous checkpoint or this one."""
    import cloudpickle

    members = {MODEL: model_bytes(model)}
    if getattr(model, "replay_buffer", None) is not None:
        buffer = io.BytesIO()
        model.save_replay_buffer(buffer)
        members[REPLAY_BUFFER] = buffer.getvalue()
    members[ENV] = cloudpickle.dumps(env_state(model))
    members[RANDOM] = pickle.dumps(capture_random_state(model))
    members[RECORD] = json.dumps({"format": PEER_CHECKPOINT_FORMAT, **record}).encode()
    out = io.BytesIO()
    # level 1: SAC's replay buffer is allocated whole (24 MB at 10^6 transitions of a 1-D
    # task), mostly zeros; it deflates to 0.1 MB in 0.13 s
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    atomic_write_bytes(path, out.getvalue())


@dataclass
class PeerCheckpoint:
    """A loaded checkpoint: the model (its buffer and environments restored), the trainer's
    record, and the random states to restore at the first rollout boundary."""

    model: Any
    record: dict[str, Any]
    random_state: dict[str, Any]


def _members(path: Path) -> dict[str, bytes]:
    """The members of ``checkpoint.zip``; a damaged or foreign file is a DamagedFileError."""
    advice = f"delete it or run again with --restart to start {Path(path).parent} over"
    try:
        with zipfile.ZipFile(path) as archive:
            members = {name: archive.read(name) for name in archive.namelist()}
    except (OSError, EOFError, ValueError, zipfile.BadZipFile) as exc:
        raise DamagedFileError(path, f"it is not a peer checkpoint ({exc})", advice) from exc
    missing = {MODEL, ENV, RANDOM, RECORD} - set(members)
    if missing:
        raise DamagedFileError(path, f"it lacks {', '.join(sorted(missing))}", advice)
    try:
        record = json.loads(members[RECORD])
    except ValueError as exc:
        raise DamagedFileError(path, f"its {RECORD} is not JSON ({exc})", advice) from exc
    if not isinstance(record, dict) or record.get("format") != PEER_CHECKPOINT_FORMAT:
        raise DamagedFileError(
            path, f"it is not of format {PEER_CHECKPOINT_FORMAT} of this htspg", advice
        )
    return members


def read_peer_record(path: Path) -> dict[str, Any]:
    """The trainer's record of a checkpoint, without loading its model."""
    return dict(json.loads(_members(path)[RECORD]))


def load_peer_checkpoint(path: Path, model_class: Any, env: Any) -> PeerCheckpoint:
    """The checkpoint at ``path`` loaded as a ``model_class`` (``PPO``, ``SAC``, any class
    with SB3's ``load``) training on ``env``, a fresh copy of the environments it was saved
    with: their state is replaced by the saved one. A checkpoint whose environments could not
    be saved (MuJoCo's) resets them when ``learn`` starts."""
    members = _members(path)
    state = pickle.loads(members[ENV])
    model = model_class.load(
        io.BytesIO(members[MODEL]), env=env, device="cpu", force_reset=state["envs"] is None
    )
    if REPLAY_BUFFER in members:
        model.load_replay_buffer(io.BytesIO(members[REPLAY_BUFFER]))
    _set_env_state(model, state)
    return PeerCheckpoint(model, json.loads(members[RECORD]), pickle.loads(members[RANDOM]))


def rollout_callback(
    on_step: Callable[[dict[str, Any]], bool], on_rollout_start: Callable[[], None]
) -> Any:
    """An SB3 callback calling ``on_step`` with SB3's local variables (``infos``, ...) after
    every environment step (``False`` ends ``learn``) and ``on_rollout_start`` at every
    rollout boundary."""
    from stable_baselines3.common.callbacks import BaseCallback

    class RolloutHooks(BaseCallback):
        def _on_step(self) -> bool:
            return on_step(self.locals)

        def _on_rollout_start(self) -> None:
            on_rollout_start()

    return RolloutHooks()


__all__ = [
    "PEER_CHECKPOINT_NAME",
    "RANDOM_STATES",
    "PeerCheckpoint",
    "capture_random_state",
    "env_saved",
    "env_state",
    "jax_keys_seeded",
    "load_peer_checkpoint",
    "model_bytes",
    "read_peer_record",
    "restore_random_state",
    "rollout_callback",
    "save_peer_checkpoint",
    "uses_jax",
]
