"""The one exception type the command line turns into a single clear line, and the two
kinds of it that name a file: one that cannot be written and one that cannot be read."""

from __future__ import annotations

from pathlib import Path


class HtspgError(Exception):
    """A user-facing error: bad input, a corrupt checkpoint, a diverged run.

    The message names the offending value and what is allowed; the CLI prints it as one line
    and exits non-zero instead of showing a traceback.
    """


class WriteError(HtspgError):
    """A file that could not be written (a full disk, a quota, a read-only folder): the
    message names the file, the cause and what to do; ``errno`` is the operating system's."""

    def __init__(self, message: str, path: Path | str, errno: int | None) -> None:
        # every value in args, so that the error survives pickling (process pools, Ray)
        super().__init__(message, path, errno)
        self.path, self.errno = Path(path), errno

    def __str__(self) -> str:
        return str(self.args[0])


class DamagedFileError(HtspgError):
    """A file of a run folder that cannot be read: its path, what is wrong with it and the
    way out (delete it, train again, ``--restart``)."""

    def __init__(self, path: Path | str, problem: str, way_out: str = "") -> None:
        super().__init__(path, problem, way_out)  # every value in args: picklable
        self.path, self.problem, self.way_out = Path(path), problem, way_out

    def __str__(self) -> str:
        text = f"cannot read {self.path}: {self.problem}"
        return f"{text}; {self.way_out}" if self.way_out else text


def choice_error(kind: str, value: object, allowed: list[str] | tuple[str, ...]) -> HtspgError:
    """An error for an unknown name, listing the names that are allowed."""
    return HtspgError(f"unknown {kind} {value!r}; allowed: {', '.join(sorted(allowed))}")
