"""Run-folder files read back: a damaged one is an error naming the file, what is wrong and
the way out; a summary that disagrees with its progress table is caught."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest

from htspg.errors import DamagedFileError, HtspgError
from htspg.runs import files

COLUMNS = ["iteration", "env_steps", "eval_success_rate", "wall_s"]
ROWS = [
    {"iteration": 0, "env_steps": 0, "eval_success_rate": 0.0, "wall_s": 0.1},
    {"iteration": 1, "env_steps": 40, "wall_s": 0.2},
    {"iteration": 2, "env_steps": 90, "eval_success_rate": 0.5, "wall_s": 0.3},
]


@pytest.fixture
def seed(tmp_path: Path) -> Path:
    """A finished seed folder: its progress table and the summary of its last row."""
    folder = tmp_path / "mario" / "htspg-cauchy" / "seed_0"
    files.write_progress(folder / "progress.csv", ROWS, COLUMNS)
    files.write_json(folder / "summary.json", {"iterations": 2, "env_steps": 90, "seed": 0})
    return folder


def test_progress_reads_back_as_written(seed: Path) -> None:
    rows = files.read_progress(seed / "progress.csv")
    assert rows[1] == {
        "iteration": 1.0,
        "env_steps": 40.0,
        "eval_success_rate": None,
        "wall_s": 0.2,
    }
    text = (seed / "progress.csv").read_text()
    assert files.progress_text(ROWS, COLUMNS) == text
    assert files.read_seed(seed) == (rows, {"iterations": 2, "env_steps": 90, "seed": 0})


@pytest.mark.parametrize(
    ("damage", "problem"),
    [
        (lambda b: b[: len(b) // 2], "is not valid JSON"),
        (lambda b: b"\x00\xff\xfe garbage \x80", "is not text (garbage bytes)"),
        (lambda b: b"", "is empty"),
        (lambda b: b"[1, 2]\n", "is not a run summary"),
        (lambda b: b'{"iterations": "2", "env_steps": 90}\n', "is not a run summary"),
    ],
)
def test_a_damaged_summary_names_the_file_the_problem_and_the_way_out(
    seed: Path, damage: object, problem: str
) -> None:
    path = seed / "summary.json"
    path.write_bytes(damage(path.read_bytes()))  # type: ignore[operator]
    with pytest.raises(DamagedFileError) as info:
        files.read_summary(path)
    message = str(info.value)
    assert message.startswith(f"cannot read {path}: it ") and problem in message
    assert f"delete {seed}" in message and "run the same htspg train command again" in message
    assert "\n" not in message
    assert info.value.path == path


def test_a_missing_json_file_is_named() -> None:
    with pytest.raises(DamagedFileError, match=r"cannot read /nowhere/x\.json: No such file"):
        files.read_json(Path("/nowhere/x.json"))


def test_other_json_files_get_no_run_folder_advice(tmp_path: Path) -> None:
    """A grid file is not a run folder's: no advice to delete a seed."""
    path = tmp_path / "grid.json"
    path.write_text("{oops")
    with pytest.raises(DamagedFileError) as info:
        files.read_json(path)
    assert str(info.value).startswith(f"cannot read {path}: it is not valid JSON (")
    assert "delete" not in str(info.value)


@pytest.mark.parametrize(
    ("damage", "problem"),
    [
        (lambda t: t[: t.index("\n", 60) + 8], "cut short (its last line has no end)"),
        (lambda t: t[: t.rindex(",0.5")] + "\n", "line 4 has 2 cells, the header 4"),
        (lambda t: t.replace("40", "4x0"), "line 3, column env_steps: '4x0' is not a number"),
        (lambda t: t.replace("0.2\n", "0.2,7\n"), "line 3 has 5 cells, the header 4"),
        (lambda t: t.split("\n")[0] + "\n", "it has a header but no rows"),
        (lambda t: "", "it is empty"),
        (lambda t: "hello,world\n1,2\n", "is not a progress table's header"),
        (lambda t: t.replace("1,40", ",40"), "line 3 has no iteration or env_steps"),
    ],
)
def test_a_damaged_progress_table_names_the_line_and_the_way_out(
    seed: Path, damage: object, problem: str
) -> None:
    path = seed / "progress.csv"
    path.write_text(damage(path.read_text()))  # type: ignore[operator]
    with pytest.raises(DamagedFileError) as info:
        files.read_progress(path)
    message = str(info.value)
    assert message.startswith(f"cannot read {path}: ") and problem in message
    assert f"delete {seed}" in message and "run the same htspg train command again" in message


def test_garbage_bytes_in_the_progress_table(seed: Path) -> None:
    (seed / "progress.csv").write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\xff")
    with pytest.raises(DamagedFileError, match="not text"):
        files.read_progress(seed / "progress.csv")


def test_a_summary_that_disagrees_with_its_progress_table_names_both_files(seed: Path) -> None:
    """A table cut after a whole row reads well: the summary of a later iteration catches it."""
    files.write_progress(seed / "progress.csv", ROWS[:2], COLUMNS)
    with pytest.raises(HtspgError) as info:
        files.read_seed(seed)
    message = str(info.value)
    assert message.startswith(f"{seed / 'summary.json'} and {seed / 'progress.csv'} disagree")
    assert "iteration 2 (90 env steps)" in message and "iteration 1 (40 env steps)" in message


def test_an_unfinished_seed_has_no_summary(seed: Path) -> None:
    (seed / "summary.json").unlink()
    rows, summary = files.read_seed(seed)
    assert len(rows) == 3 and summary is None


@pytest.mark.parametrize("content", [b"", b"garbage\xff" * 20, b"PK\x03\x04cut"])
def test_a_damaged_checkpoint_names_the_way_out(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "seed_0" / "checkpoint.npz"
    files.save_checkpoint(path, {"state_theta": np.zeros(3)}, {"iteration": 1})
    path.write_bytes(content)
    with pytest.raises(HtspgError, match=rf"checkpoint {path} is corrupt .*--restart"):
        files.load_checkpoint(path)


def test_damaged_file_errors_survive_pickling(tmp_path: Path) -> None:
    error = DamagedFileError(tmp_path / "summary.json", "it is empty", "delete it")
    again = pickle.loads(pickle.dumps(error))
    assert (str(again), again.path, again.problem) == (str(error), error.path, "it is empty")
