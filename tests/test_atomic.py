"""Atomic writes: the new file whole, the usual mode, nothing left behind on failure; a write
the system refuses (full disk, quota, read-only or forbidden folder) is one clear error."""

from __future__ import annotations

import errno
import os
import pickle
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from htspg import atomic
from htspg.atomic import atomic_write_bytes, atomic_write_text
from htspg.errors import HtspgError, WriteError


def test_atomic_write_replaces_the_file_and_leaves_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "a.txt"
    atomic_write_text(path, "old")
    atomic_write_bytes(path, b"new")
    assert path.read_bytes() == b"new"
    assert [p.name for p in path.parent.iterdir()] == ["a.txt"]
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask


def test_a_failed_write_keeps_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "a.txt"
    atomic_write_text(path, "old")
    with pytest.raises(TypeError):
        atomic_write_bytes(path, "not bytes")  # type: ignore[arg-type]
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


class _FullDisk:
    """A file whose every write fails as on a full disk."""

    def __init__(self, f: Any, error: int = errno.ENOSPC) -> None:
        self.f, self.error = f, error

    def __enter__(self) -> _FullDisk:
        return self

    def __exit__(self, *exc: object) -> None:
        self.f.close()

    def write(self, data: bytes) -> int:
        raise OSError(self.error, os.strerror(self.error))

    def __getattr__(self, name: str) -> Any:
        return getattr(self.f, name)


def _refuse_writes(monkeypatch: pytest.MonkeyPatch, error: int) -> None:
    real = os.fdopen
    monkeypatch.setattr(
        atomic.os, "fdopen", lambda fd, *a, **k: _FullDisk(real(fd, *a, **k), error)
    )


@pytest.mark.parametrize(
    ("error", "advice"),
    [
        (
            errno.ENOSPC,
            "free some space (or choose another --out) and run the same command again to resume",
        ),
        (
            errno.EDQUOT,
            "free some space (or choose another --out) and run the same command again to resume",
        ),
        (errno.EROFS, "the folder is read-only; choose another --out"),
        (errno.EACCES, "the folder is not writable; choose another --out"),
    ],
)
def test_a_refused_write_is_one_clear_error_and_keeps_the_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, error: int, advice: str
) -> None:
    """A full disk, a quota, a read-only or forbidden folder: a WriteError naming the file,
    the cause and what to do; the old file whole, no temporary file left."""
    path = tmp_path / "progress.csv"
    atomic_write_text(path, "old")
    _refuse_writes(monkeypatch, error)
    with pytest.raises(WriteError) as info:
        atomic_write_text(path, "new")
    assert str(info.value) == f"cannot write {path}: {os.strerror(error)}; {advice}"
    assert isinstance(info.value, HtspgError) and info.value.errno == error
    assert info.value.path == path
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["progress.csv"]


def test_a_folder_that_cannot_be_made_is_a_write_error_naming_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def refuse(self: Path, *args: Any, **kwargs: Any) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))

    monkeypatch.setattr(Path, "mkdir", refuse)
    path = tmp_path / "seed_0" / "config.json"
    with pytest.raises(WriteError, match=rf"cannot write {path}: No space left on device; free"):
        atomic_write_text(path, "{}")


def test_a_failed_cleanup_does_not_hide_the_write_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _refuse_writes(monkeypatch, errno.ENOSPC)

    def unlink(self: Path, missing_ok: bool = False) -> None:
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(Path, "unlink", unlink)
    with pytest.raises(WriteError, match="No space left on device"):
        atomic_write_text(tmp_path / "a.txt", "new")


def test_write_errors_survive_pickling() -> None:
    """Jobs in other processes send their errors back pickled."""
    error = WriteError("cannot write x: full; free some space", "x", errno.ENOSPC)
    again = pickle.loads(pickle.dumps(error))
    assert (str(again), again.path, again.errno) == (str(error), Path("x"), errno.ENOSPC)


def _mount_tmpfs(folder: Path, size: str) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    try:
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
            capture_output=True,
            text=True,
            timeout=30,
        )
    except (OSError, subprocess.SubprocessError) as exc:
        pytest.skip(f"cannot mount a tmpfs here ({exc})")
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip() or done.returncode}")


@pytest.fixture
def tiny_disk(tmp_path: Path) -> Iterator[Path]:
    """A real 64 KiB file system (a tmpfs; skipped where mounting is not permitted)."""
    folder = tmp_path / "disk"
    _mount_tmpfs(folder, "64k")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True, timeout=30)


def test_a_real_full_disk_keeps_the_old_file(tiny_disk: Path) -> None:
    """On a real full file system: the error names the file and the cause, the old file is
    whole, no temporary file is left, and the write succeeds once there is room."""
    path = tiny_disk / "checkpoint.npz"
    old = os.urandom(20_000)
    atomic_write_bytes(path, old)
    ballast = tiny_disk / "ballast"
    ballast.write_bytes(b"\0" * 32_768)  # 12 KiB left: the new file needs 40
    new = os.urandom(40_000)
    with pytest.raises(WriteError, match=rf"cannot write {path}: No space left on device; free"):
        atomic_write_bytes(path, new)
    assert path.read_bytes() == old
    assert sorted(p.name for p in tiny_disk.iterdir()) == ["ballast", "checkpoint.npz"]
    ballast.unlink()
    atomic_write_bytes(path, new)
    assert path.read_bytes() == new


def test_a_real_read_only_folder_names_the_way_out(tiny_disk: Path) -> None:
    path = tiny_disk / "summary.json"
    atomic_write_text(path, "old")
    done = subprocess.run(["mount", "-o", "remount,ro", str(tiny_disk)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot remount the tmpfs read-only: {done.stderr!r}")
    with pytest.raises(WriteError) as info:
        atomic_write_text(path, "new")
    assert str(info.value).startswith(f"cannot write {path}: Read-only file system; the folder")
    assert "read-only; choose another --out" in str(info.value)
    assert path.read_text() == "old"


def test_atomic_path_renames_a_whole_file_and_removes_a_broken_one(tmp_path: Path) -> None:
    from htspg.atomic import atomic_path

    path = tmp_path / "clip.mp4"
    with atomic_path(path) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".mp4" and not path.exists()
        tmp.write_bytes(b"first")
    assert path.read_bytes() == b"first" and [p.name for p in tmp_path.iterdir()] == ["clip.mp4"]
    with pytest.raises(ValueError, match="broke"), atomic_path(path) as tmp:
        tmp.write_bytes(b"half")
        raise ValueError("broke")
    assert path.read_bytes() == b"first" and [p.name for p in tmp_path.iterdir()] == ["clip.mp4"]
    with pytest.raises(WriteError, match=f"cannot write {path}: No space left on device"):
        with atomic_path(path) as tmp:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert path.read_bytes() == b"first" and [p.name for p in tmp_path.iterdir()] == ["clip.mp4"]
