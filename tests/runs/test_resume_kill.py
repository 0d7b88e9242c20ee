"""A training run killed with SIGKILL resumes from its checkpoint to the uninterrupted result."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from run_numbers import numbers_of_run

from htspg.cli import main

ITERATIONS = 200  # the compiled rollout runs an iteration in a millisecond: margin for the kill
TRAIN = [
    "train",
    "--env",
    "pmc",
    "--algo",
    "htspg",
    "--policy",
    "cauchy",
    "--seeds",
    "0-1",
    "--iterations",
    str(ITERATIONS),
    "--batch-size",
    "4",
    "--eval-every",
    "10",
    "--eval-episodes",
    "4",
    "--final-eval-episodes",
    "10",
    "--checkpoint-every",
    "2",
]
SEEDS = ("seed_0", "seed_1")


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _command(out: Path) -> list[str]:
    return [sys.executable, "-m", "htspg.cli", *TRAIN, "--out", str(out)]


def test_sigkill_mid_run_then_rerun_equals_uninterrupted(tmp_path: Path) -> None:
    killed_out = tmp_path / "killed"
    folder = killed_out / "pmc" / "htspg-cauchy"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        _command(killed_out), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    progress = folder / "seed_0" / "progress.csv"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            # progress.csv is rewritten right after each checkpoint: wait for a few of them
            if progress.exists() and len(_rows(progress)) > 10:
                break
            time.sleep(0.01)
        assert proc.poll() is None, "the run ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert not (folder / "seed_0" / "summary.json").exists(), "killed too late: run finished"
    before = {s: _rows(folder / s / "progress.csv") for s in SEEDS}
    assert all(1 < len(rows) < ITERATIONS + 1 for rows in before.values())

    again = subprocess.run(_command(killed_out), env=env, capture_output=True, timeout=120)
    assert again.returncode == 0, again.stderr.decode()

    clean_out = tmp_path / "clean"
    assert main([*TRAIN, "--out", str(clean_out)]) == 0
    for seed in SEEDS:
        assert numbers_of_run(folder / seed) == numbers_of_run(
            clean_out / "pmc" / "htspg-cauchy" / seed
        )
        # the rerun resumed rather than restarted: rows up to the checkpoint kept their wall_s
        after = _rows(folder / seed / "progress.csv")
        assert [r["iteration"] for r in after] == [str(k) for k in range(ITERATIONS + 1)]
        assert after[: len(before[seed])] == before[seed]
