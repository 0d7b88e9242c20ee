"""The README's Stable-Baselines3 example runs as written and prints what the README says."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from docs_examples import run_fresh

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
    result = run_fresh(["-c", code], tmp_path, timeout=600)
    lines = [" ".join(line.split()) for line in result.stdout.splitlines()]
    assert lines == [" ".join(q.split()) for q in quoted]
    assert (tmp_path / "ppo_cauchy_mario.zip").exists()
