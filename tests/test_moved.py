"""The old import paths of the modules that moved into htspg.runs, htspg.engine and
htspg.figures: each still imports, warns once naming the new home, and is the new module."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

from htspg.moved import MOVED


@pytest.mark.parametrize("old", sorted(MOVED))
def test_an_old_path_is_the_new_module_with_a_warning(old: str) -> None:
    """``import htspg.experiments.config`` hands back ``htspg.runs.config`` itself."""
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=f"{old} has moved to {MOVED[old]}"):
        module = importlib.import_module(old)
    assert module is importlib.import_module(MOVED[old])


def test_the_readme_snippets_old_imports_still_work() -> None:
    """A script written against the flat layout runs, its first import warning at its line."""
    code = (
        "import warnings; warnings.simplefilter('always')\n"
        "from htspg.experiments.config import make_config\n"
        "from htspg.experiments.training import train\n"
        "from htspg.runs import make_config as new\n"
        "print(make_config is new, train.__module__)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.split() == ["True", "htspg.runs.train"]
    assert "<string>:2: DeprecationWarning: htspg.experiments.config has moved" in done.stderr
