"""Executors: run a list of jobs in this process, in a process pool, or on a Ray cluster.

All three share one interface, :meth:`Executor.run`, and one worker function,
:func:`run_job`, which calls :func:`htspg.runs.train.train` and returns plain data.
Finished jobs are skipped up front; every job writes only its own run folders, and a seed's
results depend only on its config and seed, so the run folders come out byte-identical
(wall-clock columns excepted) whichever executor ran them. A job whose worker dies is run
again and resumes from its last checkpoint, so no iteration is lost or written twice.

This module imports nothing heavy at the top, so a fresh worker sets its thread counts before
numpy's BLAS or torch load.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import threading
import time
import traceback
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import CancelledError, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager, suppress
from dataclasses import dataclass, replace
from functools import partial
from typing import TYPE_CHECKING, Any, ClassVar, TextIO

from htspg.errors import HtspgError, choice_error
from htspg.runs.stopping import forwarding, reinstall, requested
from htspg.threads import SINGLE_THREAD_ENV

if TYPE_CHECKING:
    from htspg.engine.grid import Job

EXECUTORS = ("inprocess", "process", "ray")
DEFAULT_RETRIES = 3
ORPHAN_CHECK_SECONDS = 0.5


def init_worker() -> None:
    """Make this process single-threaded (env variables for libraries not loaded yet, torch)
    and stop its runs cleanly on SIGTERM, SIGINT or its parent's SIGUSR1."""
    os.environ.update(SINGLE_THREAD_ENV)
    import torch

    from htspg.runs.stopping import install_in_worker

    torch.set_num_threads(1)
    install_in_worker()


def pin_to_core(counter: Any) -> None:
    """Hold this process, every thread it has or starts included, to one of the cores it may
    use: the ``counter``-th in turn (a shared ``multiprocessing.Value``), so that the workers
    of a pool of N on N cores get one core each.

    XLA keeps a thread pool whatever ``XLA_FLAGS`` say and sizes it from the CPU affinity, so
    without this an SBX worker takes about 1.4 cores. A process may use one core (or the
    platform has no affinity): nothing to do. Only where the threads run changes, not what
    they compute.
    """
    if not hasattr(os, "sched_setaffinity"):
        return
    allowed = sorted(os.sched_getaffinity(0))
    if len(allowed) < 2:
        return
    with counter.get_lock():
        index = counter.value
        counter.value += 1
    os.sched_setaffinity(0, {allowed[index % len(allowed)]})


def init_pool_worker(counter: Any = None) -> None:
    """:func:`init_worker` (on a core of its own with a ``counter``: :func:`pin_to_core`),
    and exit when the process that started this worker is gone.

    A pool worker blocks on its job queue forever if its parent is SIGKILLed; this watchdog
    ends it instead, so a killed sweep leaves no orphans (its jobs resume on the next run).
    """
    if counter is not None:
        pin_to_core(counter)
    init_worker()
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(ORPHAN_CHECK_SECONDS)
        os._exit(1)

    threading.Thread(target=watch, name="htspg-orphan-watchdog", daemon=True).start()


def run_job(job: Job, progress: bool = False) -> dict[str, Any]:
    """Train one job here; return ``{"status", "result" | "error", "wall_s"}`` as plain data.

    A user error (:class:`HtspgError`) or a bug fails the job, not the sweep: the error text
    (with the traceback for a bug) comes back for the report, with the operating system's
    ``errno`` for a file that could not be written (a full disk stops the sweep,
    :func:`no_room`). A run stopped on a signal comes back ``stopped`` (checkpointed; the
    same command resumes it).
    """
    from htspg.errors import WriteError
    from htspg.runs.stopping import RunStopped, requested
    from htspg.runs.train import train

    started = time.perf_counter()
    try:
        if requested() is not None:
            raise RunStopped(requested() or 15, "before it started")
        result = train(job.config, job.out, progress=progress).to_json()
    except RunStopped as stop:
        return {
            "status": "stopped",
            "error": stop.message(),
            "signum": stop.signum,
            "wall_s": time.perf_counter() - started,
        }
    except HtspgError as exc:
        data = {"status": "failed", "error": str(exc), "wall_s": time.perf_counter() - started}
        return {**data, "errno": exc.errno} if isinstance(exc, WriteError) else data
    except Exception:
        return {
            "status": "failed",
            "error": traceback.format_exc(),
            "wall_s": time.perf_counter() - started,
        }
    return {"status": "done", "result": result, "wall_s": time.perf_counter() - started}


@dataclass(frozen=True)
class JobResult:
    """What became of one job: ``done``, ``skipped`` (finished before) or ``failed``.

    ``result`` is the ``RunResult.to_json()`` dict (for skipped jobs read back from the run
    folders); ``error`` says why a job failed.
    """

    job: Job
    status: str
    result: dict[str, Any] | None = None
    error: str | None = None
    wall_s: float = 0.0
    signum: int | None = None
    errno: int | None = None  # a file that could not be written: the operating system's errno

    @classmethod
    def from_data(cls, job: Job, data: dict[str, Any]) -> JobResult:
        """From the plain dict :func:`run_job` returns."""
        return cls(
            job,
            data["status"],
            data.get("result"),
            data.get("error"),
            data["wall_s"],
            data.get("signum"),
            data.get("errno"),
        )

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {
            "label": self.job.label,
            "out": str(self.job.out),
            "env": self.job.config.env,
            "algo": self.job.config.algo,
            "policy": self.job.config.policy,
            "tag": self.job.config.tag,
            "seeds": list(self.job.config.seeds),
            "status": self.status,
            "wall_s": self.wall_s,
            "error": self.error,
            "result": self.result,
        }


class Reporter:
    """One stderr line per finished job: ``[3/8] done    mario htspg-cauchy seeds 0-4 (2.1 s)``."""

    def __init__(self, total: int, enabled: bool, stream: TextIO | None = None) -> None:
        self.total, self.count, self.enabled = total, 0, enabled
        self.stream = stream or sys.stderr

    def skipped(self, count: int) -> None:
        """Count the jobs found finished, in one line."""
        self.count += count
        if self.enabled and count:
            print(
                f"[{self.count}/{self.total}] {count} job(s) already finished, skipped",
                file=self.stream,
                flush=True,
            )

    def __call__(self, result: JobResult) -> None:
        """Count ``result`` and print its line."""
        self.count += 1
        if not self.enabled:
            return
        line = f"[{self.count}/{self.total}] {result.status:<7} {result.job.label}"
        line += f" ({result.wall_s:.1f} s)"
        if result.error:
            line += f": {result.error.strip().splitlines()[-1]}"
        print(line, file=self.stream, flush=True)


#: the jobs an executor is handed to run, each with its index in the caller's list
Todo = list[tuple[int, "Job"]]
#: what an executor calls with each result as it comes in (a :class:`Reporter`)
OnResult = Callable[[JobResult], None]


class Executor(ABC):
    """Runs jobs; subclasses say where. ``run`` is the whole interface."""

    name: ClassVar[str]

    def run(self, jobs: Sequence[Job], progress: bool = True) -> list[JobResult]:
        """Run every unfinished job; return one result per job, in job order.

        Jobs whose run folders are already finished are reported as ``skipped`` without
        being sent anywhere. A failing job does not stop the others.
        """
        from htspg.engine.grid import check_disjoint

        jobs = list(jobs)
        check_disjoint(jobs)
        report = Reporter(len(jobs), progress)
        results: list[JobResult | None] = [None] * len(jobs)
        todo: list[tuple[int, Job]] = []
        for i, job in enumerate(jobs):
            if job.finished():
                results[i] = JobResult(job, "skipped", job.load_result())
            else:
                todo.append((i, job))
        report.skipped(len(jobs) - len(todo))
        if todo:
            for i, result in self._execute(todo, report, progress).items():
                results[i] = result
        _raise_if_full(results)
        _raise_if_stopped(results)
        missing = [jobs[i].label for i, r in enumerate(results) if r is None]
        if missing:
            raise HtspgError(f"the {self.name} executor returned no result for {missing}")
        return results  # type: ignore[return-value]

    @abstractmethod
    def _execute(self, todo: Todo, report: OnResult, progress: bool) -> dict[int, JobResult]:
        """Run ``todo`` (index, job) pairs; call ``report`` as each finishes."""


class InProcessExecutor(Executor):
    """One job after the other in this process (the default; no extra dependency)."""

    name = "inprocess"

    def _execute(self, todo: Todo, report: OnResult, progress: bool) -> dict[int, JobResult]:
        out: dict[int, JobResult] = {}
        for i, job in todo:
            out[i] = JobResult.from_data(job, run_job(job, progress=progress))
            report(out[i])
            if out[i].status == "stopped" or no_room(out[i]):
                break
        return out


def no_room(result: JobResult) -> bool:
    """Whether a job failed because its disk is full (or over quota): every job after it
    would fail the same way, so the executors start no other and stop the running ones."""
    from htspg.atomic import NO_ROOM

    return result.status == "failed" and result.errno in NO_ROOM


def _raise_if_full(results: Sequence[JobResult | None]) -> None:
    """A sweep whose disk filled up ends with one line: the file the first such job could not
    write, the cause and the way out (free space, the same command resumes)."""
    full = next((r for r in results if r is not None and no_room(r)), None)
    if full is None:
        return
    unfinished = sum(1 for r in results if r is None or r.status in ("stopped", "failed"))
    error = (full.error or "").strip()
    raise HtspgError(f"stopped with {unfinished} job(s) unfinished: {error}")


def _raise_if_stopped(results: Sequence[JobResult | None]) -> None:
    """A sweep asked to stop ends once its running jobs have checkpointed: raise
    :class:`~htspg.runs.stopping.RunStopped` saying how many."""
    from htspg.runs.stopping import RunStopped, requested

    stopped = [r for r in results if r is not None and r.status == "stopped"]
    signum = requested() or next((r.signum for r in stopped if r.signum), None)
    if signum is None and not stopped:
        return
    unfinished = sum(1 for r in results if r is None or r.status == "stopped")
    raise RunStopped(signum or 15, f"with {unfinished} job(s) unfinished, checkpointed")


@contextmanager
def _single_thread_env() -> Iterator[None]:
    """Set :data:`SINGLE_THREAD_ENV` while worker processes start (they inherit it)."""
    saved = {k: os.environ.get(k) for k in SINGLE_THREAD_ENV}
    os.environ.update(SINGLE_THREAD_ENV)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


class ProcessExecutor(Executor):
    """A pool of ``workers`` fresh processes on this machine, one job per worker at a time.

    Workers are started with ``spawn`` (no state inherited from the caller), run
    single-threaded, each on a core of its own (:func:`pin_to_core`), and exit if the caller
    is killed. When a worker dies the pool is rebuilt
    and the unfinished jobs resume from their checkpoints, up to ``max_retries`` times.
    """

    name = "process"

    def __init__(self, workers: int | None = None, max_retries: int = DEFAULT_RETRIES) -> None:
        self.workers = _cpu_count() if workers is None else workers
        if self.workers < 1:
            raise HtspgError(f"workers={self.workers} must be >= 1")
        self.max_retries = max_retries

    def _execute(self, todo: Todo, report: OnResult, progress: bool) -> dict[int, JobResult]:
        out: dict[int, JobResult] = {}
        pending = dict(todo)
        context = multiprocessing.get_context("spawn")
        with _single_thread_env():
            for attempt in range(self.max_retries + 1):
                with ProcessPoolExecutor(
                    max_workers=min(self.workers, len(pending)),
                    mp_context=context,
                    initializer=init_pool_worker,
                    initargs=(context.Value("i", 0),),
                ) as pool:
                    futures = {pool.submit(run_job, job): i for i, job in pending.items()}
                    try:
                        with forwarding(partial(_signal_workers, pool)):
                            full = self._collect(futures, pending, out, report, pool)
                    except BaseException:
                        _terminate(pool)
                        raise
                if full:
                    return out  # the jobs not run stay unfinished; Executor.run says why
                if not pending or attempt == self.max_retries or requested() is not None:
                    break
                if progress:
                    print(
                        f"a worker died; resuming {len(pending)} job(s) from their checkpoints "
                        f"(retry {attempt + 1} of {self.max_retries})",
                        file=sys.stderr,
                        flush=True,
                    )
        if requested() is not None:
            return out  # the jobs not run stay unfinished; the same command resumes them
        for i, job in pending.items():
            out[i] = JobResult(
                job, "failed", error=f"worker died {self.max_retries + 1} times running it"
            )
            report(out[i])
        return out

    @staticmethod
    def _collect(
        futures: dict[Any, int],
        pending: dict[int, Job],
        out: dict[int, JobResult],
        report: Callable[[JobResult], None],
        pool: ProcessPoolExecutor,
    ) -> bool:
        """Gather the results of the pool's futures as they finish (a dead worker's job
        stays pending, for the retry). At the first job that found its disk full the queued
        jobs are cancelled and the running ones asked to stop; returns whether that happened."""
        full = False
        for future in as_completed(futures):
            i = futures[future]
            try:
                data = future.result()
            except (BrokenProcessPool, CancelledError):
                continue
            out[i] = JobResult.from_data(pending.pop(i), data)
            report(out[i])
            if no_room(out[i]) and not full:
                full = True
                for queued in futures:
                    queued.cancel()
                _signal_workers(pool)
        return full


def _signal_workers(pool: ProcessPoolExecutor) -> None:
    """Forward a stop request to the pool's workers (each checkpoints and returns)."""
    from htspg.runs.stopping import FORWARD_SIGNAL

    for process in list((getattr(pool, "_processes", None) or {}).values()):
        with suppress(ProcessLookupError, OSError):
            os.kill(process.pid, FORWARD_SIGNAL)


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now (on Ctrl-C): cancel queued jobs, kill running ones (they checkpoint)."""
    pool.shutdown(wait=False, cancel_futures=True)
    processes = getattr(pool, "_processes", None) or {}
    for process in list(processes.values()):
        process.terminate()


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _ray_module() -> Any:
    try:
        import ray
    except ImportError:
        raise HtspgError(
            "the ray executor needs Ray: install htspg[ray] (pip install 'htspg[ray]')"
        ) from None
    return ray


class RayExecutor(Executor):
    """Jobs as Ray tasks of one CPU each, retried when their worker dies.

    ``address`` is ``None`` (start a local Ray instance with ``num_cpus`` CPUs, all by default,
    and stop it afterwards), ``"auto"`` (the cluster this machine belongs to) or
    ``"HOST:PORT"`` (a cluster's head). If Ray is already initialized in this process, that
    connection is used and left open. Workers need htspg installed and must see ``out`` at
    the same path (a shared file system on a multi-machine cluster).
    """

    name = "ray"

    def __init__(
        self,
        address: str | None = None,
        num_cpus: int | None = None,
        max_retries: int = DEFAULT_RETRIES,
    ) -> None:
        _ray_module()
        if num_cpus is not None and num_cpus < 1:
            raise HtspgError(f"workers={num_cpus} must be >= 1")
        if num_cpus is not None and address is not None:
            raise HtspgError(
                "--workers sizes a local Ray instance; with --address the cluster's CPUs decide"
            )
        self.address, self.num_cpus, self.max_retries = address, num_cpus, max_retries

    def _execute(self, todo: Todo, report: OnResult, progress: bool) -> dict[int, JobResult]:
        ray = _ray_module()
        runtime_env = {"env_vars": dict(SINGLE_THREAD_ENV)}
        started_here = not ray.is_initialized()
        if started_here:
            options: dict[str, Any] = {"runtime_env": runtime_env, "log_to_driver": progress}
            if self.address is None:
                # "local": a new instance even when RAY_ADDRESS or a `ray start` is around
                options.update(address="local", num_cpus=self.num_cpus, include_dashboard=False)
            else:
                options.update(address=self.address)
            try:
                ray.init(**options)
                reinstall()  # ray.init's SIGTERM handler would abort the driver
            except (ConnectionError, ValueError, RuntimeError) as exc:
                where = self.address or "a new local instance"
                raise HtspgError(
                    f"cannot start or reach Ray at {where}: {exc}; for a cluster, run "
                    "`ray start --head` on its head and pass --address HEAD:6379"
                ) from exc
        waiting: list[Any] = []
        try:
            task = ray.remote(num_cpus=1, max_retries=self.max_retries, runtime_env=runtime_env)(
                _ray_task
            )
            # the task name (also the worker's process title, ray::NAME) is the job's label;
            # workers may run elsewhere and in another folder, so they get absolute paths
            refs = {
                task.options(name=f"htspg {job.label}").remote(
                    replace(job, out=job.out.resolve())
                ): i
                for i, job in todo
            }
            waiting = list(refs)
            # a stop: Ray's cancel interrupts each running task (SIGINT in its worker, whose
            # handler checkpoints the run) and drops the queued ones
            with forwarding(lambda: [ray.cancel(ref, force=False) for ref in waiting]):
                return _gather_ray(ray, refs, dict(todo), waiting, report)
        except BaseException:
            for ref in waiting:
                with suppress(Exception):  # never hide the error that got us here
                    ray.cancel(ref, force=True)
            raise
        finally:
            if started_here:
                ray.shutdown()


def _gather_ray(
    ray: Any,
    refs: dict[Any, int],
    jobs: dict[int, Job],
    waiting: list[Any],
    report: Callable[[JobResult], None],
) -> dict[int, JobResult]:
    """The results of the Ray tasks ``refs`` as they finish (``waiting``, the refs not yet
    finished, is kept up to date for a stop). At the first job that found its disk full the
    others are cancelled: they are left out of the results, not run rather than failed."""
    out: dict[int, JobResult] = {}
    full = False
    while waiting:
        ready, waiting[:] = ray.wait(waiting, num_returns=1)
        for ref in ready:
            result = JobResult.from_data(jobs[refs[ref]], _ray_result(ray, ref))
            if full and result.status == "failed" and not no_room(result):
                continue  # cancelled below
            out[refs[ref]] = result
            report(result)
            if no_room(result) and not full:  # the others would fail the same way
                full = True
                for other in waiting:
                    ray.cancel(other, force=False)
    return out


def _ray_result(ray: Any, ref: Any) -> dict[str, Any]:
    """A finished Ray task's :func:`run_job` data; a task cancelled by a stop is ``stopped``,
    one that died otherwise ``failed``."""
    try:
        return dict(ray.get(ref))
    except ray.exceptions.RayError as exc:
        status = "stopped" if requested() is not None else "failed"
        return {"status": status, "error": f"{type(exc).__name__}: {exc}", "wall_s": 0.0}


def _ray_task(job: Job) -> dict[str, Any]:
    """The Ray task: :func:`run_job` in a single-threaded worker."""
    init_worker()
    return run_job(job)


def make_executor(
    name: str = "inprocess", workers: int | None = None, address: str | None = None
) -> Executor:
    """The executor ``name`` (``inprocess``, ``process``, ``ray``) with its options.

    ``workers`` is the pool size of ``process`` and the CPUs of a local Ray instance;
    ``address`` is Ray's (``auto`` or ``HOST:PORT``).
    """
    if name not in EXECUTORS:
        raise choice_error("executor", name, EXECUTORS)
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise HtspgError(f"--workers {workers} must be an integer >= 1")
    if address is not None and name != "ray":
        raise HtspgError(f"--address applies to the ray executor, not {name!r}")
    if name == "inprocess":
        if workers not in (None, 1):
            raise HtspgError(
                "the inprocess executor runs one job at a time; for --workers use "
                "--executor process (or ray)"
            )
        return InProcessExecutor()
    if name == "process":
        return ProcessExecutor(workers)
    return RayExecutor(address, num_cpus=workers)


__all__ = [
    "EXECUTORS",
    "Executor",
    "InProcessExecutor",
    "JobResult",
    "ProcessExecutor",
    "RayExecutor",
    "init_pool_worker",
    "init_worker",
    "make_executor",
    "run_job",
]
