"""A peer's seed (SB3's PPO and SAC, SBX's SAC) stopped by SIGTERM checkpoints, and the same
command continues it from that checkpoint to the numbers of an uninterrupted run."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import torch
from run_numbers import numbers_of_run

from htspg.cli import main
from htspg.runs import sb3_trainer as peers
from htspg.runs.peer_checkpoint import PEER_CHECKPOINT_NAME, read_peer_record
from htspg.runs.peer_evaluation import uses_jax

#: per peer: its budget, and the evaluation rows to wait for before the SIGTERM (PPO's rollout
#: is 2048 steps, so its stop comes at step 2048 or 4096; SAC stops at the next step)
RUNS = {
    "sb3-ppo": (["--max-env-steps", "6144", "--eval-every-steps", "1024"], 3),
    "sb3-sac": (["--max-env-steps", "300", "--eval-every-steps", "50", "--net-arch", "16,16"], 3),
    # SBX's keys and a coloured process: the random states a torch peer does not have
    "sbx-sac": (
        ["--max-env-steps", "300", "--eval-every-steps", "50", "--net-arch", "16,16"]
        + ["--noise-color", "1"],
        3,
    ),
}
#: the family each peer's run trains
POLICY = {"sb3-ppo": "gaussian", "sb3-sac": "gaussian", "sbx-sac": "cauchy"}


def _command(algo: str, out: Path) -> list[str]:
    budget, _ = RUNS[algo]
    return [
        "train",
        "--env",
        "pmc",
        "--algo",
        algo,
        "--policy",
        POLICY[algo],
        "--seeds",
        "0",
        *budget,
        "--eval-episodes",
        "2",
        "--final-eval-episodes",
        "5",
        "--out",
        str(out),
    ]


def _rows(path: Path) -> list[dict[str, str]]:
    try:
        with open(path, newline="") as f:
            return list(csv.DictReader(f))
    except FileNotFoundError:
        return []


def _stop_mid_run(algo: str, out: Path, folder: Path) -> str:
    """Run the command in a subprocess, SIGTERM it once it has written its first evaluation
    rows; return its stderr."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "htspg.cli", *_command(algo, out)]
    proc = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if len(_rows(folder / "progress.csv")) >= RUNS[algo][1]:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it could be stopped"
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=300)
    finally:
        proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, stderr.decode()
    return stderr.decode()


def _parameters(folder: Path, algo: str) -> dict[str, Any]:
    library = peers.require_library(algo)
    model = getattr(library, peers.SB3_CLASSES[algo]).load(folder / "model.zip", device="cpu")
    if uses_jax(model):
        import jax

        states = {"actor": model.policy.actor_state, "qf": model.policy.qf_state}
        flat = jax.tree_util.tree_flatten_with_path({k: s.params for k, s in states.items()})[0]
        return {jax.tree_util.keystr(path): torch.as_tensor(leaf.tolist()) for path, leaf in flat}
    return model.policy.state_dict()


@pytest.mark.parametrize("algo", ["sb3-ppo", "sb3-sac", "sbx-sac"])
def test_a_sigterm_stopped_peer_continues_from_its_checkpoint_to_the_uninterrupted_numbers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, algo: str
) -> None:
    stopped_out, whole_out = tmp_path / "stopped", tmp_path / "whole"
    folder = stopped_out / "pmc" / f"{algo}-{POLICY[algo]}" / "seed_0"
    stderr = _stop_mid_run(algo, stopped_out, folder)
    checkpoint = folder / PEER_CHECKPOINT_NAME
    steps = read_peer_record(checkpoint)["env_steps"]
    assert stderr.strip().splitlines()[-1] == (
        f"htspg: stopped by SIGTERM at step {steps} (checkpointed in {folder}); run the same "
        "command again to resume"
    )
    budget = int(RUNS[algo][0][1])
    assert 0 < steps < budget and not (folder / "summary.json").exists()
    before = _rows(folder / "progress.csv")

    resumed_from: list[int] = []  # the step count of every model the rerun loads
    real_load = peers.load_peer_checkpoint

    def load(*args: Any) -> Any:
        loaded = real_load(*args)
        resumed_from.append(int(loaded.model.num_timesteps))
        return loaded

    monkeypatch.setattr(peers, "load_peer_checkpoint", load)
    assert main(_command(algo, stopped_out)) == 0
    assert resumed_from == [steps]
    assert not checkpoint.exists()  # a finished seed keeps no checkpoint
    after = _rows(folder / "progress.csv")
    # the rows written before the stop are kept as they were, their wall_s included
    assert after[: len(before)] == before and int(after[-1]["env_steps"]) >= budget

    assert main(_command(algo, whole_out)) == 0
    whole = whole_out / "pmc" / f"{algo}-{POLICY[algo]}" / "seed_0"
    assert numbers_of_run(folder) == numbers_of_run(whole)
    resumed, uninterrupted = _parameters(folder, algo), _parameters(whole, algo)
    assert resumed.keys() == uninterrupted.keys()
    assert all(torch.equal(resumed[k], uninterrupted[k]) for k in resumed)


def _interrupt_at(monkeypatch: pytest.MonkeyPatch, steps: int) -> None:
    """A KeyboardInterrupt at the first environment step at or past ``steps`` (a kill
    between two checkpoints: nothing is written on the way out)."""
    real_on_step = peers._Recorder.on_step

    def on_step(self: Any, local_vars: dict[str, Any]) -> bool:
        if self.model.num_timesteps >= steps:
            raise KeyboardInterrupt
        return real_on_step(self, local_vars)

    monkeypatch.setattr(peers._Recorder, "on_step", on_step)


def test_a_checkpoint_resumes_only_its_budget_and_a_damaged_one_is_named(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from htspg.errors import DamagedFileError, HtspgError
    from htspg.runs.config import make_config
    from htspg.runs.train import train

    settings = {
        "seeds": (0,),
        "eval_every_steps": 100,
        "eval_episodes": 1,
        "checkpoint_every": 25,  # SAC's gradient steps start after its first 100 steps
        "net_arch": (16, 16),
    }
    config = make_config("pmc", "sb3-sac", "gaussian", max_env_steps=200, **settings)
    with monkeypatch.context() as patch:
        _interrupt_at(patch, 160)
        with pytest.raises(KeyboardInterrupt):
            train(config, tmp_path, progress=False)
    checkpoint = tmp_path / "pmc" / "sb3-sac-gaussian" / "seed_0" / PEER_CHECKPOINT_NAME
    other = make_config("pmc", "sb3-sac", "gaussian", max_env_steps=250, **settings)
    with pytest.raises(HtspgError, match=f"checkpoint {checkpoint} was written for --max-env"):
        train(other, tmp_path, progress=False)
    checkpoint.write_bytes(checkpoint.read_bytes()[:1000])  # cut short
    with pytest.raises(DamagedFileError, match="delete it or run again with --restart"):
        train(config, tmp_path, progress=False)
    summary = train(config, tmp_path, restart=True, progress=False).summaries[0]
    assert summary["env_steps"] == 200 and not checkpoint.exists()
