"""Scaling of the process executor: one CPU-bound grid with 1 worker, then with 2.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/scaling.py

The grid is HT-SPG (Cauchy) on Pathological Mountain Car, one seed per job (``--jobs`` seeds),
``--iterations`` updates each at the task's default batch size, so every job is the same kind
of work. Each run starts from an empty folder and its time includes starting the pool's worker
processes. The two runs must write identical run folders (wall-clock column excepted), which the
script checks. The speedup is the 1-worker time over the 2-worker time; on a 2-core machine
the bar is 1.7×. Run it on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from htspg.experiments.executors import ProcessExecutor  # noqa: E402
from htspg.experiments.grid import Grid  # noqa: E402


def grid(env: str, jobs: int, iterations: int) -> Grid:
    """The benchmark grid: ``jobs`` seeds of one configuration, one seed per job."""
    return Grid(
        envs=(env,),
        algos=("htspg",),
        policies=("cauchy",),
        seeds=tuple(range(jobs)),
        common={"iterations": iterations, "eval_every": 25, "final_eval_episodes": 20},
        seeds_per_job=1,
        name="scaling",
    )


def timed_run(g: Grid, workers: int, out: Path) -> float:
    """Seconds for the process executor with ``workers`` workers to run ``g`` into ``out``."""
    start = time.perf_counter()
    results = ProcessExecutor(workers=workers).run(g.expand(out), progress=False)
    elapsed = time.perf_counter() - start
    failed = [r for r in results if r.status != "done"]
    if failed:
        sys.exit(f"{len(failed)} jobs did not run: {failed[0].error}")
    return elapsed


def progress_tables(root: Path) -> dict[str, list[list[str]]]:
    """Every progress.csv under ``root`` without its wall_s column."""
    tables = {}
    for path in sorted(root.rglob("progress.csv")):
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
        wall = rows[0].index("wall_s")
        tables[str(path.relative_to(root))] = [r[:wall] + r[wall + 1 :] for r in rows]
    return tables


def main() -> None:
    """Run the grid with 1 and 2 workers and print both times and the speedup."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pmc")
    parser.add_argument("--jobs", type=int, default=8, help="jobs (one seed each)")
    parser.add_argument("--iterations", type=int, default=200, help="updates per job")
    args = parser.parse_args()
    g = grid(args.env, args.jobs, args.iterations)
    print(
        f"grid: {args.jobs} jobs of {args.env} htspg-cauchy, {args.iterations} iterations each, "
        f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        times = {}
        for workers in (1, 2):
            times[workers] = timed_run(g, workers, Path(tmp) / f"w{workers}")
            print(f"process executor, {workers} worker(s): {times[workers]:.1f} s")
        same = progress_tables(Path(tmp) / "w1") == progress_tables(Path(tmp) / "w2")
    speedup = times[1] / times[2]
    print(
        f"speedup 2 vs 1 worker: {speedup:.2f}x (bar 1.7x: {'met' if speedup >= 1.7 else 'MISSED'})"
    )
    print(f"run folders identical (wall_s excepted): {same}")
    if not same:
        sys.exit(1)


if __name__ == "__main__":
    main()
