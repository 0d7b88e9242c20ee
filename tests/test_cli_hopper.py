"""The command line's Sparse Hopper options: demonstrations flags of train, and render."""

from __future__ import annotations

import ctypes.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from htspg.cli import main

HTSPG_SCRIPT = Path(sys.executable).parent / "htspg"
TINY = [
    "--iterations", "1", "--batch-size", "1", "--eval-every", "1", "--eval-episodes", "1",
    "--final-eval-episodes", "1",
]  # fmt: skip


def test_train_takes_the_demonstration_and_batch_flags(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--bc-warm-start, --bc-steps, --guidance, --max-kl, --delta0 and --min-batch-steps reach
    the run's config."""
    argv = ["train", "--env", "hopper", "--policy", "cauchy", *TINY, "--out", str(tmp_path)]
    assert main([*argv, "--bc-warm-start", "--bc-steps", "5", "--guidance", "0.2", "--json"]) == 0
    config = json.loads(capsys.readouterr().out)["config"]
    assert (config["bc_warm_start"], config["bc_steps"], config["algo_params"]["guidance"]) == (
        True,
        5,
        0.2,
    )
    logo = ["train", "--env", "hopper", "--algo", "logo", "--policy", "gaussian", *TINY]
    logo += ["--max-kl", "0.02", "--delta0", "0.005", "--min-batch-steps", "30"]
    assert main([*logo, "--out", str(tmp_path), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    params = result["config"]["algo_params"]
    assert (params["max_kl"], params["delta0"]) == (0.02, 0.005)
    assert result["seeds"][0]["env_steps"] >= 30


def test_guidance_with_logo_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    """The guidance term is HT-SPG's; asking LOGO for it is a one-line error."""
    argv = ["train", "--env", "hopper", "--algo", "logo", "--guidance", "0.1", *TINY]
    assert main(argv) == 2
    assert "guidance is a parameter of htspg, not of logo" in capsys.readouterr().err


@pytest.mark.skipif(
    ctypes.util.find_library("OSMesa") is None, reason="needs libosmesa6 (make render-deps)"
)
def test_render_writes_a_gif(tmp_path: Path) -> None:
    """`htspg render RUN_DIR --out FILE.gif` writes an animated GIF of the final policy."""
    assert main(["train", "--env", "hopper", *TINY, "--out", str(tmp_path)]) == 0
    run = next(tmp_path.rglob("seed_0"))
    gif = tmp_path / "hop.gif"
    done = subprocess.run(
        [str(HTSPG_SCRIPT), "render", str(run), "--out", str(gif), "--size", "64", "--every", "50"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert "steps survived" in done.stdout
    assert gif.read_bytes()[:6] == b"GIF89a"
    bad = subprocess.run(
        [str(HTSPG_SCRIPT), "render", str(run), "--out", str(tmp_path / "x.avi")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert bad.returncode == 2 and "must end in .gif or .mp4" in bad.stderr
    location = tmp_path / "location.gif"
    done = subprocess.run(
        [str(HTSPG_SCRIPT), "render", str(run), "--out", str(location), "--size", "64",
         "--every", "50", "--deterministic"],
        capture_output=True,
        text=True,
        check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert location.read_bytes()[:6] == b"GIF89a"


@pytest.mark.skipif(
    ctypes.util.find_library("OSMesa") is None, reason="needs libosmesa6 (make render-deps)"
)
def test_strip_with_gifs_names_each_episode(tmp_path: Path) -> None:
    """`python -m htspg.figures.render strip OUT.png LABEL=RUN --gifs DIR` writes the strip and one
    GIF per labelled episode, named from the label (which may hold "=", as ν=2 does)."""
    from htspg.figures.render import gif_name, strip_in_subprocess

    assert main(["train", "--env", "hopper", *TINY, "--out", str(tmp_path)]) == 0
    run = next(tmp_path.rglob("seed_0"))
    label = "LOGO (Student-t ν=2), best (seed 0)"
    survived = strip_in_subprocess(tmp_path / "strip.png", {label: run}, gif_dir=tmp_path / "gifs")
    assert survived[label] >= 1
    assert gif_name(label) == "logo-student-t-2-best-seed-0.gif"
    assert (tmp_path / "gifs" / gif_name(label)).read_bytes()[:6] == b"GIF89a"
    assert (tmp_path / "strip.png").stat().st_size > 1000
