"""Shared test set-up."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import torch

from htspg.threads import ONE_XLA_THREAD

# One XLA thread for the SBX tests, as torch gets one (read when JAX first computes).
os.environ.setdefault("XLA_FLAGS", ONE_XLA_THREAD)
# JAX's persistent compilation cache, shared by the test workers and the runs and examples they
# start in subprocesses: SBX's update is compiled once, not once a process (about a minute of
# the suite); the compiled code is the same, so are the numbers
for name, value in {
    "JAX_COMPILATION_CACHE_DIR": str(Path(tempfile.gettempdir()) / "htspg-tests-jax-cache"),
    "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
    "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0",
}.items():
    os.environ.setdefault(name, value)

#: the test files that take longest (pytest --durations, 2026-12-22: 1-4 minutes each), collected
#: first: `make test` runs one file a worker, and a long file handed out last would run alone
#: at the end while the other cores idle
SLOWEST_FILES = (
    "tests/test_sbx.py",
    "tests/runs/test_peer_resume.py",
    "tests/engine/test_executors.py",
    "tests/runs/test_stopping.py",
    "tests/test_sb3.py",
    "tests/test_sbx_docs.py",
    "tests/test_readme.py",
    "tests/figures/test_hopper_figures.py",
    "tests/figures/test_exploration_map.py",
    "tests/runs/test_resume_kill.py",
    "tests/envs/test_ball_in_cup.py",
    "tests/test_sb3_colored.py",
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The files of :data:`SLOWEST_FILES` first, in that order; the others after, as
    collected (a stable sort: each file's tests keep their order)."""
    rank = {name: i for i, name in enumerate(SLOWEST_FILES)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(rank)))


@pytest.fixture(autouse=True)
def _one_torch_thread() -> Iterator[None]:
    """One torch thread, as in training runs: small autograd graphs are slower with more."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
