"""One thread a process: the environment variables that keep numpy's BLAS, torch's OpenMP and
JAX's XLA on one core, so that a worker of a pool of N processes uses one of N cores.

They act when a library starts its thread pool (BLAS and OpenMP when loaded, XLA when it first
computes), so they are set before that: by the CLI at import, by a pool's worker when it
starts, by the SBX trainer before it imports SBX.
"""

from __future__ import annotations

import os

#: XLA's CPU client on one thread: no Eigen thread pool, one intra-op thread
ONE_XLA_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
#: environment variables that keep a process on one core
SINGLE_THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "XLA_FLAGS": ONE_XLA_THREAD,
}


def default_to_one_thread(names: tuple[str, ...] = ("OMP_NUM_THREADS", "XLA_FLAGS")) -> None:
    """Set each of ``names`` to its one-thread value unless the user has set it."""
    for name in names:
        os.environ.setdefault(name, SINGLE_THREAD_ENV[name])


__all__ = ["ONE_XLA_THREAD", "SINGLE_THREAD_ENV", "default_to_one_thread"]
