"""The numbers of a run, for the tests that stop, kill or starve a run and resume it."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any


def numbers_of_run(folder: Path) -> tuple[list[list[str]], dict[str, Any]]:
    """progress.csv (as written) and summary.json of a seed folder, wall_s dropped: what a
    stopped-and-resumed run must reproduce exactly."""
    with open(folder / "progress.csv", newline="") as f:
        rows = list(csv.reader(f))
    wall = rows[0].index("wall_s")
    summary = json.loads((folder / "summary.json").read_text())
    summary.pop("wall_s")
    return [r[:wall] + r[wall + 1 :] for r in rows], summary
