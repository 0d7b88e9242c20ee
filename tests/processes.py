"""The threads of a process, read from Linux's /proc, for the tests that kill processes."""

from __future__ import annotations

import os
from pathlib import Path


def thread_states(pid: int) -> list[str]:
    """The state letter (R, S, D, Z, ...) of every thread of process ``pid`` still listed."""
    states = []
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return []
    for tid in tids:
        try:
            stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
        except OSError:
            continue  # that thread is gone
        states.append(stat.rsplit(")", 1)[1].split()[0])
    return states


def alive(pid: int) -> bool:
    """Whether any thread of process ``pid`` is not yet dead.

    Not the leader's state alone: it shows Z as soon as the main thread has ended, while
    another thread, still exiting, holds the process's files (and so a run folder's flock)
    open; only when every thread is a zombie or gone is the lock released.
    """
    return any(state not in ("Z", "X") for state in thread_states(pid))
