"""Run folders on disk: atomic writes, progress tables, checkpoints (docs/design.md §6).

A run of one seed lives in ``OUT/<env>/<algo>-<policy>/seed_<k>/`` with ``config.json``,
``progress.csv``, ``summary.json`` and ``checkpoint.npz``. Every file is written to a
temporary file, fsynced and renamed over the old one, so a killed run never leaves a
half-written file behind.
"""

from __future__ import annotations

import csv
import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

# the atomic writers live below every module that writes files; re-exported here for the
# callers of the run folders
from htspg.atomic import atomic_write_bytes, atomic_write_text
from htspg.errors import DamagedFileError, HtspgError

CHECKPOINT_FORMAT = 1
CHECKPOINT_NAME = "checkpoint.npz"


#: the files of a run folder that :func:`way_out` knows what to do about
RUN_FILES = ("config.json", "progress.csv", "summary.json")
#: the columns every progress table has
PROGRESS_KEYS = ("iteration", "env_steps")


def way_out(path: Path) -> str:
    """What to do about a run-folder file that cannot be read ("" for other files).

    The same train command writes each of them anew: config.json every time, summary.json and
    progress.csv of a finished seed from its checkpoint (an SB3 peer's seed, which has none,
    is trained over).
    """
    path = Path(path)
    if path.name not in RUN_FILES:
        return ""
    source = "" if path.name == "config.json" else f" from {CHECKPOINT_NAME}"
    return (
        f"run the same htspg train command again to write it anew{source}, or delete "
        f"{path.parent} to train that seed over"
    )


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def read_json(path: Path, advice: str | None = None) -> Any:
    """Read a JSON file; a missing, unreadable or corrupt one raises a
    :class:`~htspg.errors.DamagedFileError` naming it, what is wrong and ``advice`` (by
    default :func:`way_out` for the files of a run folder)."""
    path = Path(path)
    advice = way_out(path) if advice is None else advice
    text = _read_text(path, advice)
    if not text.strip():
        raise DamagedFileError(path, "it is empty", advice)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise DamagedFileError(path, f"it is not valid JSON ({exc})", advice) from exc


def _read_text(path: Path, advice: str) -> str:
    """A file's text; one that cannot be read or is not text is a DamagedFileError."""
    try:
        return path.read_bytes().decode()
    except OSError as exc:
        raise DamagedFileError(path, exc.strerror or str(exc), advice) from exc
    except UnicodeDecodeError as exc:
        raise DamagedFileError(path, "it is not text (garbage bytes)", advice) from exc


def read_summary(path: Path) -> dict[str, Any]:
    """Read a ``summary.json``: a JSON object whose ``iterations`` and ``env_steps`` are
    integers, else a :class:`~htspg.errors.DamagedFileError`."""
    summary = read_json(path)
    if not (
        isinstance(summary, dict)
        and all(_is_int(summary.get(key)) for key in ("iterations", "env_steps"))
    ):
        raise DamagedFileError(
            path,
            "it is not a run summary (a JSON object with integer iterations and env_steps)",
            way_out(path),
        )
    return summary


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def progress_text(rows: list[dict[str, Any]], columns: list[str]) -> str:
    """The text of a progress table, exactly as :func:`write_progress` writes it."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({c: _cell(row.get(c)) for c in columns})
    return buf.getvalue()


def write_progress(path: Path, rows: list[dict[str, Any]], columns: list[str]) -> None:
    """Write the progress table, one row an iteration, atomically."""
    atomic_write_text(path, progress_text(rows, columns))


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def read_progress(path: Path) -> list[dict[str, float | None]]:
    """Read a progress table back; empty cells become ``None``.

    A missing, unreadable, cut-short or garbled table (no rows, a row with too few or too
    many cells, a cell that is not a number) raises a :class:`~htspg.errors.DamagedFileError`
    naming the file, the line and the way out.
    """
    path = Path(path)
    advice = way_out(path)
    text = _read_text(path, advice)
    try:
        lines = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise DamagedFileError(path, f"it is not a CSV table ({exc})", advice) from exc
    if not lines:
        raise DamagedFileError(path, "it is empty", advice)
    if not text.endswith("\n"):  # every line is written whole: a table cut in a cell ends here
        raise DamagedFileError(path, "it is cut short (its last line has no end)", advice)
    header = lines[0]
    if not set(PROGRESS_KEYS) <= set(header):
        raise DamagedFileError(
            path,
            f"its first line is not a progress table's header ({', '.join(PROGRESS_KEYS)}, ...)",
            advice,
        )
    if len(lines) < 2:
        raise DamagedFileError(path, "it has a header but no rows", advice)
    return [_progress_row(path, header, cells, n, advice) for n, cells in enumerate(lines[1:], 2)]


def _progress_row(
    path: Path, header: list[str], cells: list[str], line: int, advice: str
) -> dict[str, float | None]:
    """Line ``line`` of a progress table as numbers, or the error saying what is wrong."""
    if len(cells) != len(header):
        raise DamagedFileError(
            path,
            f"line {line} has {len(cells)} cells, the header {len(header)} (cut short or garbled)",
            advice,
        )
    row: dict[str, float | None] = {}
    for key, cell in zip(header, cells, strict=True):
        try:
            row[key] = float(cell) if cell != "" else None
        except ValueError:
            raise DamagedFileError(
                path, f"line {line}, column {key}: {cell!r} is not a number", advice
            ) from None
    if row["iteration"] is None or row["env_steps"] is None:
        raise DamagedFileError(path, f"line {line} has no iteration or env_steps", advice)
    return row


def check_summary_matches(folder: Path, summary: dict[str, Any], rows: list[dict]) -> None:
    """Raise an :class:`~htspg.errors.HtspgError` naming both files when a seed's
    ``summary.json`` is not of the iteration its ``progress.csv`` ends at (a table cut short,
    or a summary left from a smaller budget): their numbers must not be mixed."""
    last = rows[-1]
    if (float(summary["iterations"]), float(summary["env_steps"])) == (
        last["iteration"],
        last["env_steps"],
    ):
        return
    summary_path, progress_path = Path(folder) / "summary.json", Path(folder) / "progress.csv"
    raise HtspgError(
        f"{summary_path} and {progress_path} disagree: the summary is of iteration "
        f"{summary['iterations']} ({summary['env_steps']} env steps), the progress table ends at "
        f"iteration {last['iteration']:g} ({last['env_steps']:g} env steps); "
        f"{way_out(summary_path)}"
    )


def read_seed(folder: Path) -> tuple[list[dict[str, float | None]], dict[str, Any] | None]:
    """A seed folder's progress rows and its summary (None while it is unfinished), the one
    checked against the other; any file that cannot be read, or the two disagreeing, raises
    an :class:`~htspg.errors.HtspgError` naming the file(s) and the way out."""
    folder = Path(folder)
    rows = read_progress(folder / "progress.csv")
    if not (folder / "summary.json").exists():
        return rows, None
    summary = read_summary(folder / "summary.json")
    check_summary_matches(folder, summary, rows)
    return rows, summary


def save_checkpoint(path: Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    """Save arrays and JSON metadata into one ``.npz``, atomically."""
    buf = io.BytesIO()
    meta = {"format": CHECKPOINT_FORMAT, **meta}
    np.savez(buf, __meta__=np.array(json.dumps(meta)), **arrays)
    atomic_write_bytes(path, buf.getvalue())


def load_checkpoint(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Load a checkpoint; a corrupt or foreign file gives an error naming it and the way out."""
    hint = f"delete it or run again with --restart to start {Path(path).parent} over"
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files if k != "__meta__"}
            meta = json.loads(str(data["__meta__"]))
    # an empty file is an EOFError, garbage a ValueError or BadZipFile, a cut one any of them
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise HtspgError(f"checkpoint {path} is corrupt ({exc}); {hint}") from exc
    if meta.get("format") != CHECKPOINT_FORMAT:
        raise HtspgError(
            f"checkpoint {path} has format {meta.get('format')!r}, this htspg reads "
            f"{CHECKPOINT_FORMAT}; {hint}"
        )
    return arrays, meta
