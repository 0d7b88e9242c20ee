"""Stopping a run on request: SIGTERM (what SLURM, Kubernetes and Ray's autoscaler send before
they kill a job) and SIGINT (Ctrl-C) end a run cleanly, at a point it can resume from exactly.

The first signal asks for a stop. The runner then either abandons the iteration it is in —
when the signal arrives inside the algorithm's update, which writes nothing, the seeds'
random streams are put back to where the iteration began — or finishes it, and in both cases
writes every running seed's checkpoint and raises :class:`RunStopped`. A second signal stops
at once (the default action of the signal), with the atomic writes guarding every file.

Worker processes of a sweep install the same handlers; their parent forwards a stop to them
with SIGUSR1, which asks for a stop without counting as a second signal (a scheduler that
signals the whole process group reaches the workers directly as well).
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import TypeVar

T = TypeVar("T")

#: the signals that ask for a stop, and the one a parent forwards to its workers
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)
FORWARD_SIGNAL = signal.SIGUSR1


class RunStopped(BaseException):
    """A run (or a sweep) stopped on a signal after checkpointing; the same command resumes.

    A ``BaseException``, as ``KeyboardInterrupt`` is, so that no ``except Exception`` on the
    way turns a requested stop into a failed job.
    """

    def __init__(self, signum: int, where: str = "") -> None:
        self.signum = signum
        self.where = where
        super().__init__(where)

    @property
    def exit_status(self) -> int:
        """The conventional status of a process ended by the signal: 128 + its number."""
        return 128 + self.signum

    def message(self) -> str:
        """One line: which signal, where the run stopped, how to resume."""
        name = signal.Signals(self.signum).name
        where = f" {self.where}" if self.where else ""
        return f"stopped by {name}{where}; run the same command again to resume"


class _Abort(BaseException):
    """Raised inside an abortable region by the first signal."""


class _State:
    """What the handlers know: the first signal's number, whether the current code may be
    abandoned, and whom to forward a stop to."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.abortable = False
        self.aborts = 0  # how many times the handler has raised _Abort
        self.forward: list[Callable[[], None]] = []
        self.installed = False


_state = _State()


def requested() -> int | None:
    """The signal that asked for a stop, or None."""
    return _state.signum


def _handle(signum: int, frame: FrameType | None) -> None:
    if signum == FORWARD_SIGNAL:
        signum = int(signal.SIGTERM)
    elif _state.signum is not None:  # a second signal: stop at once
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return
    if _state.signum is None:
        _state.signum = signum
        for forward in list(_state.forward):
            forward()
    if _state.abortable:
        _state.abortable = False
        _state.aborts += 1
        raise _Abort


@contextmanager
def handle_signals() -> Iterator[None]:
    """Install the stop handlers for the duration (the main thread only; elsewhere, and
    when already installed, this does nothing)."""
    if _state.installed or threading.current_thread() is not threading.main_thread():
        yield
        return
    signals = (*STOP_SIGNALS, FORWARD_SIGNAL)
    previous = {s: signal.signal(s, _handle) for s in signals}
    _state.installed, _state.signum = True, None
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        _state.installed, _state.signum, _state.abortable = False, None, False


def reinstall() -> None:
    """Put the stop handlers back where a library replaced them (``ray.init`` installs its
    own SIGTERM handler in the driver, which aborts the process)."""
    if _state.installed and threading.current_thread() is threading.main_thread():
        for s in (*STOP_SIGNALS, FORWARD_SIGNAL):
            signal.signal(s, _handle)


def install_in_worker() -> None:
    """Install the stop handlers for good in a worker process (pool or Ray worker)."""
    if threading.current_thread() is not threading.main_thread():
        return
    for s in (*STOP_SIGNALS, FORWARD_SIGNAL):
        signal.signal(s, _handle)
    _state.installed = True


@contextmanager
def abortable() -> Iterator[None]:
    """A region that the first signal may abandon at once (raising :class:`Aborted`): code
    that changes nothing its caller cannot put back. Entered after a stop request, it raises
    at once."""
    if _state.signum is not None:
        raise Aborted
    if not _state.installed:
        yield
        return
    aborts, _state.abortable = _state.aborts, True
    try:
        yield
    except BaseException:
        # The abort may surface as another exception: raised inside a library's callback it
        # is wrapped (numba's compiled rollout turns it into a SystemError).
        if _state.aborts != aborts:
            raise Aborted from None
        raise
    finally:
        _state.abortable = False


class Aborted(Exception):
    """The abortable region was abandoned on a stop request."""


def attempt(function: Callable[[], T]) -> T:
    """``function()`` in an :func:`abortable` region: its value, or :class:`Aborted` when the
    first signal came before it returned.

    The signal may also land after ``function`` returned, while the region closes (the
    handler then raises in ``contextlib``'s exit, outside the region's own handling): the work
    is done and kept, and the stop is left to :func:`requested`.
    """
    aborts = _state.aborts
    done, value = False, None
    try:
        with abortable():
            value = function()
            done = True
    except BaseException:
        if _state.aborts == aborts:
            raise  # not a stop: the function's own error
        if not done:
            raise Aborted from None
    return value  # type: ignore[return-value]


@contextmanager
def forwarding(forward: Callable[[], None]) -> Iterator[None]:
    """Call ``forward`` when a stop is requested during the block (at once if already)."""
    _state.forward.append(forward)
    try:
        if _state.signum is not None:
            forward()
        yield
    finally:
        _state.forward.remove(forward)


__all__ = [
    "FORWARD_SIGNAL",
    "STOP_SIGNALS",
    "Aborted",
    "RunStopped",
    "abortable",
    "attempt",
    "forwarding",
    "handle_signals",
    "install_in_worker",
    "reinstall",
    "requested",
]
