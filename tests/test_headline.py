"""The paper's headline holds in this code, with nothing but the defaults (slow: `make
test-slow`): HT-SPG with a Cauchy policy collects 1D Mario's coin."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from htspg.cli import main


@pytest.mark.slow
def test_htspg_cauchy_solves_mario_with_the_defaults(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`htspg train --env mario --algo htspg --policy cauchy --seeds 0-9`: a final success
    rate of at least 0.9 in at least 9 of the 10 seeds."""
    argv = ["train", "--env", "mario", "--algo", "htspg", "--policy", "cauchy"]
    assert main([*argv, "--seeds", "0-9", "--out", str(tmp_path), "--json"]) == 0
    seeds = json.loads(capsys.readouterr().out)["seeds"]
    solved = [s["seed"] for s in seeds if s["final_success_rate"] >= 0.9]
    assert len(solved) >= 9, [s["final_success_rate"] for s in seeds]
