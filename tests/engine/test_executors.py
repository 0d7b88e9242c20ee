"""Executors: the same grid gives the same files in-process, in a process pool and on Ray, and a
sweep survives a worker being killed."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from processes import alive

from htspg.engine.executors import (
    InProcessExecutor,
    JobResult,
    ProcessExecutor,
    RayExecutor,
    make_executor,
)
from htspg.engine.grid import Grid
from htspg.errors import HtspgError

SMALL: dict[str, Any] = {
    "name": "small",
    "envs": ["mario"],
    "algos": ["htspg", "rpg"],
    "policies": ["cauchy"],
    "seeds": [0, 1],
    "common": {
        "iterations": 8,
        "batch_size": 4,
        "eval_every": 4,
        "eval_episodes": 2,
        "final_eval_episodes": 5,
    },
}
#: long enough (2-3 s a job on a quiet machine, longer under load) that a kill sent as soon
#: as the first checkpoint (iteration 5) appears lands mid-run even when the test process
#: itself is descheduled for a second; checkpointing often
LONG: dict[str, Any] = {
    "name": "long",
    "envs": ["pmc"],
    "algos": ["rpg"],
    "policies": ["cauchy"],
    "seeds": [0, 1],
    "seeds_per_job": 1,
    "common": {
        "iterations": 400,
        "batch_size": 8,
        "eval_every": 20,
        "eval_episodes": 4,
        "final_eval_episodes": 5,
        "checkpoint_every": 5,
        # the numpy rollout: slow enough that a kill lands mid-run (the compiled one can
        # finish a job between a checkpoint and the kill that waits for it)
        "backend": "numpy",
    },
}


def folder_contents(root: Path) -> dict[str, Any]:
    """Every seed's progress.csv (wall_s dropped) and summary.json (wall_s dropped)."""
    contents: dict[str, Any] = {}
    for progress in sorted(root.rglob("progress.csv")):
        with open(progress, newline="") as f:
            rows = list(csv.reader(f))
        wall = rows[0].index("wall_s")
        key = str(progress.parent.relative_to(root))
        summary = json.loads((progress.parent / "summary.json").read_text())
        summary.pop("wall_s")
        contents[key] = {"progress": [r[:wall] + r[wall + 1 :] for r in rows], "summary": summary}
    return contents


def result_without_wall(result: JobResult) -> dict[str, Any]:
    data = dict(result.result or {})
    data.pop("wall_s")
    data["seeds"] = [{k: v for k, v in s.items() if k != "wall_s"} for s in data["seeds"]]
    data.pop("out")
    return data


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The small grid run in this process, all seeds of a configuration together."""
    root = tmp_path_factory.mktemp("inprocess")
    results = InProcessExecutor().run(Grid.from_dict(SMALL).expand(root), progress=False)
    assert [r.status for r in results] == ["done", "done"]
    contents = folder_contents(root)
    assert sorted(contents) == [
        f"mario/{a}-cauchy/seed_{s}" for a in ("htspg", "rpg") for s in (0, 1)
    ]
    return {"contents": contents, "results": [result_without_wall(r) for r in results]}


def assert_same_as_reference(reference: dict[str, Any], root: Path, results: list[JobResult]):
    assert all(r.status == "done" for r in results), [r.error for r in results]
    assert folder_contents(root) == reference["contents"]
    seeds = {
        (r.job.config.algo, s["seed"]): s for r in results for s in result_without_wall(r)["seeds"]
    }
    expected = {(r["algo"], s["seed"]): s for r in reference["results"] for s in r["seeds"]}
    assert seeds == expected


def test_process_pool_one_seed_per_job_matches_in_process(
    reference: dict[str, Any], tmp_path: Path
) -> None:
    grid = Grid.from_dict({**SMALL, "seeds_per_job": 1})
    jobs = grid.expand(tmp_path)
    results = ProcessExecutor(workers=2).run(jobs, progress=False)
    assert [r.job for r in results] == jobs
    assert_same_as_reference(reference, tmp_path, results)


def test_inprocess_one_seed_per_job_matches_grouped_seeds(
    reference: dict[str, Any], tmp_path: Path
) -> None:
    results = InProcessExecutor().run(
        Grid.from_dict({**SMALL, "seeds_per_job": 1}).expand(tmp_path), progress=False
    )
    assert_same_as_reference(reference, tmp_path, results)


@pytest.fixture(scope="module")
def local_ray() -> Iterator[Any]:
    """A local Ray instance of two CPUs for this module's Ray tests."""
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'htspg[ray]')")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_ray_matches_in_process(local_ray: Any, reference: dict[str, Any], tmp_path: Path) -> None:
    jobs = Grid.from_dict({**SMALL, "seeds_per_job": 1}).expand(tmp_path)
    results = RayExecutor().run(jobs, progress=False)
    assert [r.job for r in results] == jobs
    assert_same_as_reference(reference, tmp_path, results)
    assert local_ray.is_initialized(), "an executor must not stop a Ray it did not start"


def _wait_for(predicate: Callable[[], Any], timeout: float, what: str) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _processes(title_prefix: bytes) -> list[int]:
    """PIDs whose command line (Ray sets it to ``ray::<task name>``) starts with a prefix."""
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            cmdline = Path(f"/proc/{entry}/cmdline").read_bytes()
        except OSError:
            continue
        if cmdline.startswith(title_prefix):
            pids.append(int(entry))
    return pids


def _lock_holder(seed_dir: Path) -> list[int]:
    """The process that holds a run folder's lock (it writes its pid there), if any."""
    from htspg.runs.folder import LOCK_NAME

    try:
        pid = int((seed_dir / LOCK_NAME).read_text().split()[0])
    except (OSError, IndexError, ValueError):
        return []
    return [pid] if alive(pid) else []


def _run_in_thread(fn: Callable[[], list[JobResult]]) -> tuple[threading.Thread, dict]:
    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["results"] = fn()
        except BaseException as exc:
            box["error"] = exc

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    return thread, box


def _kill_mid_run(seed_dir: Path, find_pids: Callable[[], list[int]]) -> None:
    """Once ``seed_dir`` has a checkpoint (and no summary yet), SIGKILL the processes found.

    The processes are found first and the kill follows the checkpoint within one poll, so the
    job cannot finish in between even when a loaded machine makes everything slow; the
    timeouts are generous for the same reason.
    """
    pids = _wait_for(find_pids, 120, "the worker process")
    _wait_for(lambda: (seed_dir / "checkpoint.npz").exists(), 240, f"a checkpoint in {seed_dir}")
    for pid in pids:
        os.kill(pid, signal.SIGKILL)
    assert not (seed_dir / "summary.json").exists(), "the job finished before the kill"


def assert_every_iteration_once(root: Path, grid: Grid) -> None:
    iterations = grid.common["iterations"]
    for job in grid.expand(root):
        for folder in job.seed_dirs():
            with open(folder / "progress.csv", newline="") as f:
                column = [int(row["iteration"]) for row in csv.DictReader(f)]
            assert column == list(range(iterations + 1)), folder


@pytest.fixture(scope="module")
def long_reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The long grid, uninterrupted, in this process with its seeds together."""
    root = tmp_path_factory.mktemp("long")
    grid = Grid.from_dict({**LONG, "seeds_per_job": None})
    assert all(r.status == "done" for r in InProcessExecutor().run(grid.expand(root), False))
    return folder_contents(root)


def test_killed_ray_worker_is_retried_and_nothing_is_duplicated(
    local_ray: Any, long_reference: dict[str, Any], tmp_path: Path
) -> None:
    grid = Grid.from_dict(LONG)
    jobs = grid.expand(tmp_path)
    thread, box = _run_in_thread(lambda: RayExecutor().run(jobs, progress=False))
    seed_dir = jobs[0].seed_dirs()[0]
    # the worker is the process holding the run folder's lock: found by what it writes, not
    # by a process title that another Ray instance on the machine may share
    _kill_mid_run(seed_dir, lambda: _lock_holder(seed_dir))
    thread.join(timeout=600)
    assert not thread.is_alive() and "error" not in box, box.get("error")
    results = box["results"]
    assert [r.status for r in results] == ["done", "done"], [r.error for r in results]
    assert [r.job for r in results] == jobs
    assert_every_iteration_once(tmp_path, grid)
    assert folder_contents(tmp_path) == long_reference


def _pool_workers(parent: int, count: int = 1) -> list[int]:
    """The live process-pool workers (``spawn_main`` children) of process ``parent``, once
    there are at least ``count`` of them (before: none)."""
    workers = []
    for pid in _processes(sys.executable.encode()):
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
            state, ppid = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[:2]
        except OSError:
            continue
        if b"spawn_main" in cmdline and ppid == str(parent) and state != "Z":
            workers.append(pid)
    return workers if len(workers) >= count else []


def test_killed_pool_worker_resumes_from_checkpoint(
    long_reference: dict[str, Any], tmp_path: Path
) -> None:
    grid = Grid.from_dict(LONG)
    jobs = grid.expand(tmp_path)
    thread, box = _run_in_thread(lambda: ProcessExecutor(workers=2).run(jobs, progress=False))
    seed_dir = jobs[0].seed_dirs()[0]
    _kill_mid_run(
        seed_dir, lambda: [p for p in _lock_holder(seed_dir) if p in _pool_workers(os.getpid())]
    )
    thread.join(timeout=600)
    assert not thread.is_alive() and "error" not in box, box.get("error")
    assert [r.status for r in box["results"]] == ["done", "done"]
    assert_every_iteration_once(tmp_path, grid)
    assert folder_contents(tmp_path) == long_reference


def test_killed_sweep_command_leaves_no_workers_and_resumes(
    long_reference: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from htspg.cli import main

    grid_file = tmp_path / "grid.json"
    grid_file.write_text(json.dumps(LONG))
    out = tmp_path / "runs"
    command = ["sweep", str(grid_file), "--out", str(out)]
    driver = subprocess.Popen(
        [sys.executable, "-m", "htspg.cli", *command, "--executor", "process", "--workers", "2"],
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        # both workers: they start one after the other, and one found alone would leave the
        # other unwatched, still holding its run folder's lock when the command is run again
        workers = _wait_for(lambda: _pool_workers(driver.pid, 2), 60, "the pool's two workers")
        _kill_mid_run(Grid.from_dict(LONG).expand(out)[0].seed_dirs()[0], lambda: [driver.pid])
    finally:
        driver.kill()
        driver.wait(timeout=30)
    # the orphans' watchdog polls every 0.5 s; a loaded machine may take far longer to run it
    _wait_for(lambda: not any(alive(pid) for pid in workers), 120, "orphaned workers to exit")
    assert main([*command, "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["counts"]["failed"] == 0 and report["counts"]["done"] >= 1
    assert_every_iteration_once(out, Grid.from_dict(LONG))
    assert folder_contents(out) == long_reference


def test_sweep_command_json_and_rerun(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from htspg.cli import main

    grid = tmp_path / "grid.json"
    grid.write_text(json.dumps({**SMALL, "seeds": [0]}))
    command = ["sweep", str(grid), "--out", str(tmp_path / "runs"), "--json"]
    assert main(command) == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    assert report["counts"] == {"done": 2, "skipped": 0, "failed": 0}
    assert [j["label"] for j in report["jobs"]] == [
        "mario htspg-cauchy seeds 0",
        "mario rpg-cauchy seeds 0",
    ]
    assert "2 jobs (2 done, 0 skipped, 0 failed)" in captured.err
    assert "[1/2] done    mario htspg-cauchy seeds 0 (" in captured.err
    assert main([*command, "--seeds-per-job", "1"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["counts"]["skipped"] == 2
    assert "[2/2] 2 job(s) already finished, skipped" in captured.err
    assert main(["sweep", str(tmp_path / "nope.json")]) == 2
    assert "nope.json" in capsys.readouterr().err


@pytest.mark.slow
def test_sweep_command_starts_and_stops_a_local_ray(tmp_path: Path) -> None:
    """The CLI with ``--executor ray`` and no address starts its own Ray and stops it (~15 s)."""
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'htspg[ray]')")
    grid = tmp_path / "grid.json"
    grid.write_text(json.dumps({**SMALL, "algos": ["rpg"], "seeds": [0]}))
    command = [sys.executable, "-m", "htspg.cli", "sweep", str(grid), "--out", str(tmp_path)]
    done = subprocess.run(
        [*command, "--executor", "ray", "--workers", "1", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["executor"] == "ray" and report["counts"] == {
        "done": 1,
        "skipped": 0,
        "failed": 0,
    }
    assert report["jobs"][0]["result"]["seeds"][0]["iterations"] == 8
    assert "mario rpg-cauchy seeds 0" in done.stderr
    again = subprocess.run([*command, "--json"], capture_output=True, text=True, timeout=60)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["counts"]["skipped"] == 1


def test_make_executor_names_and_options() -> None:
    assert isinstance(make_executor(), InProcessExecutor)
    pool = make_executor("process", workers=3)
    assert isinstance(pool, ProcessExecutor) and pool.workers == 3
    assert make_executor("process").workers >= 1
    with pytest.raises(HtspgError, match="unknown executor 'dask'.*inprocess, process, ray"):
        make_executor("dask")
    with pytest.raises(HtspgError, match="must be an integer >= 1"):
        make_executor("process", workers=0)
    with pytest.raises(HtspgError, match="--address applies to the ray executor"):
        make_executor("process", address="auto")
    with pytest.raises(HtspgError, match="one job at a time"):
        make_executor("inprocess", workers=2)
    with pytest.raises(HtspgError, match="workers=0 must be >= 1"):
        ProcessExecutor(workers=0)


def test_ray_missing_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(HtspgError, match=r"install htspg\[ray\]"):
        make_executor("ray")


def test_ray_options_are_checked() -> None:
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'htspg[ray]')")
    with pytest.raises(HtspgError, match="with --address the cluster's CPUs decide"):
        make_executor("ray", workers=2, address="auto")
    assert make_executor("ray", workers=2).num_cpus == 2


def test_a_failing_job_does_not_stop_the_others(tmp_path: Path) -> None:
    jobs = Grid.from_dict({**SMALL, "seeds": [0]}).expand(tmp_path)
    blocker = jobs[0].seed_dirs()[0] / "checkpoint.npz"
    blocker.parent.mkdir(parents=True)
    blocker.write_bytes(b"not a checkpoint")
    results = InProcessExecutor().run(jobs, progress=False)
    assert [r.status for r in results] == ["failed", "done"]
    assert "corrupt" in (results[0].error or "") and str(blocker) in (results[0].error or "")


def _drop_wall(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _drop_wall(v) for k, v in obj.items() if "wall" not in k}
    if isinstance(obj, list):
        return [_drop_wall(v) for v in obj]
    return obj


def test_run_figure_through_a_process_pool_matches_in_process(tmp_path: Path) -> None:
    from htspg.figures.figure import Entry, Figure
    from htspg.figures.reproduce import run_figure

    tiny = SMALL["common"]
    figure = Figure(
        "tiny",
        "two curves on Mario",
        (Entry("mario", "htspg", "cauchy", tiny), Entry("mario", "rpg", "cauchy", tiny)),
        seeds=(0, 1),
    )
    alone = run_figure(figure, tmp_path / "inprocess", progress=False)
    pooled = run_figure(
        figure, tmp_path / "pool", progress=False, executor=ProcessExecutor(workers=2)
    )
    assert _drop_wall(pooled) == _drop_wall(alone)
    assert (tmp_path / "pool" / "tiny.png").exists()
    # the figure's record says which package versions made its 4 seed folders
    from htspg.versions import package_versions

    assert alone["versions"] == [{"versions": package_versions(), "seed_folders": 4}]


def _fill_disk_outside(monkeypatch: pytest.MonkeyPatch, room: Path) -> None:
    """Every atomic write outside ``room`` fails as on a full disk (OSError ENOSPC)."""
    import errno
    import tempfile

    from htspg import atomic

    real_mkstemp = tempfile.mkstemp

    def mkstemp(*args: Any, **kwargs: Any) -> Any:
        if not Path(kwargs["dir"]).is_relative_to(room):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_mkstemp(*args, **kwargs)

    monkeypatch.setattr(atomic.tempfile, "mkstemp", mkstemp)


def test_a_full_disk_stops_the_sweep_with_one_line_and_the_same_command_resumes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The disk fills up after the first of four jobs: the second fails to write, the two
    after it are not started, and the sweep ends with one error line naming the file and the
    way out; once there is room again the same command runs the three that are left."""
    from htspg.cli import main

    grid = {**SMALL, "seeds_per_job": 1}
    path = tmp_path / "grid.json"
    path.write_text(json.dumps(grid))
    out = tmp_path / "out"
    jobs = Grid.from_dict(grid).expand(out)
    _fill_disk_outside(monkeypatch, jobs[0].seed_dirs()[0])
    command = ["sweep", str(path), "--out", str(out)]
    assert main(command) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    refused = jobs[1].seed_dirs()[0] / "config.json"
    assert lines[-1] == (
        f"htspg: error: stopped with 3 job(s) unfinished: cannot write {refused}: No space left "
        "on device; free some space (or choose another --out) and run the same command again "
        "to resume"
    )
    import re

    # one report line a job run: the first, then the one that found the disk full
    assert re.findall(r"\[\d/4\] (\w+)", "\n".join(lines[:-1])) == ["done", "failed"]
    assert not any(d.exists() for job in jobs[2:] for d in job.seed_dirs())  # never started
    monkeypatch.undo()
    assert main(command) == 0
    assert "[1/4] 1 job(s) already finished, skipped" in capsys.readouterr().err
    assert all(job.finished() for job in jobs)


def _pid_and_cores(_: int) -> tuple[int, frozenset[int]]:
    time.sleep(0.2)  # long enough that both workers take some of the calls
    return os.getpid(), frozenset(os.sched_getaffinity(0))


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="one core: nothing to pin")
def test_pool_workers_each_get_a_core_of_their_own() -> None:
    """The process pool's two workers are held to two different cores of those allowed."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from htspg.engine.executors import init_pool_worker

    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(
        2, mp_context=context, initializer=init_pool_worker, initargs=(context.Value("i", 0),)
    ) as pool:
        cores = dict(pool.map(_pid_and_cores, range(8)))
    assert len(cores) == 2 and all(len(c) == 1 for c in cores.values())
    assert len(set(cores.values())) == 2
    assert set().union(*cores.values()) <= os.sched_getaffinity(0)
