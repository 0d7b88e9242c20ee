"""Atomic file writes: readers see the old file or the new one, never half of one.

Below everything that writes files (run folders, figures, frame strips), importing nothing
of htspg but its error types. A write the operating system refuses (a full disk, a quota, a
read-only or forbidden folder) raises a :class:`~htspg.errors.WriteError` naming the file,
the cause and what to do; the temporary file is removed and the old file is left as it was,
so the same command can run again once the cause is gone.
"""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

from htspg.errors import WriteError

#: no room left: once some is freed, the same command resumes
NO_ROOM = frozenset({errno.ENOSPC, errno.EDQUOT})
#: the folder refuses writes: only another folder helps
NOT_WRITABLE = {errno.EROFS: "read-only", errno.EACCES: "not writable", errno.EPERM: "not writable"}


def write_error(path: Path, exc: OSError) -> WriteError:
    """The error for ``path`` that could not be written because of ``exc``: the file, the
    cause and what to do, as one line."""
    cause = exc.strerror or str(exc)
    if exc.errno in NO_ROOM:
        advice = (
            "free some space (or choose another --out) and run the same command again to resume"
        )
    elif exc.errno in NOT_WRITABLE:
        advice = f"the folder is {NOT_WRITABLE[exc.errno]}; choose another --out"
    else:
        advice = "fix that and run the same command again to resume"
    return WriteError(f"cannot write {path}: {cause}; {advice}", path, exc.errno)


def make_dirs(folder: Path, for_file: Path | None = None) -> None:
    """``mkdir -p folder``; a refusal is a :class:`WriteError` naming ``for_file`` (the file
    the folder is made for) or the folder."""
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise write_error(Path(for_file or folder), exc) from exc


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old file or the new one, never half.

    Raises :class:`WriteError` when the operating system refuses the write (any ``OSError``);
    the temporary file is removed and ``path`` keeps its old content.
    """
    path = Path(path)
    make_dirs(path.parent, path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise write_error(path, exc) from exc
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o666 & ~_umask())  # mkstemp makes 0600: the usual mode
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        # a failed removal must not hide the error that matters (the disk is full, say)
        with suppress(OSError):
            Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise write_error(path, exc) from exc
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: Path, text: str) -> None:
    """:func:`atomic_write_bytes` for UTF-8 text."""
    atomic_write_bytes(path, text.encode())


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary file beside ``path`` (same folder, same suffix) for a writer that takes a
    file name — imageio's MP4 writer, which picks its format by the suffix. When the block
    ends without error the file is flushed to disk and renamed over ``path``; otherwise it is
    removed and ``path`` keeps its old content. A refusal of the operating system is a
    :class:`WriteError` naming ``path``.
    """
    path = Path(path)
    make_dirs(path.parent, path)
    try:
        fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
        os.close(fd)
    except OSError as exc:
        raise write_error(path, exc) from exc
    tmp = Path(name)
    try:
        yield tmp
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600: the usual mode
        os.replace(tmp, path)
    except BaseException as exc:
        with suppress(OSError):
            tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise write_error(path, exc) from exc
        raise
