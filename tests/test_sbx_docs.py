"""docs/sbx.md's examples, run as written: the Python example prints what the docs quote, and
the ``htspg train --algo sbx-sac`` command ends with the lines they quote. (Apart from
tests/test_sbx.py so that a parallel run puts them on another worker than its fixtures.)"""

from __future__ import annotations

import shlex
from pathlib import Path

from docs_examples import run_example, run_fresh, section_example

DOCS = Path(__file__).resolve().parents[1] / "docs" / "sbx.md"
RUN_FOLDERS = "## Run folders: `htspg train --algo sbx-sac`"


def test_docs_example_runs_and_prints_what_the_docs_say(tmp_path: Path) -> None:
    """docs/sbx.md's example, run as written, prints the output the docs quote."""
    code, quoted = section_example(DOCS, "## Example")
    assert run_example(code, tmp_path) == quoted


def test_docs_run_folder_example_prints_what_the_docs_say(tmp_path: Path) -> None:
    """docs/sbx.md's ``htspg train --algo sbx-sac`` command, run as written, ends with the
    lines the docs quote, and writes the run folder they name."""
    command, quoted = section_example(DOCS, RUN_FOLDERS, language="shell")
    args = shlex.split(command)
    assert args[0] == "htspg"
    result = run_fresh(["-m", "htspg.cli", *args[1:]], tmp_path, timeout=600)
    lines = result.stderr.replace("\r", "\n").splitlines()
    printed = [line.split("   ")[-1].strip() for line in lines[-len(quoted) :]]
    assert printed == quoted
    assert (tmp_path / "runs" / "mario" / "sbx-sac-cauchy" / "seed_1" / "model.zip").exists()
