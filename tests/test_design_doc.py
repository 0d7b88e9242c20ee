"""docs/design.md's lists that the code also holds, checked against the code: the table of
the figures (made from the catalog) and the table of every learner's hyperparameters."""

from __future__ import annotations

import re
from pathlib import Path

from htspg.figures.catalog import describe
from htspg.params import params_of
from htspg.runs.learners import learner_names, params_class

DESIGN = Path(__file__).resolve().parents[1] / "docs" / "design.md"
FIGURES_BEGIN = "<!-- the figures: made by htspg.figures.catalog.describe.figure_table() -->"
FIGURES_END = "<!-- end of the figures -->"
FIELDS_HEADER = "| `--algo` | fields (default) |"


def test_the_table_of_figures_is_the_catalogs() -> None:
    """The block between the markers is what the catalog says of its figures now (print
    ``describe.figure_table()`` and paste it there after changing a figure)."""
    text = DESIGN.read_text()
    assert FIGURES_BEGIN in text and FIGURES_END in text
    block = text.split(FIGURES_BEGIN, 1)[1].split(FIGURES_END, 1)[0]
    assert block.strip("\n") + "\n" == describe.figure_table()


def _field_rows() -> dict[str, str]:
    lines = DESIGN.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip() == FIELDS_HEADER)
    rows: dict[str, str] = {}
    for line in lines[start + 2 :]:
        if not line.strip().startswith("|"):
            break
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        rows[cells[0].strip("`")] = cells[1]
    return rows


def test_the_table_of_hyperparameters_names_every_field_of_every_learner() -> None:
    """One row per learner, naming exactly its dataclass's fields (a row starting
    ``TRPO's, and`` adds its own to TRPO's)."""
    rows = _field_rows()
    assert list(rows) == learner_names()
    for algo, cell in rows.items():
        named = set(re.findall(r"`([a-z_0-9]+)`", cell))
        if cell.startswith("TRPO's, and"):
            named |= {p.name for p in params_of(params_class("trpo"))}
        assert named == {p.name for p in params_of(params_class(algo))}, algo
