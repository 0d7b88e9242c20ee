"""Scaling of the process executor: one CPU-bound grid with 1 worker, then with 2.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/scaling.py

The grid is HT-SPG (Cauchy) on Pathological Mountain Car, one seed per job (``--jobs`` seeds),
``--iterations`` updates each at the task's default batch size, so every job is the same kind
of work. Each run starts from an empty folder and its time includes starting the pool's worker
processes. The two runs must write identical run folders (wall-clock column excepted), which the
script checks. The speedup is the 1-worker time over the 2-worker time; on a 2-core machine
the bar is 1.7×. Run it on an otherwise idle machine: the script prints how much CPU other
processes took during each run, so a disturbed measurement shows; on a shared machine
``--repeat 3`` alternates the two runs three times and keeps each one's fastest.
"""

from __future__ import annotations

import argparse
import csv
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from htspg.engine.executors import ProcessExecutor  # noqa: E402
from htspg.engine.grid import Grid  # noqa: E402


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


def busy_cpu_seconds() -> float:
    """CPU seconds the whole machine has been busy (Linux ``/proc/stat``; NaN elsewhere)."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    except OSError:
        return float("nan")
    user, nice, system, _idle, _iowait, irq, softirq = (int(x) for x in fields[:7])
    return (user + nice + system + irq + softirq) / os.sysconf("SC_CLK_TCK")


def own_cpu_seconds() -> float:
    """CPU seconds used by this process and its finished children."""
    me, children = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return me.ru_utime + me.ru_stime + children.ru_utime + children.ru_stime


def timed_run(g: Grid, workers: int, out: Path) -> tuple[float, float, float]:
    """Wall seconds for the process executor with ``workers`` workers to run ``g`` into
    ``out``; the sum of the jobs' own training times; CPU seconds other processes used."""
    busy, own = busy_cpu_seconds(), own_cpu_seconds()
    start = time.perf_counter()
    results = ProcessExecutor(workers=workers).run(g.expand(out), progress=False)
    elapsed = time.perf_counter() - start
    others = (busy_cpu_seconds() - busy) - (own_cpu_seconds() - own)
    failed = [r for r in results if r.status != "done"]
    if failed:
        sys.exit(f"{len(failed)} jobs did not run: {failed[0].error}")
    return elapsed, sum(r.wall_s for r in results), others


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
    parser.add_argument("--iterations", type=int, default=450, help="updates per job")
    parser.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="alternate the 1- and 2-worker runs this many times and keep each one's fastest "
        "(on a shared machine the fastest is the least disturbed)",
    )
    args = parser.parse_args()
    g = grid(args.env, args.jobs, args.iterations)
    print(
        f"grid: {args.jobs} jobs of {args.env} htspg-cauchy, {args.iterations} iterations each, "
        f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}"
    )
    times: dict[int, list[float]] = {1: [], 2: []}
    same = True
    for attempt in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            for workers in (1, 2):
                elapsed, work, others = timed_run(g, workers, Path(tmp) / f"w{workers}")
                times[workers].append(elapsed)
                print(
                    f"[{attempt + 1}/{args.repeat}] process executor, {workers} worker(s): "
                    f"{elapsed:.1f} s (jobs' training time summed {work:.1f} s; other "
                    f"processes used {others:.1f} CPU-s meanwhile)",
                    flush=True,
                )
            same = same and progress_tables(Path(tmp) / "w1") == progress_tables(Path(tmp) / "w2")
    best = {workers: min(t) for workers, t in times.items()}
    speedup = best[1] / best[2]
    print(f"fastest: 1 worker {best[1]:.1f} s, 2 workers {best[2]:.1f} s")
    print(
        f"speedup 2 vs 1 worker: {speedup:.2f}x (bar 1.7x: {'met' if speedup >= 1.7 else 'MISSED'})"
    )
    print(f"run folders identical (wall_s excepted): {same}")
    if not same:
        sys.exit(1)


if __name__ == "__main__":
    main()
