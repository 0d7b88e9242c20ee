"""Run folders (docs/design.md §6), written and read the same way by every trainer and reader.

One seed's run lives in ``OUT/<env>/<algo>-<policy>[-<tag>]/seed_<k>/``: ``config.json``
(the run-level values, the algorithm's and the family's parameters nested, the task's
parameters, the number of policy parameters, the htspg version and the versions of the
packages that decide the numbers, :mod:`htspg.versions`), ``progress.csv`` (one
row an iteration), ``summary.json`` (the final policy's evaluation) and, for htspg's own
algorithms, ``checkpoint.npz``. The native runner and the Stable-Baselines3 trainer write
them through this module; ``evaluate``, ``plot``, ``render`` and a sweep's "already finished"
check read them through it.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from collections.abc import Iterable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TextIO

import numpy as np

from htspg import __version__
from htspg.atomic import NO_ROOM, make_dirs, write_error
from htspg.envs import make_task
from htspg.envs.base import BatchedTask
from htspg.errors import DamagedFileError, HtspgError
from htspg.params import params_of
from htspg.policies import Policy
from htspg.runs.config import (
    EARLIER_VALUES,
    TrainConfig,
    make_config,
    make_policy,
    run_fields,
)
from htspg.runs.evaluation import Evaluation
from htspg.runs.files import (
    CHECKPOINT_NAME,
    load_checkpoint,
    read_json,
    read_seed,
    read_summary,
    way_out,
    write_json,
)
from htspg.runs.learners import params_class, trainer_name
from htspg.versions import package_versions

#: each seed's random streams, spawned in this order from ``SeedSequence(seed)``: the initial
#: parameters, training, the periodic evaluations, the final evaluation, then the periodic and
#: final evaluations of the deterministic policy (every trainer draws its evaluation episodes
#: from the same streams, so their success measures agree; a stream added at the end leaves
#: the others' draws as they were)
STREAMS = ("init", "train", "eval", "final", "eval_det", "final_det")
#: the streams of each evaluation mode (:data:`htspg.runs.evaluation.MODES`):
#: periodic, final
MODE_STREAMS = {"": ("eval", "final"), "det_": ("eval_det", "final_det")}
#: ``config.json`` keys that describe the run folder rather than configure the run
RECORD_KEYS = ("seed", "task", "num_params", "htspg_version", "versions", "earlier_versions")
#: keys of the flat config.json written before the nested parameters (htspg 0.1), renamed
OLD_NAMES = {"demos": "demonstrations"}
#: progress columns a Stable-Baselines3 peer has no value for: SB3 reports no per-iteration
#: success, event rates or gradient norms, and peers' progress files keep no episode length
NOT_FOR_PEERS = (
    "success_rate",
    "eval_episode_length",
    "eval_det_episode_length",
    "estimate_norm",
    "grad_norm",
    "theta_norm",
)


def run_dir(out: Path | str, env: str, algo: str, policy: str, seed: int, tag: str = "") -> Path:
    """The folder of one seed's run: ``OUT/<env>/<algo>-<policy>[-<tag>]/seed_<k>``."""
    name = f"{algo}-{policy}" + (f"-{tag}" if tag else "")
    return Path(out) / env / name / f"seed_{seed}"


def config_dir(out: Path | str, config: TrainConfig) -> Path:
    """The folder holding every ``seed_<k>`` of a configuration."""
    return run_dir(out, config.env, config.algo, config.policy, 0, config.tag).parent


def check_writable(out: Path) -> None:
    """Create ``out`` if needed and check that a file can be written in it.

    The probe file has a unique name, so that jobs running in parallel into the same folder
    do not delete each other's probe.
    """
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".htspg-write-test-"):
            pass
    except OSError as exc:
        if exc.errno in NO_ROOM:  # writable, but full: freeing space is the way out too
            raise write_error(out, exc) from exc
        raise HtspgError(
            f"output folder {out} is not writable ({exc.strerror}); choose another --out"
        ) from exc


#: how often a run is checkpointed when its config's ``checkpoint_every`` is 0 (seconds of
#: work): it bounds the work a kill can lose without writing every iteration
CHECKPOINT_SECONDS = 30.0

LOCK_NAME = ".htspg.lock"
#: how long the lock of a holder whose main thread has ended is waited for (``_take_flock``)
EXITING_HOLDER_WAIT_S = 10.0


@contextmanager
def locked(folders: Iterable[Path]) -> Iterator[None]:
    """Hold every run folder's lock for the block, so that no second process writes into it.

    The lock is an ``flock`` on ``<folder>/.htspg.lock``, which also names its holder (process
    id and host). The operating system releases it when the holder exits, however it ends, so
    the lock of a killed process is taken over without a word (once its last thread has gone,
    which is waited for). A folder another process holds is an error naming that process.
    """
    with ExitStack() as stack:
        for folder in folders:
            stack.enter_context(_lock(folder))
        yield


@contextmanager
def _lock(folder: Path) -> Iterator[None]:
    import socket

    path = folder / LOCK_NAME
    make_dirs(folder, path)
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise write_error(path, exc) from exc
    try:
        if not _take_flock(fd):
            holder = _holder(fd)
            who = f"process {holder[0]} on {holder[1]}" if len(holder) >= 2 else "another process"
            raise HtspgError(
                f"run folder {folder} is in use by {who}; wait for it to finish, or stop it "
                "(the same command then resumes the run)"
            )
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)
        except OSError as exc:
            raise write_error(path, exc) from exc
        yield
    finally:
        os.close(fd)  # closing releases the flock


def _take_flock(fd: int) -> bool:
    """Take the lock on ``fd`` now, or once a holder that is exiting lets it go.

    An exiting process shows as a zombie as soon as its main thread has ended, but holds its
    flock until its last thread has closed its files: seconds, under heavy I/O, for the
    orphaned worker of a SIGKILLed sweep. The lock of such a holder (named in the lock file,
    on this host) is waited for up to :data:`EXITING_HOLDER_WAIT_S`; a live holder's is
    refused at once.
    """
    import fcntl
    import socket

    def take() -> bool:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
        return True

    if take():
        return True
    holder = _holder(fd)
    if len(holder) < 2 or holder[1] != socket.gethostname() or not holder[0].isdigit():
        return False
    if not main_thread_ended(int(holder[0])):
        return False
    deadline = time.monotonic() + EXITING_HOLDER_WAIT_S
    while time.monotonic() < deadline:
        time.sleep(0.05)
        if take():
            return True
    return False


def _holder(fd: int) -> list[str]:
    """The process id and host a lock file names (fewer fields if it names none)."""
    return os.pread(fd, 200, 0).decode(errors="replace").split()


def main_thread_ended(pid: int) -> bool:
    """Whether process ``pid`` is gone or its main thread has ended (a zombie leader: the
    process is exiting, though its last threads may still hold its files open)."""
    if not Path("/proc/self/stat").exists():  # no procfs (macOS): whether the pid is gone
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        except OSError:
            return False
        return False
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat.rsplit(")", 1)[1].split()[0] in ("Z", "X")


def write_config(
    folder: Path, config: TrainConfig, seed: int, task: BatchedTask, num_params: int
) -> None:
    """``config.json`` of one seed: the config without its seed list, plus the record — among
    it the package versions of this process (:func:`htspg.versions.package_versions`), and,
    when the seed was trained before under other versions (a resumed run), those too, under
    ``earlier_versions``. None of the record enters the fingerprint or the folder's name."""
    d = config.to_json()
    d.pop("seeds")
    versions = package_versions()
    record = {
        "seed": seed,
        "task": {"id": task.env_id, **task.config()},
        "num_params": int(num_params),
        "htspg_version": __version__,
        "versions": versions,
    }
    earlier = _earlier_versions(folder / "config.json", versions)
    if earlier:
        record["earlier_versions"] = earlier
    write_json(folder / "config.json", {**d, **record})


def _earlier_versions(path: Path, current: dict[str, str]) -> list[dict[str, str]]:
    """The version sets an existing ``config.json`` recorded that differ from ``current``
    (none for a new folder, one written before versions were recorded, or one unreadable)."""
    try:
        old = read_json(path) if path.exists() else {}
    except HtspgError:
        return []
    if not isinstance(old, dict):
        return []
    sets = [*old.get("earlier_versions", []), old.get("versions")]
    kept: list[dict[str, str]] = []
    for entry in sets:
        if isinstance(entry, dict) and entry and entry != current and entry not in kept:
            kept.append(entry)
    return kept


def recorded_versions(folders: Iterable[Path]) -> list[dict[str, Any]]:
    """The package versions the seed folders under the configuration ``folders`` recorded:
    each distinct set with the number of seed folders that trained under it (a resumed seed
    counts under every set it met), and ``{"versions": None, ...}`` for the seeds that
    recorded none (trained before runs recorded them)."""
    groups: list[dict[str, Any]] = []
    for folder in folders:
        try:
            seeds = seed_dirs(folder)
        except HtspgError:  # no seed folder there
            continue
        for seed in seeds:
            try:
                raw = read_json(seed / "config.json")
            except HtspgError:
                raw = {}
            raw = raw if isinstance(raw, dict) else {}
            sets = [*raw.get("earlier_versions", []), raw.get("versions")]
            sets = [s for s in sets if isinstance(s, dict) and s] or [None]
            for versions in sets:
                group = next((g for g in groups if g["versions"] == versions), None)
                if group is None:
                    group = {"versions": versions, "seed_folders": 0}
                    groups.append(group)
                group["seed_folders"] += 1
    return groups


def config_from_json(raw: dict[str, Any]) -> TrainConfig:
    """The config of a ``config.json``: the nested form, or the flat one of htspg 0.1 (whose
    every hyperparameter sat at the top level, those of other algorithms included)."""
    values = {OLD_NAMES.get(k, k): v for k, v in raw.items() if k not in RECORD_KEYS}
    for key, earlier in EARLIER_VALUES.items():  # fields added since: as the run played them
        values.setdefault(key, earlier)
    env, algo, policy = values.pop("env"), values.pop("algo"), values.pop("policy")
    if "algo_params" not in values:  # flat: keep what this algorithm and family take
        from htspg.distributions import family_params

        own = {p.name for p in params_of(params_class(algo))}
        own |= {p.name for p in family_params(policy)}
        values = {k: v for k, v in values.items() if k in own or k in run_fields()}
    return make_config(env, algo, policy, **{**values, "seeds": (int(raw["seed"]),)})


def read_config(folder: Path) -> TrainConfig:
    """The :class:`TrainConfig` a seed folder was trained with; a config.json that cannot be
    read or is not a run configuration raises an error naming it and the way out."""
    path = folder / "config.json"
    raw = read_json(path)
    if not isinstance(raw, dict) or not {"env", "algo", "policy", "seed"} <= set(raw):
        raise DamagedFileError(
            path, "it is not an htspg run configuration (env, algo, policy, seed)", way_out(path)
        )
    try:
        return config_from_json(raw)
    except (KeyError, TypeError, ValueError) as exc:  # valid JSON, but not of a config
        raise DamagedFileError(
            path, f"its values are not a run configuration ({exc!r})", way_out(path)
        ) from exc
    except HtspgError as exc:  # a value this htspg does not take: say which file holds it
        raise HtspgError(f"{path}: {exc}") from exc


def seed_dirs(path: Path) -> list[Path]:
    """The seed folders at or under ``path`` (those holding a ``config.json``)."""
    if (path / "config.json").exists():
        return [path]
    found = sorted(p.parent for p in path.rglob("config.json"))
    if not found:
        raise HtspgError(f"no run folders (with config.json) at or under {path}")
    return found


def final_params(folder: Path) -> np.ndarray:
    """The parameters a run ended with (summary.json), or stands at (its checkpoint)."""
    if (folder / "summary.json").exists():
        summary = read_summary(folder / "summary.json")
        if "theta" in summary:
            return np.asarray(summary["theta"], dtype=np.float64)
    if (folder / CHECKPOINT_NAME).exists():
        arrays, _ = load_checkpoint(folder / CHECKPOINT_NAME)
        return np.asarray(arrays["state_theta"], dtype=np.float64)
    raise HtspgError(f"{folder} has neither a summary.json with θ nor a checkpoint")


@dataclass(frozen=True)
class FinishedRun:
    """A run read back from its folder: its config, task, policy and final parameters."""

    folder: Path
    config: TrainConfig
    task: BatchedTask
    policy: Policy
    theta: np.ndarray


def load_run(folder: Path) -> FinishedRun:
    """Read a seed folder back as the policy it trained (for evaluate, render, reports)."""
    config = read_config(folder)
    if trainer_name(config.algo) != "native":
        raise HtspgError(f"{folder} holds an SB3 model (model.zip); load it with SB3")
    task = make_task(config.env)
    return FinishedRun(folder, config, task, make_policy(config, task), final_params(folder))


def progress_columns(task: BatchedTask, trainer: str = "native") -> list[str]:
    """The columns of ``progress.csv`` for a task; a peer's lack what SB3 does not report."""
    others = [f"{e}_rate" for e in task.event_reduce if e != task.success_event]
    columns = [
        "iteration",
        "env_steps",
        "trajectories",
        "mean_return",
        "success_rate",
        *others,
        "eval_mean_return",
        "eval_success_rate",
        *[f"eval_{c}" for c in others],
        "eval_episode_length",
        *[f"eval_det_{c}" for c in ("mean_return", "success_rate", *others, "episode_length")],
        "estimate_norm",
        "grad_norm",
        "theta_norm",
        "wall_s",
    ]
    if trainer == "native":
        return columns
    return [c for c in columns if c not in NOT_FOR_PEERS and c not in others]


def mode_cells(task: BatchedTask, ev: Evaluation, i: int, prefix: str) -> dict[str, float]:
    """Seed ``i``'s results of one evaluation mode as cells named ``<prefix>mean_return``,
    ``<prefix>success_rate``, ``<prefix><event>_rate``, ``<prefix>episode_length``."""
    row = {
        f"{prefix}mean_return": float(ev.mean_return[i]),
        f"{prefix}success_rate": float(ev.success_rate[i]),
        f"{prefix}episode_length": float(ev.episode_length[i]),
    }
    for name, values in ev.events.items():
        if name != task.success_event:
            row[f"{prefix}{name}_rate"] = float(values[i])
    return row


def eval_columns(task: BatchedTask, evs: dict[str, Evaluation], i: int) -> dict[str, float]:
    """The ``eval_*`` (stochastic) and ``eval_det_*`` (deterministic) cells of seed ``i`` of
    an evaluation in every mode (keyed by mode prefix, ``""`` and ``"det_"``)."""
    row: dict[str, float] = {}
    for mode, ev in evs.items():
        row.update(mode_cells(task, ev, i, f"eval_{mode}"))
    return row


def final_summary(
    task: BatchedTask, finals: dict[str, Evaluation], i: int, episodes: int, **counters: Any
) -> dict[str, Any]:
    """``summary.json`` of seed ``i`` of the final evaluation in every mode (``final_*``,
    ``final_det_*``); ``counters`` are the seed, iterations, env_steps, trajectories, wall_s
    and (for htspg's own runs) theta."""
    cells: dict[str, Any] = {}
    for mode, ev in finals.items():
        p = f"final_{mode}"
        cells[f"{p}success_rate"] = float(ev.success_rate[i])
        cells[f"{p}mean_return"] = float(ev.mean_return[i])
        for name, values in ev.events.items():
            if name != task.success_event:
                cells[f"{p}{name}_rate"] = float(values[i])
        cells[f"{p}episode_length"] = float(ev.episode_length[i])
    return {
        "seed": counters.pop("seed"),
        **cells,
        "final_eval_episodes": episodes,
        **counters,
    }


def budget_used(config: TrainConfig, iterations: int, env_steps: int) -> bool:
    """Whether a seed at ``iterations`` and ``env_steps`` has used its budget: the iterations,
    or the environment steps when capped (SB3's peers: the steps alone)."""
    if trainer_name(config.algo) != "native":
        return env_steps >= config.max_env_steps
    if iterations == config.iterations:
        return True
    return (
        bool(config.max_env_steps)
        and iterations < config.iterations
        and (env_steps >= config.max_env_steps)
    )


def written_by(config: TrainConfig, folder: Path) -> bool:
    """Whether ``folder``'s config.json was written by this configuration (seeds and budget
    aside); False when it is missing or unreadable."""
    try:
        written = read_config(folder)
    except HtspgError:
        return False
    return written.fingerprint() == config.fingerprint()


def finished_summary(config: TrainConfig, folder: Path) -> dict[str, Any] | None:
    """The summary of a seed finished by this configuration at this budget, else None.

    A summary.json or progress.csv that cannot be read, or a summary that is not of the
    iteration the progress table ends at, is not finished: the seed is handed to its
    trainer, which resumes or reports it, instead of being reused as it is.
    """
    if not (folder / "summary.json").exists() or not written_by(config, folder):
        return None
    try:
        _, summary = read_seed(folder)
    except HtspgError:
        return None
    assert summary is not None
    return summary if budget_used(config, summary["iterations"], summary["env_steps"]) else None


def progress_bar(total: int, desc: str, unit: str, enabled: bool, stream: TextIO | None) -> Any:
    """The tqdm bar of a training call on stderr (``unit`` "steps" or "it")."""
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        unit_scale=unit == "steps",
        file=stream or sys.stderr,
        disable=not enabled,
        dynamic_ncols=True,
        leave=False,
    )


@dataclass(frozen=True)
class RunResult:
    """The outcome of training one config: each seed's summary, totals."""

    config: TrainConfig
    out: Path
    summaries: list[dict[str, Any]]
    wall_s: float

    def to_json(self) -> dict[str, Any]:
        """The object ``htspg train --json`` prints."""
        return {
            "env": self.config.env,
            "algo": self.config.algo,
            "policy": self.config.policy,
            "env_steps": int(sum(s["env_steps"] for s in self.summaries)),
            "wall_s": self.wall_s,
            "out": str(self.out),
            "seeds": self.summaries,
            "config": self.config.to_json(),
        }


@dataclass(frozen=True)
class TrainOptions:
    """How to train, besides what: start over or resume, and the progress bar."""

    restart: bool = False
    """ignore existing checkpoints and summaries, start every seed over"""
    progress: bool = True
    """show a progress bar"""
    stream: TextIO | None = None
    """where the progress bar goes (default stderr)"""


class Trainer(Protocol):
    """What trains a config into run folders: the native runner, the SB3 trainer."""

    def __call__(self, config: TrainConfig, out: Path, options: TrainOptions) -> RunResult: ...


__all__ = [
    "CHECKPOINT_SECONDS",
    "FinishedRun",
    "MODE_STREAMS",
    "RunResult",
    "STREAMS",
    "TrainOptions",
    "Trainer",
    "budget_used",
    "check_writable",
    "config_dir",
    "config_from_json",
    "eval_columns",
    "final_params",
    "final_summary",
    "finished_summary",
    "load_run",
    "locked",
    "mode_cells",
    "progress_bar",
    "progress_columns",
    "read_config",
    "run_dir",
    "seed_dirs",
    "write_config",
    "written_by",
]
