"""The command line: train --json, one-line errors, list, evaluate and plot (docs/design.md §6)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from htspg.algorithms import ALGORITHMS
from htspg.cli import main
from htspg.distributions import family_names

HTSPG_SCRIPT = Path(sys.executable).parent / "htspg"
TINY = [
    "--iterations",
    "4",
    "--batch-size",
    "2",
    "--eval-every",
    "2",
    "--eval-episodes",
    "2",
    "--final-eval-episodes",
    "5",
]


def _train_args(out: Path, *extra: str) -> list[str]:
    return ["train", "--env", "mario", "--seeds", "0-1", *TINY, "--out", str(out), *extra]


def _run(argv: list[str]) -> int:
    """main(argv), with argparse's SystemExit turned into its exit code."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def _check_json_result(obj: dict, seeds: list[int]) -> None:
    assert (obj["env"], obj["algo"], obj["policy"]) == ("mario", "htspg", "cauchy")
    assert [s["seed"] for s in obj["seeds"]] == seeds
    assert obj["env_steps"] == sum(s["env_steps"] for s in obj["seeds"]) > 0
    assert obj["wall_s"] >= 0
    for s in obj["seeds"]:
        assert 0.0 <= s["final_success_rate"] <= 1.0
        assert "final_mean_return" in s


def test_train_json_prints_one_object_on_stdout(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """train --json: exactly one JSON object on stdout, the progress bar on stderr."""
    assert main(_train_args(tmp_path, "--json")) == 0
    out, err = capsys.readouterr()
    lines = out.splitlines()
    assert len(lines) == 1
    _check_json_result(json.loads(lines[0]), [0, 1])
    assert "mario" in err  # the progress bar's label
    assert (tmp_path / "mario" / "htspg-cauchy" / "seed_1" / "summary.json").is_file()


def test_train_without_json_reports_on_stderr(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Without --json nothing goes to stdout; a line per seed goes to stderr."""
    assert main(_train_args(tmp_path)) == 0
    out, err = capsys.readouterr()
    assert out == ""
    assert "seed 0: final success rate" in err and "seed 1: final success rate" in err


def test_console_script_train_json(tmp_path: Path) -> None:
    """The installed `htspg` script prints only the JSON object on stdout."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(
        [str(HTSPG_SCRIPT), *_train_args(tmp_path, "--json")],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    _check_json_result(json.loads(proc.stdout), [0, 1])
    assert proc.stdout.count("\n") == 1
    assert "Traceback" not in proc.stderr


def test_console_script_bad_input_is_one_line(tmp_path: Path) -> None:
    """A usage error from the real script is one stderr line, exit status 2."""
    proc = subprocess.run(
        [str(HTSPG_SCRIPT), "train", "--batch-size", "0", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "batch_size=0" in proc.stderr


@pytest.mark.parametrize(
    ("flags", "mentions"),
    [
        (["--env", "nope"], ["'nope'", "mario", "pmc"]),
        (["--algo", "nope"], ["'nope'", "htspg", "rpg"]),
        (["--policy", "nope"], ["'nope'", "cauchy", "gaussian"]),
        (["--batch-size", "-3"], ["batch_size=-3", ">= 1"]),
        (["--batch-size", "0"], ["batch_size=0 must be", ">= 1"]),
        (["--alpha", "0.5"], ["alpha is a parameter of storm-pg", "not of htspg"]),
        (["--independent-batches", "--algo", "rpg"], ["independent_batches", "htspg"]),
        (["--batch-size", "two"], ["--batch-size", "'two'", "integer"]),
        (["--gamma", "1.5"], ["gamma=1.5", "(0, 1)"]),
        (["--sigma", "0"], ["sigma=0.0", "> 0"]),
        (["--lr", "abc"], ["--lr", "'abc'", "number"]),
        (["--seeds", "x"], ["'x'", "0-9"]),
        (["--seeds", "3-1"], ["'3-1'", "empty"]),
        (["--location", "conv"], ["'conv'", "linear", "mlp"]),
    ],
)
def test_bad_train_inputs_fail_with_one_clear_line(
    flags: list[str], mentions: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Each bad input exits non-zero with one stderr line naming the value and what is allowed."""
    code = _run(["train", *TINY, "--out", str(tmp_path), *flags])
    out, err = capsys.readouterr()
    assert code != 0
    assert out == ""
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("htspg")
    for text in mentions:
        assert text in lines[0], (text, lines[0])
    assert not (tmp_path / "mario").exists()


def test_unwritable_out_fails_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An --out under a regular file is one clear error line."""
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    code = _run(_train_args(blocker / "runs"))
    _, err = capsys.readouterr()
    assert code == 2
    assert err.strip().count("\n") == 0
    assert str(blocker / "runs") in err and "--out" in err


def test_corrupt_checkpoint_fails_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A damaged checkpoint is one line naming the file and --restart; --restart recovers."""
    assert main(_train_args(tmp_path)) == 0
    ckpt = tmp_path / "mario" / "htspg-cauchy" / "seed_1" / "checkpoint.npz"
    ckpt.write_bytes(b"\x89garbage" * 50)
    capsys.readouterr()
    code = _run(_train_args(tmp_path, "--iterations", "6"))
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.strip().count("\n") == 0 and "Traceback" not in err
    assert str(ckpt) in err and "--restart" in err
    assert main(_train_args(tmp_path, "--restart", "--json")) == 0
    _check_json_result(json.loads(capsys.readouterr().out), [0, 1])


def test_list_names_tasks_algorithms_and_policies(capsys: pytest.CaptureFixture[str]) -> None:
    """`htspg list` names the figures, every task (with its id), algorithm and family."""
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "figures" in out
    for name in ("mario", "pmc", "pendulum", "htspg/Mario1D-v0", *ALGORITHMS, *family_names()):
        assert name in out, name


def test_evaluate_and_plot_a_finished_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """evaluate --json reports every seed folder; plot writes a non-empty PNG."""
    runs = tmp_path / "runs"
    assert main(_train_args(runs)) == 0
    capsys.readouterr()

    config_dir = runs / "mario" / "htspg-cauchy"
    assert main(["evaluate", str(config_dir), "--episodes", "3", "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["episodes"] == 3
    assert [Path(s["run_dir"]).name for s in obj["seeds"]] == ["seed_0", "seed_1"]
    for s in obj["seeds"]:
        assert 0.0 <= s["success_rate"] <= 1.0 and 1 <= s["episode_length"] <= 200
        # the deterministic policy too, on the same initial states
        assert 0.0 <= s["det_success_rate"] <= 1.0 and 1 <= s["det_episode_length"] <= 200
    assert main(["evaluate", str(config_dir), "--episodes", "3"]) == 0
    text = capsys.readouterr().out
    assert text.count("; deterministic: success rate") == 2
    # One seed folder alone, evaluated twice with the same --seed: the same numbers.
    single = str(config_dir / "seed_0")
    assert main(["evaluate", single, "--episodes", "3", "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert main(["evaluate", single, "--episodes", "3", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == first
    assert first["seeds"] == obj["seeds"][:1]

    assert main(["plot", str(runs)]) == 0
    _, err = capsys.readouterr()
    png = runs / "curves.png"
    assert png.is_file() and png.stat().st_size > 1000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert str(png) in err


def test_evaluate_without_runs_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """evaluate on a folder holding no runs names it, in one line."""
    code = _run(["evaluate", str(tmp_path), "--json"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.strip().count("\n") == 0 and str(tmp_path) in err
