"""The docs' runnable examples: a section's python (or shell) block, the output block quoted
after it, and the block run in a fresh interpreter, so a test can check the docs say what it
prints."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path


def section_example(doc: Path, heading: str, language: str = "python") -> tuple[str, list[str]]:
    """The ``language`` block of the section of ``doc`` headed ``heading`` (up to the next
    ``##`` heading) and the lines of the output block quoted after it."""
    text = doc.read_text()
    start = text.index(f"\n{heading}") + 1
    end = text.find("\n## ", start + 1)
    section = text[start : end if end >= 0 else len(text)]
    code = re.search(rf"```{language}\n(.*?)```", section, re.S)
    assert code, f"{doc.name}'s section {heading!r} has a {language} example"
    output = re.search(r"```\n(.*?)```", section[code.end() :], re.S)
    assert output, f"{doc.name}'s section {heading!r} quotes the example's output"
    return code.group(1), output.group(1).strip().splitlines()


def run_fresh(args: list[str], cwd: Path, timeout: float = 900) -> subprocess.CompletedProcess:
    """Run this interpreter with ``args`` as a fresh process (one thread) in ``cwd``, its
    output captured as text; it must succeed."""
    result = subprocess.run(
        [sys.executable, *args],
        cwd=cwd,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert result.returncode == 0, result.stderr
    return result


def run_example(code: str, cwd: Path) -> list[str]:
    """Run ``code`` in a fresh interpreter (one thread) in ``cwd``; the lines it prints."""
    return run_fresh(["-c", code], cwd).stdout.strip().splitlines()
