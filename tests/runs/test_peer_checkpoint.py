"""Checkpoints of SB3 models at a rollout boundary: loaded into a fresh process state, the rest
of the training is the uninterrupted one's, with gSDE's noise and VecNormalize's statistics."""

from __future__ import annotations

import io
import random
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

from htspg.envs import ENV_IDS
from htspg.errors import DamagedFileError
from htspg.runs.peer_checkpoint import (
    PEER_CHECKPOINT_NAME,
    load_peer_checkpoint,
    read_peer_record,
    restore_random_state,
    rollout_callback,
    save_peer_checkpoint,
)

BUDGET = 96  # PPO: 12 rollouts of 8 steps; SAC: 96 steps, 8 gradient steps every 8


def _env(normalize: bool) -> Any:
    env = make_vec_env(lambda: gym.make(ENV_IDS["pmc"]), n_envs=1, seed=3)
    return VecNormalize(env, gamma=0.9) if normalize else env


def _model(cls: Any, env: Any) -> Any:
    common = {"seed": 3, "device": "cpu", "use_sde": True}
    if cls is PPO:
        return PPO("MlpPolicy", env, n_steps=8, batch_size=8, n_epochs=2, **common)
    return SAC(
        "MlpPolicy",
        env,
        learning_starts=16,
        train_freq=8,
        gradient_steps=8,
        batch_size=16,
        policy_kwargs={"net_arch": [16, 16]},
        **common,
    )


def _scramble_process_state() -> None:
    """Draw from every global generator, as whatever ran before the resume would."""
    random.random()
    np.random.rand(7)  # noqa: NPY002
    torch.rand(5)


@pytest.mark.parametrize(("cls", "normalize"), [(PPO, True), (SAC, False), (SAC, True)])
def test_a_model_resumed_from_a_rollout_boundary_ends_as_the_uninterrupted_one(
    tmp_path: Path, cls: Any, normalize: bool
) -> None:
    path = tmp_path / PEER_CHECKPOINT_NAME
    whole = _model(cls, _env(normalize))
    boundaries = [0]

    def save_at_the_fifth() -> None:
        boundaries[0] += 1
        if boundaries[0] == 5:
            save_peer_checkpoint(path, whole, {"steps": int(whole.num_timesteps)})

    whole.learn(BUDGET, callback=rollout_callback(lambda local_vars: True, save_at_the_fifth))
    assert 0 < read_peer_record(path)["steps"] < BUDGET

    _scramble_process_state()
    loaded = load_peer_checkpoint(path, cls, _env(normalize))
    resumed, pending = loaded.model, [loaded.random_state]

    def restore_first() -> None:
        if pending:
            restore_random_state(resumed, pending.pop())

    hooks = rollout_callback(lambda local_vars: True, restore_first)
    resumed.learn(BUDGET - resumed.num_timesteps, callback=hooks, reset_num_timesteps=False)
    assert resumed.num_timesteps == whole.num_timesteps == BUDGET
    a, b = resumed.policy.state_dict(), whole.policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    if normalize:
        assert np.array_equal(
            resumed.get_vec_normalize_env().obs_rms.mean, whole.get_vec_normalize_env().obs_rms.mean
        )
        assert np.array_equal(
            resumed.get_vec_normalize_env().returns, whole.get_vec_normalize_env().returns
        )
    if cls is SAC:
        assert np.array_equal(resumed.replay_buffer.actions, whole.replay_buffer.actions)


def test_a_damaged_checkpoint_names_the_file_and_the_way_out(tmp_path: Path) -> None:
    path = tmp_path / PEER_CHECKPOINT_NAME
    path.write_bytes(b"not a zip")
    with pytest.raises(DamagedFileError, match=f"cannot read {path}: it is not a peer"):
        read_peer_record(path)
    import zipfile

    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr("record.json", "{}")
    path.write_bytes(buffer.getvalue())
    with pytest.raises(DamagedFileError, match="it lacks env.pkl, model.zip, random.pkl"):
        read_peer_record(path)
