"""Shared test set-up."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
import torch

# One XLA thread for the SBX tests, as torch gets one (read when JAX first computes).
os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)


@pytest.fixture(autouse=True)
def _one_torch_thread() -> Iterator[None]:
    """One torch thread, as in training runs: small autograd graphs are slower with more."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
