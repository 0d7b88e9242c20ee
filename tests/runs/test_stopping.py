"""Stopping on SIGTERM / SIGINT: a checkpoint, one line, the conventional exit status, and a
resume to exactly the numbers of an uninterrupted run; two processes on one run folder."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from processes import alive, thread_states
from run_numbers import numbers_of_run

from htspg.cli import main
from htspg.runs import folder as runfolder

#: a run whose first checkpoint (iteration 20) comes early and whose remaining 130
#: iterations take seconds even on a quiet machine, so that a signal sent as soon as the
#: checkpoint appears reaches it mid-training
TRAIN = [
    "train", "--env", "pendulum", "--algo", "htspg", "--policy", "cauchy", "--seeds", "0-1",
    "--iterations", "150", "--batch-size", "4", "--hidden", "16,16", "--eval-every", "50",
    "--eval-episodes", "2", "--final-eval-episodes", "4", "--checkpoint-every", "20",
]  # fmt: skip
FOLDER = ("pendulum", "htspg-cauchy")
WAIT_S = 300.0


def _start(out: Path, argv: list[str] = TRAIN) -> subprocess.Popen[str]:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "htspg.cli", *argv, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _wait_for(path: Path, proc: subprocess.Popen[str]) -> None:
    """Until ``path`` exists (the run is under way); no fixed sleep, so a loaded machine
    only makes it slower."""
    deadline = time.monotonic() + WAIT_S
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.05)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("uninterrupted")
    assert main([*TRAIN, "--out", str(out)]) == 0
    return out.joinpath(*FOLDER)


@pytest.mark.parametrize(("signum", "status"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_checkpoints_says_where_and_resumes_exactly(
    signum: int, status: int, tmp_path: Path, uninterrupted: Path
) -> None:
    """The run stops at a whole iteration with a checkpoint of every seed, one stderr line
    naming the signal, where it stopped and how to resume, and status 128 + signal; the
    same command then ends with the uninterrupted run's numbers."""
    proc = _start(tmp_path)
    folder = tmp_path.joinpath(*FOLDER)
    _wait_for(folder / "seed_1" / "checkpoint.npz", proc)
    proc.send_signal(signum)  # at whatever moment of an iteration: each must do
    _, err = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == status, err
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"htspg: stopped by {signal.Signals(signum).name} at iteration")
    assert "run the same command again to resume" in last and "Traceback" not in err
    for seed in ("seed_0", "seed_1"):
        assert (folder / seed / "checkpoint.npz").exists()
        assert not (folder / seed / "summary.json").exists()
    resumed = _start(tmp_path)
    _, err = resumed.communicate(timeout=WAIT_S)
    assert resumed.returncode == 0, err
    for seed in ("seed_0", "seed_1"):
        assert numbers_of_run(folder / seed) == numbers_of_run(uninterrupted / seed)


def test_a_second_signal_stops_at_once(tmp_path: Path) -> None:
    """The first signal asks; the second ends the process with its default action."""
    script = (
        "import os, signal, time\n"
        "from htspg.runs.stopping import handle_signals, requested\n"
        "with handle_signals():\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    assert requested() == signal.SIGTERM\n"
        "    print('asked', flush=True)\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    time.sleep(30)\n"
        "print('not reached')\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == -signal.SIGTERM and done.stdout == "asked\n"


def test_a_sweep_stopped_with_sigterm_checkpoints_every_job_and_continues(
    tmp_path: Path,
) -> None:
    """SIGTERM to a process-pool sweep's parent: it forwards the stop, every running job
    checkpoints, the sweep exits 143; the same command then finishes every job with the
    numbers an uninterrupted sweep gets."""
    grid = {
        "envs": "pendulum", "algos": "htspg", "policies": ["cauchy", "gaussian"],
        "seeds": "0", "seeds_per_job": 1,
        "common": {"iterations": 150, "batch_size": 4, "hidden": [16, 16], "eval_every": 50,
                   "eval_episodes": 2, "final_eval_episodes": 4, "checkpoint_every": 20},
    }  # fmt: skip
    path = tmp_path / "grid.json"
    path.write_text(json.dumps(grid))
    sweep = ["sweep", str(path), "--executor", "process", "--workers", "2"]
    reference = tmp_path / "reference"
    assert main([*sweep, "--out", str(reference)]) == 0
    out = tmp_path / "stopped"
    proc = _start(out, sweep)
    for policy in ("cauchy", "gaussian"):
        _wait_for(out / "pendulum" / f"htspg-{policy}" / "seed_0" / "checkpoint.npz", proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1].startswith("htspg: stopped by SIGTERM")
    for policy in ("cauchy", "gaussian"):
        folder = out / "pendulum" / f"htspg-{policy}" / "seed_0"
        assert (folder / "checkpoint.npz").exists() or (folder / "summary.json").exists()
    resumed = _start(out, sweep)
    _, err = resumed.communicate(timeout=WAIT_S)
    assert resumed.returncode == 0, err
    for policy in ("cauchy", "gaussian"):
        rel = Path("pendulum", f"htspg-{policy}", "seed_0")
        assert numbers_of_run(out / rel) == numbers_of_run(reference / rel)


def test_a_second_process_on_a_run_folder_is_told_who_holds_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """While one process holds a run folder, `train` into it exits 2 naming that process."""
    argv = ["train", "--env", "mario", "--algo", "rpg", "--policy", "gaussian",
            "--iterations", "3", "--out", str(tmp_path)]  # fmt: skip
    folder = runfolder.run_dir(tmp_path, "mario", "rpg", "gaussian", 0)
    with runfolder.locked([folder]):
        assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"in use by process {os.getpid()}" in err
    assert not (folder / "summary.json").exists()
    assert main(argv) == 0  # released


def test_the_lock_of_a_killed_process_is_taken_over(tmp_path: Path) -> None:
    """A holder killed with SIGKILL leaves its lock file behind; the next run takes it."""
    folder = runfolder.run_dir(tmp_path, "mario", "rpg", "gaussian", 0)
    script = (
        "import sys, time\n"
        "from pathlib import Path\n"
        "from htspg.runs.folder import locked\n"
        "with locked([Path(sys.argv[1])]):\n"
        "    print('held', flush=True)\n"
        "    time.sleep(60)\n"
    )
    holder = subprocess.Popen(
        [sys.executable, "-c", script, str(folder)], stdout=subprocess.PIPE, text=True
    )
    assert holder.stdout is not None and holder.stdout.readline() == "held\n"
    holder.kill()
    holder.wait()
    assert (folder / runfolder.LOCK_NAME).exists()
    with runfolder.locked([folder]):
        pid, _ = (folder / runfolder.LOCK_NAME).read_text().split()
    assert int(pid) == os.getpid()


#: a holder whose main thread exits (the process's leader becomes a zombie) while another
#: thread keeps the lock a little longer, as a dying worker's last thread does
EXITING_HOLDER = (
    "import ctypes, os, sys, threading, time\n"
    "from pathlib import Path\n"
    "from htspg.runs.folder import locked\n"
    "def hold() -> None:\n"
    "    with locked([Path(sys.argv[1])]):\n"
    "        print('held', flush=True)\n"
    "        time.sleep(float(sys.argv[2]))\n"
    "        os._exit(0)\n"
    "threading.Thread(target=hold).start()\n"
    "time.sleep(0.5)\n"
    "ctypes.CDLL(None).pthread_exit(None)\n"
)


def _exiting_holder(folder: Path, hold_s: float) -> subprocess.Popen[str]:
    """A process holding ``folder``'s lock whose main thread has ended (a zombie leader)."""
    holder = subprocess.Popen(
        [sys.executable, "-c", EXITING_HOLDER, str(folder), str(hold_s)],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout is not None and holder.stdout.readline() == "held\n"
    deadline = time.monotonic() + 30
    while not runfolder.main_thread_ended(holder.pid) and time.monotonic() < deadline:
        time.sleep(0.02)
    return holder


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux's /proc")
def test_the_lock_of_an_exiting_process_is_waited_for(tmp_path: Path) -> None:
    """A holder whose main thread has ended but whose last thread still holds the lock is
    exiting: its lock is waited for and taken, not refused."""
    folder = runfolder.run_dir(tmp_path, "mario", "rpg", "gaussian", 0)
    holder = _exiting_holder(folder, hold_s=2.0)
    try:
        assert sorted(thread_states(holder.pid)) == ["S", "Z"]  # one still holds the lock
        started = time.monotonic()
        with runfolder.locked([folder]):
            pid, _ = (folder / runfolder.LOCK_NAME).read_text().split()
        assert int(pid) == os.getpid() and time.monotonic() - started > 0.5
        assert not alive(holder.pid)
    finally:
        holder.kill()
        holder.wait()


def test_the_exited_named_holder_is_waited_for_only_so_long(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A lock file naming a process that is gone, while the lock is still held: refused after
    the wait, with the usual line; a live named holder is refused at once."""
    import socket

    from htspg.errors import HtspgError

    folder = runfolder.run_dir(tmp_path, "mario", "rpg", "gaussian", 0)
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    monkeypatch.setattr(runfolder, "EXITING_HOLDER_WAIT_S", 0.3)
    with runfolder.locked([folder]):
        lock = folder / runfolder.LOCK_NAME
        lock.write_text(f"{gone.stdout.strip()} {socket.gethostname()}\n")
        started = time.monotonic()
        with pytest.raises(HtspgError, match=f"in use by process {gone.stdout.strip()} on"):
            with runfolder.locked([folder]):
                pass
        assert time.monotonic() - started >= 0.3
        lock.write_text(f"{os.getpid()} {socket.gethostname()}\n")
        started = time.monotonic()
        with pytest.raises(HtspgError, match=f"in use by process {os.getpid()} on"):
            with runfolder.locked([folder]):
                pass
        assert time.monotonic() - started < 0.3


def test_a_lock_that_cannot_be_written_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run folder on a read-only file system: the lock's refusal names the file and the
    way out (the open is refused as a read-only mount refuses it; root writes anywhere)."""
    import errno

    from htspg.errors import HtspgError

    folder = tmp_path / "seed_0"
    lock = folder / runfolder.LOCK_NAME
    real_open = os.open

    def refuse(path: str | os.PathLike[str], *args: object, **kwargs: object) -> int:
        if Path(path) == lock:
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
        return real_open(path, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(os, "open", refuse)
    with pytest.raises(HtspgError, match=f"cannot write {lock}: Read-only.*another --out"):
        with runfolder.locked([folder]):
            pass


def test_attempt_abandons_the_work_a_signal_interrupts_and_keeps_the_work_done() -> None:
    """A signal inside the function: Aborted. A signal that lands after the function
    returned, while the region closes: the value is kept and the stop left to requested().
    The function's own error passes through."""
    from contextlib import contextmanager

    from htspg.runs import stopping

    def interrupted() -> int:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises before this ends
        return 1

    with stopping.handle_signals():
        with pytest.raises(stopping.Aborted):
            stopping.attempt(interrupted)
        assert stopping.requested() == signal.SIGTERM
    original = stopping.abortable

    @contextmanager
    def closing_late():  # the signal arrives as the region closes, before it is cleared
        with original():
            yield
            os.kill(os.getpid(), signal.SIGTERM)

    with stopping.handle_signals():
        stopping.abortable = closing_late  # type: ignore[assignment]
        try:
            assert stopping.attempt(lambda: 7) == 7
        finally:
            stopping.abortable = original
        assert stopping.requested() == signal.SIGTERM
    with stopping.handle_signals(), pytest.raises(ZeroDivisionError):
        stopping.attempt(lambda: 1 / 0)
