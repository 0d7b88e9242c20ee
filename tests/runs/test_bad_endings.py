"""Runs that end badly, through the command line: a disk that fills up mid-run, and run
folders with a damaged file.

A refused write is one stderr line naming the file, the cause and what to do (exit status 2,
no traceback); nothing written before is damaged, no temporary file is left, and the same
command resumes once there is room, to exactly the numbers of an uninterrupted run. A damaged
summary.json, config.json, progress.csv or checkpoint is repaired by ``train`` where that is
exact, else one line with the way out; ``evaluate`` and ``plot`` leave the damaged seed out
with one warning line and go on with the others.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from run_numbers import numbers_of_run

from htspg.cli import main
from htspg.runs.files import load_checkpoint, read_json, read_progress

#: 12 iterations of 2 seeds, a checkpoint every 2: writes at iterations 2, 4, ..., 10 and 12
TRAIN = [
    "train",
    "--env",
    "pmc",
    "--seeds",
    "0-1",
    "--iterations",
    "12",
    "--batch-size",
    "4",
    "--eval-every",
    "4",
    "--eval-episodes",
    "4",
    "--final-eval-episodes",
    "10",
    "--checkpoint-every",
    "2",
]
SEEDS = ("seed_0", "seed_1")
NO_ROOM = "No space left on device; free some space (or choose another --out) and run the same"


def _train(out: Path) -> list[str]:
    return [*TRAIN, "--out", str(out)]


def _folder(out: Path, seed: str = "seed_0") -> Path:
    return out / "pmc" / "htspg-cauchy" / seed


def _one_line(err: str) -> str:
    """The single line written to stderr (the progress bar, redrawn with carriage returns and
    cleared, aside)."""
    assert "Traceback" not in err
    assert err.count("\n") == 1 and err.endswith("\n"), err
    return err.rstrip("\n").split("\r")[-1].strip()


def _check_readable(out: Path) -> None:
    """Every run file under ``out`` reads; no temporary file is left."""
    assert sorted(out.rglob("*.tmp")) == []
    for path in out.rglob("*"):
        if path.name == "checkpoint.npz":
            load_checkpoint(path)
        elif path.suffix == ".json":
            read_json(path)
        elif path.suffix == ".csv":
            read_progress(path)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The run trained in one go: the numbers every resumed run must reproduce."""
    out = tmp_path_factory.mktemp("whole")
    assert main(_train(out)) == 0
    return out


def _assert_same_numbers(out: Path, whole: Path) -> None:
    for seed in SEEDS:
        assert numbers_of_run(_folder(out, seed)) == numbers_of_run(_folder(whole, seed))


class _FullDisk:
    """A file whose writes fail as on a full disk."""

    def __init__(self, f: Any) -> None:
        self.f = f

    def __enter__(self) -> _FullDisk:
        return self

    def __exit__(self, *exc: object) -> None:
        self.f.close()

    def write(self, data: bytes) -> int:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def __getattr__(self, name: str) -> Any:
        return getattr(self.f, name)


def _fill_disk_at(
    monkeypatch: pytest.MonkeyPatch, target: Path, nth: int
) -> Callable[[], bytes | None]:
    """From the ``nth`` write of ``target`` on, the disk is full; returns what the file held
    just before the first refused write (None: it did not exist yet)."""
    real_fdopen, writes, before = os.fdopen, [0], [b"?"]

    def fdopen(fd: int, *args: Any, **kwargs: Any) -> Any:
        f = real_fdopen(fd, *args, **kwargs)
        written = Path(os.readlink(f"/proc/self/fd/{fd}"))
        if written.parent != target.parent or not written.name.startswith(f".{target.name}."):
            return f
        writes[0] += 1
        if writes[0] < nth:
            return f
        if writes[0] == nth:
            before[0] = target.read_bytes() if target.exists() else None  # type: ignore[assignment]
        return _FullDisk(f)

    monkeypatch.setattr(os, "fdopen", fdopen)
    return lambda: before[0]


@pytest.mark.parametrize(
    ("name", "nth"),
    [
        ("config.json", 1),  # before anything else is written
        ("checkpoint.npz", 2),  # the iteration-4 checkpoint
        ("progress.csv", 3),  # after the iteration-6 checkpoint: the table one behind it
        pytest.param("progress.csv", 6),  # the final one
        pytest.param("summary.json", 1),  # after the final checkpoint
    ],
)
def test_a_full_disk_mid_run_is_one_line_and_the_same_command_resumes(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    uninterrupted: Path,
    name: str,
    nth: int,
) -> None:
    out = tmp_path / "runs"
    target = _folder(out) / name
    held_before = _fill_disk_at(monkeypatch, target, nth)
    assert main(_train(out)) == 2
    line = _one_line(capsys.readouterr().err)
    assert line == (f"htspg: error: cannot write {target}: {NO_ROOM} command again to resume"), line
    _check_readable(out)
    before = held_before()
    assert before != b"?", "the refused write never happened"
    assert (target.read_bytes() if target.exists() else None) == before  # left as it was
    monkeypatch.undo()
    assert main(_train(out)) == 0
    _assert_same_numbers(out, uninterrupted)
    _check_readable(out)


def test_an_output_folder_already_full_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The write check before training: full is not "not writable", freeing space helps."""
    import tempfile

    def full(*args: Any, **kwargs: Any) -> Any:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(tempfile, "NamedTemporaryFile", full)
    out = tmp_path / "runs"
    assert main(_train(out)) == 2
    line = _one_line(capsys.readouterr().err)
    assert line == f"htspg: error: cannot write {out}: {NO_ROOM} command again to resume"


@pytest.fixture
def tiny_disk(tmp_path: Path) -> Iterator[Path]:
    """A real 256 KiB file system (a tmpfs; skipped where mounting is not permitted)."""
    folder = tmp_path / "disk"
    folder.mkdir()
    try:
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(folder)],
            capture_output=True,
            text=True,
            timeout=30,
        )
    except (OSError, subprocess.SubprocessError) as exc:
        pytest.skip(f"cannot mount a tmpfs here ({exc})")
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip() or done.returncode}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True, timeout=30)


def test_a_real_disk_filling_up_mid_run_then_freed_resumes_to_the_same_numbers(
    tiny_disk: Path, capsys: pytest.CaptureFixture[str], uninterrupted: Path
) -> None:
    """60 KiB free: the run starts and fills the disk with its checkpoints (about 96 KiB at
    the end); one line, and again while the disk is still full; once the ballast is deleted
    the same command finishes with the uninterrupted numbers."""
    ballast = tiny_disk / "ballast"
    ballast.write_bytes(b"\0" * (196 * 1024))
    out = tiny_disk / "runs"
    for _ in range(2):
        assert main(_train(out)) == 2
        line = _one_line(capsys.readouterr().err)
        assert line.startswith(f"htspg: error: cannot write {out}/pmc/htspg-cauchy/seed_")
        assert NO_ROOM in line
        _check_readable(out)
    assert any(_folder(out, s).joinpath("checkpoint.npz").exists() for s in SEEDS), "not mid-run"
    assert not all(_folder(out, s).joinpath("summary.json").exists() for s in SEEDS)
    ballast.unlink()
    assert main(_train(out)) == 0
    _assert_same_numbers(out, uninterrupted)
    _check_readable(out)


# --- damaged run folders --------------------------------------------------------------------

DAMAGES = {
    "truncated": lambda data: data[: len(data) // 2],
    "garbage": lambda data: b"\x00\xff\xfe not what was written \x80\x81" * 8,
}
EVALUATE = ["--episodes", "2", "--json"]


@pytest.fixture
def damaged(
    request: pytest.FixtureRequest, tmp_path: Path, uninterrupted: Path
) -> Iterator[tuple[Path, Path]]:
    """A copy of the finished run whose seed_0 has ``request.param`` = (file, damage) damaged;
    yields the output folder and the damaged file."""
    name, damage = request.param
    out = tmp_path / "runs"
    shutil.copytree(uninterrupted, out)
    path = _folder(out) / name
    path.write_bytes(DAMAGES[damage](path.read_bytes()))
    yield out, path


def _cases(*names: str) -> list[tuple[str, str]]:
    return [(n, d) for n in names for d in DAMAGES]


def _warnings(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("htspg: warning:")]


@pytest.mark.parametrize(
    "damaged", _cases("summary.json", "config.json", "progress.csv"), indirect=True
)
def test_plot_leaves_the_damaged_seed_out_with_one_warning(
    damaged: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    out, path = damaged
    png = out / "curves.png"
    assert main(["plot", str(out), "--out", str(png)]) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err
    (warning,) = _warnings(err)
    assert warning.startswith(f"htspg: warning: skipping {path.parent}: ")
    assert str(path) in warning and "delete" in warning
    assert png.stat().st_size > 0
    # the damaged seed alone: nothing is left to plot, one line
    assert main(["plot", str(path.parent), "--out", str(png)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith("htspg: error: ") and str(path) in line


@pytest.mark.parametrize("damaged", _cases("summary.json", "config.json"), indirect=True)
def test_evaluate_leaves_the_damaged_seed_out_with_one_warning(
    damaged: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    out, path = damaged
    assert main(["evaluate", str(out), *EVALUATE]) == 0
    captured = capsys.readouterr()
    (warning,) = _warnings(captured.err)
    assert warning.startswith(f"htspg: warning: skipping {path.parent}: cannot read {path}: ")
    assert [s["run_dir"] for s in json.loads(captured.out)["seeds"]] == [
        str(_folder(out, "seed_1"))
    ]
    assert main(["evaluate", str(path.parent), *EVALUATE]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith(f"htspg: error: cannot read {path}: ")


@pytest.mark.parametrize("damaged", _cases("progress.csv", "checkpoint.npz"), indirect=True)
def test_evaluate_needs_neither_the_table_nor_the_checkpoint_of_a_finished_run(
    damaged: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    """A finished run's final parameters are in its summary.json."""
    out, _ = damaged
    assert main(["evaluate", str(out), *EVALUATE]) == 0
    captured = capsys.readouterr()
    assert _warnings(captured.err) == [] and len(json.loads(captured.out)["seeds"]) == 2


@pytest.mark.parametrize("damaged", _cases("checkpoint.npz"), indirect=True)
def test_train_names_a_damaged_checkpoint_and_restart(
    damaged: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    out, path = damaged
    assert main(_train(out)) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith(f"htspg: error: checkpoint {path} is corrupt (")
    assert "delete it or run again with --restart" in line


@pytest.mark.parametrize("damaged", _cases("config.json"), indirect=True)
def test_train_writes_a_damaged_config_anew(
    damaged: tuple[Path, Path], capsys: pytest.CaptureFixture[str], uninterrupted: Path
) -> None:
    out, path = damaged
    assert main(_train(out)) == 0
    assert "Traceback" not in capsys.readouterr().err
    assert path.read_bytes() == (_folder(uninterrupted) / "config.json").read_bytes()
    _assert_same_numbers(out, uninterrupted)


@pytest.mark.parametrize("damaged", _cases("summary.json", "progress.csv"), indirect=True)
def test_train_writes_a_damaged_summary_or_table_anew_or_names_the_way_out(
    damaged: tuple[Path, Path], capsys: pytest.CaptureFixture[str], uninterrupted: Path
) -> None:
    """A finished seed's checkpoint holds all it takes to write both files again exactly
    (its final evaluation's stream is unused in it): wall time and all."""
    out, path = damaged
    assert main(_train(out)) == 0
    notes = [
        line for line in capsys.readouterr().err.splitlines() if line.startswith("htspg: note:")
    ]
    assert len(notes) == 1 and str(path) in notes[0]
    assert path.read_bytes() == (_folder(uninterrupted) / path.name).read_bytes()
    _check_readable(out)
