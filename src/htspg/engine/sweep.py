"""Running a grid through an executor, and the report ``htspg sweep`` prints."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from htspg.engine.executors import Executor, InProcessExecutor, JobResult
from htspg.engine.grid import Grid


@dataclass(frozen=True)
class SweepReport:
    """The outcome of a sweep: one :class:`JobResult` per job, in the grid's order."""

    grid: Grid
    out: Path
    executor: str
    results: list[JobResult]
    wall_s: float

    def counts(self) -> dict[str, int]:
        """How many jobs were done, skipped and failed."""
        counts = {"done": 0, "skipped": 0, "failed": 0}
        for r in self.results:
            counts[r.status] = counts.get(r.status, 0) + 1
        return counts

    @property
    def ok(self) -> bool:
        """No job failed."""
        return all(r.status != "failed" for r in self.results)

    def table(self) -> str:
        """A plain-text table: job, status, mean final success rate, env steps, wall time."""
        header = ("job", "status", "final success", "env steps", "wall s")
        rows = [header]
        for r in self.results:
            seeds = (r.result or {}).get("seeds") or []
            success = (
                f"{sum(s['final_success_rate'] for s in seeds) / len(seeds):.2f}" if seeds else "-"
            )
            steps = str((r.result or {}).get("env_steps", "-"))
            wall = "-" if r.status == "skipped" else f"{r.wall_s:.1f}"
            rows.append((r.job.label, r.status, success, steps, wall))
        widths = [max(len(row[c]) for row in rows) for c in range(len(header))]
        lines = [
            "  ".join(
                cell.ljust(w) if c < 2 else cell.rjust(w)
                for c, (cell, w) in enumerate(zip(row, widths, strict=True))
            )
            for row in rows
        ]
        counts = ", ".join(f"{n} {status}" for status, n in self.counts().items())
        lines.append(
            f"{len(self.results)} jobs ({counts}) in {self.wall_s:.1f} s, under {self.out}"
        )
        for r in self.results:
            if r.error:
                lines.append(f"{r.job.label} failed: {r.error.strip()}")
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        """The object ``htspg sweep --json`` prints."""
        return {
            "grid": self.grid.to_dict(),
            "out": str(self.out),
            "executor": self.executor,
            "wall_s": self.wall_s,
            "counts": self.counts(),
            "jobs": [r.to_json() for r in self.results],
        }


def run_sweep(
    grid: Grid,
    executor: Executor | None = None,
    out: Path | str | None = None,
    *,
    progress: bool = True,
) -> SweepReport:
    """Expand ``grid`` under ``out`` (default the grid's own) and run it through ``executor``."""
    executor = executor or InProcessExecutor()
    root = Path(grid.out if out is None else out)
    started = time.perf_counter()
    jobs = grid.expand(root)
    results = executor.run(jobs, progress=progress)
    return SweepReport(grid, root, executor.name, results, time.perf_counter() - started)


__all__ = ["SweepReport", "run_sweep"]
