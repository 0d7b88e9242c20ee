"""TensorBoard events of htspg's own runs (``htspg train --tensorboard DIR``).

Each seed's ``progress.csv`` rows are written as scalars to its own event folder,
``DIR/<env>/<algo>-<policy>[-<tag>]/seed_<k>`` (named like the run folder), at step
``env_steps``, so ``tensorboard --logdir DIR`` shows every seed of every configuration as a
run, as for Stable-Baselines3. A column ``eval_<x>`` becomes the tag ``eval/<x>``, any other
column ``c`` (``env_steps`` aside: it is the step) ``train/c``; empty cells are left out;
TensorBoard keeps float32.

The rows are written as they are completed (each iteration, once its evaluation is in), and
only those beyond the last step already in the folder, so a resumed run adds no second point
for an iteration written before it stopped: the rows it re-computes after its checkpoint are
identical (docs/engine.md, determinism) and are not written again. A seed that starts afresh
(``--restart``, or no checkpoint yet), or whose events were written for another run folder,
has its old event files removed first. The writer only reads the rows: it draws no random
numbers and changes nothing of the run, so its results are the same with or without it.

TensorBoard itself is an optional dependency: ``pip install "htspg[tensorboard]"``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, Protocol

from htspg.errors import HtspgError
from htspg.runs.folder import run_dir

#: the file in an event folder naming the run folder whose rows it holds
OWNER_NAME = "htspg_run.json"
EVENTS_GLOB = "events.out.tfevents.*"
#: seconds between the writer's flushes to disk (TensorBoard reloads every 30 s by default)
FLUSH_SECS = 10


class SeedRows(Protocol):
    """What a board reads of a seed's run (:class:`htspg.runs.native.SeedRun`)."""

    seed: int
    folder: Path
    rows: list[dict[str, Any]]


def summary_writer() -> type:
    """``torch.utils.tensorboard.SummaryWriter``, or an :class:`HtspgError` naming the extra."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError as exc:
        raise HtspgError(
            "--tensorboard needs TensorBoard, which is not installed: "
            'pip install "htspg[tensorboard]" (from a checkout: '
            'pip install -c constraints.txt ".[tensorboard]")'
        ) from exc
    return SummaryWriter


def scalar_tag(column: str) -> str:
    """The TensorBoard tag of a progress column: ``eval_x`` → ``eval/x``, ``c`` → ``train/c``."""
    if column.startswith("eval_"):
        return "eval/" + column[len("eval_") :]
    return "train/" + column


def row_scalars(row: dict[str, Any]) -> Iterator[tuple[str, float]]:
    """The (tag, value) pairs of one progress row: every filled cell but the step."""
    for column, value in row.items():
        if column != "env_steps" and value is not None:
            yield scalar_tag(column), float(value)


class SeedBoard:
    """One seed's event folder, written with the rows beyond the last step it holds."""

    def __init__(self, folder: Path, run_folder: Path, fresh: bool) -> None:
        self.folder = folder
        self._writer: Any = None
        owner = {"run_folder": str(Path(run_folder).resolve())}
        if fresh or _read_owner(folder) != owner:
            try:
                self._clear()
                folder.mkdir(parents=True, exist_ok=True)
                (folder / OWNER_NAME).write_text(json.dumps(owner) + "\n")
            except OSError as exc:
                raise HtspgError(
                    f"cannot write TensorBoard events to {folder} ({exc.strerror or exc}); "
                    "choose another --tensorboard folder"
                ) from exc
            self.last_step = -1
        else:
            self.last_step = last_step(folder)

    def write(self, rows: Sequence[dict[str, Any]]) -> int:
        """Write the rows past ``last_step`` (in order); how many were written."""
        start = len(rows)  # the new rows are a tail (steps grow): look back from the end only
        while start > 0 and rows[start - 1]["env_steps"] > self.last_step:
            start -= 1
        new = rows[start:]
        if not new:
            return 0
        if self._writer is None:
            wait_for_a_later_second(self.folder)
            self._writer = summary_writer()(log_dir=str(self.folder), flush_secs=FLUSH_SECS)
        from tensorboard.compat.proto.summary_pb2 import Summary

        now = time.time()
        for row in new:
            # one event a row with a scalar per column: what add_scalar writes column by
            # column, at a fifth of its cost (which shows on the 1-D tasks' short iterations)
            values = [Summary.Value(tag=t, simple_value=v) for t, v in row_scalars(row)]
            step = int(row["env_steps"])
            self._writer.file_writer.add_summary(Summary(value=values), step, now)
            self.last_step = step
        return len(new)

    def close(self) -> None:
        """Flush and close the event file."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def _clear(self) -> None:
        for path in self.folder.glob(EVENTS_GLOB):
            path.unlink()
        (self.folder / OWNER_NAME).unlink(missing_ok=True)


class TensorBoardLog:
    """The event folders of one ``train`` call's seeds, under ``root``."""

    def __init__(self, root: Path, env: str, algo: str, policy: str, tag: str = "") -> None:
        summary_writer()  # fail at once, before any training, when TensorBoard is missing
        self.root, self.name = Path(root), (env, algo, policy, tag)
        self.boards: dict[int, SeedBoard] = {}

    def open(self, runs: Iterable[SeedRows]) -> None:
        """Open each seed's folder and write the rows it lacks (a resumed or finished run's
        checkpointed rows, when the folder is new or behind). A run without rows is fresh."""
        env, algo, policy, tag = self.name
        for run in runs:
            folder = run_dir(self.root, env, algo, policy, run.seed, tag)
            self.boards[run.seed] = SeedBoard(folder, run.folder, fresh=not run.rows)
        self.write(runs)

    def write(self, runs: Iterable[SeedRows]) -> None:
        """Write every run's rows not written yet."""
        for run in runs:
            self.boards[run.seed].write(run.rows)

    def close(self) -> None:
        """Flush and close every seed's event file."""
        for board in self.boards.values():
            board.close()


class NoLog:
    """What the runner writes to without ``--tensorboard``: nothing."""

    def open(self, runs: Iterable[SeedRows]) -> None:
        """Nothing to open."""

    def write(self, runs: Iterable[SeedRows]) -> None:
        """Nothing to write."""

    def close(self) -> None:
        """Nothing to close."""


def make_log(directory: str, env: str, algo: str, policy: str, tag: str) -> TensorBoardLog | NoLog:
    """The log a run's ``tensorboard`` field asks for: none when it is empty."""
    if not directory:
        return NoLog()
    return TensorBoardLog(Path(directory), env, algo, policy, tag)


def wait_for_a_later_second(folder: Path) -> None:
    """Sleep until a second later than the newest event file's in ``folder`` (at most one).

    TensorBoard reads a folder's event files in name order, and a name is
    ``events.out.tfevents.<time: 10 digits>.<host>.<pid>.<counter>`` with a process-wide
    counter that is not zero-padded: two files opened in the same second can sort against
    the order they were written in ("…10" before "…9", once other writers have pushed the
    counter past 9), and a resumed run's events would then be read before the earlier ones.
    A new file in a later second sorts after every file before it.
    """
    seconds = []
    for path in folder.glob(EVENTS_GLOB):
        field = path.name.split(".")[3:4]
        if field and field[0].isdigit():
            seconds.append(int(field[0]))
    delay = max(seconds, default=-1) + 1 - time.time()
    if delay > 0:
        time.sleep(delay)


def last_step(folder: Path) -> int:
    """The largest step of any scalar in the folder's event files (-1: none)."""
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader

    last = -1
    for path in sorted(folder.glob(EVENTS_GLOB)):
        for event in EventFileLoader(str(path)).Load():
            if event.HasField("summary") and event.summary.value:
                last = max(last, int(event.step))
    return last


def read_scalars(folder: Path) -> dict[str, list[tuple[int, float]]]:
    """Every scalar of a seed's event folder, tag → [(step, value)] in file order (for tests
    and quick looks; TensorBoard's own ``EventAccumulator`` reads the same)."""
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader
    from tensorboard.util import tensor_util

    out: dict[str, list[tuple[int, float]]] = {}
    for path in sorted(folder.glob(EVENTS_GLOB)):
        for event in EventFileLoader(str(path)).Load():
            for value in event.summary.value if event.HasField("summary") else ():
                number = float(tensor_util.make_ndarray(value.tensor))
                out.setdefault(value.tag, []).append((int(event.step), number))
    return out


def _read_owner(folder: Path) -> dict[str, Any] | None:
    try:
        owner = json.loads((folder / OWNER_NAME).read_text())
    except (OSError, ValueError):
        return None
    return owner if isinstance(owner, dict) else None


__all__ = [
    "NoLog",
    "SeedBoard",
    "TensorBoardLog",
    "last_step",
    "make_log",
    "read_scalars",
    "row_scalars",
    "scalar_tag",
    "summary_writer",
]
