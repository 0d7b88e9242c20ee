"""The one exception type the command line turns into a single clear line."""


class HtspgError(Exception):
    """A user-facing error: bad input, a corrupt checkpoint, a diverged run.

    The message names the offending value and what is allowed; the CLI prints it as one line
    and exits non-zero instead of showing a traceback.
    """


def choice_error(kind: str, value: object, allowed: "list[str] | tuple[str, ...]") -> HtspgError:
    """An error for an unknown name, listing the names that are allowed."""
    return HtspgError(f"unknown {kind} {value!r}; allowed: {', '.join(sorted(allowed))}")
