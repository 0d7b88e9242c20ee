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
from htspg.errors import HtspgError

CHECKPOINT_FORMAT = 1
CHECKPOINT_NAME = "checkpoint.npz"


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def read_json(path: Path) -> Any:
    """Read a JSON file, with a clear error when it is corrupt."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise HtspgError(f"cannot read {path}: {exc}") from exc


def write_progress(path: Path, rows: list[dict[str, Any]], columns: list[str]) -> None:
    """Write the progress table, one row an iteration, atomically."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({c: _cell(row.get(c)) for c in columns})
    atomic_write_text(path, buf.getvalue())


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def read_progress(path: Path) -> list[dict[str, float | None]]:
    """Read a progress table back; empty cells become ``None``."""
    with open(path, newline="") as f:
        return [
            {k: (float(v) if v != "" else None) for k, v in row.items()}
            for row in csv.DictReader(f)
        ]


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
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
        raise HtspgError(f"checkpoint {path} is corrupt ({exc}); {hint}") from exc
    if meta.get("format") != CHECKPOINT_FORMAT:
        raise HtspgError(
            f"checkpoint {path} has format {meta.get('format')!r}, this htspg reads "
            f"{CHECKPOINT_FORMAT}; {hint}"
        )
    return arrays, meta
