"""docs/sbx.md's examples, run as written: the Python example prints what the docs quote, and
the ``htspg train --algo sbx-sac`` command ends with the lines they quote. (Apart from
tests/test_sbx.py so that a parallel run puts them on another worker than its fixtures.)"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

from docs_examples import run_example, section_example

DOCS = Path(__file__).resolve().parents[1] / "docs" / "sbx.md"


def test_docs_example_runs_and_prints_what_the_docs_say(tmp_path: Path) -> None:
    """docs/sbx.md's example, run as written, prints the output the docs quote."""
    code, quoted = section_example(DOCS, "## Example")
    assert run_example(code, tmp_path) == quoted


def test_docs_run_folder_example_prints_what_the_docs_say(tmp_path: Path) -> None:
    """docs/sbx.md's ``htspg train --algo sbx-sac`` command, run as written, ends with the
    lines the docs quote, and writes the run folder they name."""
    text = DOCS.read_text()
    section = text[text.index("## Run folders") :]
    shell = re.search(r"```shell\n(.*?)\n```", section, re.S)
    command = shell.group(1)
    output = re.search(r"```\n(.*?)```", section[shell.end() :], re.S)
    quoted = output.group(1).strip().splitlines()
    args = shlex.split(command)
    assert args[0] == "htspg"
    result = subprocess.run(
        [sys.executable, "-m", "htspg.cli", *args[1:]],
        cwd=tmp_path,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    lines = result.stderr.replace("\r", "\n").splitlines()
    printed = [line.split("   ")[-1].strip() for line in lines[-len(quoted) :]]
    assert printed == quoted
    assert (tmp_path / "runs" / "mario" / "sbx-sac-cauchy" / "seed_1" / "model.zip").exists()

