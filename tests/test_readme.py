"""The README's Stable-Baselines3 example runs as written and prints what the README says."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

README = Path(__file__).resolve().parents[1] / "README.md"
SECTION = "## Using heavy-tailed policies in Stable-Baselines3"


def _sb3_example() -> tuple[str, list[str]]:
    """The section's python block and the outputs the text after it quotes."""
    text = README.read_text()
    section = text[text.index(SECTION) :]
    section = section[: section.index("\n## ", len(SECTION))]
    code = re.search(r"```python\n(.*?)```", section, re.S)
    assert code, "the section has a python example"
    quoted = re.findall(
        r"`((?:before|after|loaded)[^`]*)`", section[code.end() :].replace("\n", " ")
    )
    return code.group(1), quoted


def test_readme_sb3_example_runs_and_prints_what_the_readme_quotes(tmp_path: Path) -> None:
    code, quoted = _sb3_example()
    assert len(quoted) == 3, quoted
    result = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    lines = [" ".join(line.split()) for line in result.stdout.splitlines()]
    assert lines == [" ".join(q.split()) for q in quoted]
    assert (tmp_path / "ppo_cauchy_mario.zip").exists()
