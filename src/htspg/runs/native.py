"""Training runs: all seeds of a configuration stepped together, written to run folders.

Each seed has its own random streams (from ``SeedSequence(seed)``: parameter init, training,
periodic evaluation, final evaluation), so seed k gives the same progress alone or together
with other seeds. A seed's checkpoint holds everything that determines its future, so a killed
run resumes to the same result; seeds whose checkpoints stand at different iterations are
resumed as separate groups.
"""

from __future__ import annotations

import copy
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from htspg.algorithms import Algorithm, Sampler
from htspg.demos import DEFAULT_PATH, Demonstrations
from htspg.envs import make_task
from htspg.envs.base import BatchedTask
from htspg.errors import DamagedFileError, HtspgError
from htspg.imitation import clone, unseen_quality
from htspg.policies import Policy
from htspg.runs import stopping
from htspg.runs.bc_cache import cache_folder, cached_fit, fit_key
from htspg.runs.config import (
    TrainConfig,
    earlier_fingerprint,
    fingerprint_diff,
    make_policy,
)
from htspg.runs.evaluation import evaluate_modes
from htspg.runs.files import (
    CHECKPOINT_NAME,
    atomic_write_text,
    load_checkpoint,
    progress_text,
    read_summary,
    save_checkpoint,
    write_json,
    write_progress,
)
from htspg.runs.folder import (
    CHECKPOINT_SECONDS,
    MODE_STREAMS,
    STREAMS,
    RunResult,
    TrainOptions,
    budget_used,
    check_writable,
    eval_columns,
    final_summary,
    locked,
    progress_bar,
    progress_columns,
    run_dir,
    write_config,
)
from htspg.runs.tensorboard import NoLog, TensorBoardLog, make_log


@dataclass
class Components:
    """The objects a config builds: task, policy, algorithm and, if it learns from them, the
    demonstrations."""

    task: BatchedTask
    policy: Policy
    algorithm: Algorithm
    demonstrations: Demonstrations | None = None


def build(config: TrainConfig) -> Components:
    """Build the task, policy and algorithm a config describes (and load its demonstrations
    when the algorithm or the warm start needs them)."""
    task = make_task(config.env)
    algorithm = config.learner()
    demos = None
    if config.bc_warm_start or algorithm.needs_demonstrations():
        demos = load_demonstrations(config.demonstrations, task)
    return Components(task, make_policy(config, task), algorithm, demos)


def load_demonstrations(path: str, task: BatchedTask) -> Demonstrations:
    """The demonstrations at ``path`` (empty: the packaged ones), checked against the task."""
    source = path or DEFAULT_PATH
    demos = Demonstrations.load(source)
    if demos.obs.shape[1] != task.obs_dim or demos.action.shape[1] != task.act_dim:
        raise HtspgError(
            f"demonstrations {source} have observations of {demos.obs.shape[1]} and actions of "
            f"{demos.action.shape[1]} entries; task {task.name} has {task.obs_dim} and "
            f"{task.act_dim}; give --demonstrations of this task"
        )
    return demos


def _generator(
    state: dict[str, Any] | None, seed_seq: np.random.SeedSequence
) -> np.random.Generator:
    rng = np.random.Generator(np.random.PCG64(seed_seq))
    if state is not None:
        rng.bit_generator.state = state
    return rng


@dataclass
class SeedRun:
    """One seed's run: its folder, random streams, algorithm state and progress rows."""

    seed: int
    folder: Path
    rngs: dict[str, np.random.Generator]
    state: dict[str, np.ndarray]
    iteration: int = 0
    env_steps: int = 0
    trajectories: int = 0
    wall_s: float = 0.0
    rows: list[dict[str, Any]] = field(default_factory=list)
    summary: dict[str, Any] | None = None

    @classmethod
    def open(
        cls, config: TrainConfig, comp: Components, out: Path, seed: int, restart: bool
    ) -> SeedRun:
        """Start a seed afresh, or resume it from its checkpoint, or load it when finished."""
        folder = run_dir(out, comp.task.name, config.algo, config.policy, seed, config.tag)
        streams = np.random.SeedSequence(seed).spawn(len(STREAMS))
        ckpt = folder / CHECKPOINT_NAME
        if restart or not ckpt.exists():
            return cls._start(config, comp, seed, folder, streams)
        arrays, meta = load_checkpoint(ckpt)
        _check_resumable(config, ckpt, meta)
        # a checkpoint written before a stream was added has no state for it: it starts afresh
        rngs = {
            name: _generator(meta["rng"].get(name), s)
            for name, s in zip(STREAMS, streams, strict=True)
        }
        run = cls(
            seed,
            folder,
            rngs,
            {k[len("state_") :]: v for k, v in arrays.items() if k.startswith("state_")},
            iteration=meta["iteration"],
            env_steps=meta["env_steps"],
            trajectories=meta["trajectories"],
            wall_s=meta["wall_s"],
            rows=meta["rows"],
        )
        if budget_used(config, run.iteration, run.env_steps):
            run.summary = run.written_summary(progress_columns(comp.task))
        return run

    def written_summary(self, columns: list[str]) -> dict[str, Any] | None:
        """The summary.json of a seed whose checkpoint has used its budget, its progress.csv
        made to match the checkpoint; None when the summary is missing, cannot be read or is
        of another iteration (the seed was stopped, or a write failed, between its final
        checkpoint and its summary): the seed is then finished again from the checkpoint,
        which writes that summary exactly, the checkpoint keeping the final evaluation's
        stream unused."""
        path = self.folder / "summary.json"
        if not path.exists():
            return None
        try:
            summary = read_summary(path)
        except DamagedFileError as exc:
            _note(f"{path} is damaged ({exc.problem}); writing it anew from {CHECKPOINT_NAME}")
            return None
        if (summary["iterations"], summary["env_steps"]) != (self.iteration, self.env_steps):
            return None
        progress = self.folder / "progress.csv"
        text = progress_text(self.rows, columns)
        try:
            intact = progress.read_bytes() == text.encode()
        except OSError:
            intact = False
        if not intact:  # the checkpoint holds every row: the table is rewritten exactly
            _note(f"{progress} does not match {CHECKPOINT_NAME}; writing it anew from it")
            atomic_write_text(progress, text)
        return summary

    @classmethod
    def _start(
        cls,
        config: TrainConfig,
        comp: Components,
        seed: int,
        folder: Path,
        streams: list[np.random.SeedSequence],
    ) -> SeedRun:
        """A seed at iteration 0: θ0 from its init stream (behaviour-cloned if asked)."""
        rngs = {name: _generator(None, s) for name, s in zip(STREAMS, streams, strict=True)}
        theta0 = comp.policy.initial_params(rngs["init"])
        if config.bc_warm_start:
            theta0 = warm_start(config, comp, theta0, folder)
        state = {k: v[0] for k, v in comp.algorithm.initial_state(theta0[None]).items()}
        return cls(seed, folder, rngs, state)

    def save(self, config: TrainConfig, columns: list[str]) -> None:
        """Checkpoint, then the progress table (both atomic)."""
        meta = {
            "fingerprint": config.fingerprint(),
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "trajectories": self.trajectories,
            "wall_s": self.wall_s,
            "rng": {name: rng.bit_generator.state for name, rng in self.rngs.items()},
            "rows": self.rows,
        }
        arrays = {f"state_{k}": v for k, v in self.state.items()}
        save_checkpoint(self.folder / CHECKPOINT_NAME, arrays, meta)
        write_progress(self.folder / "progress.csv", self.rows, columns)

    def record(
        self,
        k: int,
        stats: Any,
        i: int,
        state: dict[str, np.ndarray],
        training: dict[str, np.ndarray],
        wall_s: float,
        theta_norm: float,
    ) -> None:
        """Count seed ``i``'s share of iteration ``k`` and append its progress row
        (``training``: the batch's per-seed cells, :func:`training_cells`; ``theta_norm``:
        ‖θ_{k+1}‖ of the learned parameters)."""
        self.iteration = k
        self.env_steps += int(stats.env_steps[i])
        self.trajectories += int(stats.trajectories[i])
        self.wall_s = wall_s
        row: dict[str, Any] = {
            "iteration": k,
            "env_steps": self.env_steps,
            "trajectories": self.trajectories,
            **{column: float(values[i]) for column, values in training.items()},
            "estimate_norm": float(stats.estimate_norm[i]),
            "grad_norm": float(stats.direction_norm[i]),
            "theta_norm": theta_norm,
            "wall_s": self.wall_s,
        }
        self.rows.append(row)
        self.state = {key: value[i] for key, value in state.items()}


def warm_start(
    config: TrainConfig, comp: Components, theta0: np.ndarray, folder: Path
) -> np.ndarray:
    """θ0 behaviour-cloned on the demonstrations (docs/design.md §4), the fit recorded in the
    seed's ``bc.json``. With ``obs_norm`` the observation statistics start from the
    demonstrations' observations, so that the fit is of the location the first iteration
    plays rather than one whose inputs the first training batch would re-standardize. A fit
    another run of the same output folder made already is loaded (:mod:`clone_cache`)."""
    demos = comp.demonstrations
    assert demos is not None
    rows = np.zeros(len(demos.obs), dtype=np.int64)
    theta0 = comp.policy.observe(theta0[None], demos.obs, rows)[0]
    fit_args = (comp.policy, theta0, demos, config.bc_steps, config.bc_holdout, config.bc_patience)
    fit = cached_fit(
        cache_folder(folder),
        fit_key(config, theta0, demos),
        lambda: clone(*fit_args).with_unseen(unseen_quality(*fit_args)),
    )
    settings = {
        "max_steps": config.bc_steps,
        "holdout": config.bc_holdout,
        "patience": config.bc_patience if config.bc_holdout else None,
    }
    write_json(folder / "bc.json", fit.record(**settings))
    return fit.theta


def training_cells(task: BatchedTask, batch: Any) -> dict[str, np.ndarray]:
    """The training batch's progress cells of every seed, once per iteration: the mean
    return, the success rate and each other event's rate."""
    events = {name: batch.per_seed(v) for name, v in batch.events.items()}
    cells = {
        "mean_return": batch.per_seed(batch.episode_return),
        "success_rate": events[task.success_event],
    }
    cells.update({f"{n}_rate": v for n, v in events.items() if n != task.success_event})
    return cells


def _note(message: str) -> None:
    """One ``htspg: note:`` line on stderr: a run folder repaired on the way."""
    print(f"htspg: note: {message}", file=sys.stderr)


def _check_resumable(config: TrainConfig, ckpt: Path, meta: dict[str, Any]) -> None:
    """A checkpoint resumes only the configuration that wrote it, within the iterations."""
    old, new = meta.get("fingerprint") or {}, config.fingerprint()
    if "algo_params" not in old:
        raise HtspgError(
            f"checkpoint {ckpt} was written by htspg 0.1, whose configs were flat; it cannot "
            "be resumed: run with --restart to start over, or use another --out (its finished "
            "runs can still be evaluated and plotted)"
        )
    old = earlier_fingerprint(old, new)  # the fields added since it was written, as they were
    if old != new:
        diff = fingerprint_diff(old, new)
        if diff == ["backend"]:
            raise HtspgError(
                f"checkpoint {ckpt} was played by the {old['backend']} rollout; resume it with "
                f"--backend {old['backend']}, or run with --restart to start over"
            )
        raise HtspgError(
            f"checkpoint {ckpt} was written by a different configuration (differs in: "
            f"{', '.join(diff)}); run with --restart to start over, or use another --out"
        )
    if meta["iteration"] > config.iterations:
        raise HtspgError(
            f"checkpoint {ckpt} is at iteration {meta['iteration']}, beyond --iterations "
            f"{config.iterations}; raise --iterations or use --restart"
        )


def train(config: TrainConfig, out: Path, options: TrainOptions) -> RunResult:
    """Train every seed of ``config`` (an htspg algorithm); write, resume or reuse their run
    folders under ``out``."""
    config.validate()
    started = time.perf_counter()
    torch.set_num_threads(1)
    check_writable(out)
    comp = build(config)
    with locked(
        run_dir(out, comp.task.name, config.algo, config.policy, s, config.tag)
        for s in config.seeds
    ):
        return _train_locked(config, out, options, comp, started)


def _train_locked(
    config: TrainConfig, out: Path, options: TrainOptions, comp: Components, started: float
) -> RunResult:
    """:func:`train` with every seed's run folder locked."""
    # --tensorboard: a copy of the progress rows, written as they complete (none: a no-op)
    board = make_log(config.tensorboard, comp.task.name, config.algo, config.policy, config.tag)
    runs = [SeedRun.open(config, comp, out, seed, options.restart) for seed in config.seeds]
    for run in runs:
        write_config(run.folder, config, run.seed, comp.task, comp.policy.num_params)
    unwritten = [
        r for r in runs if r.summary is None and budget_used(config, r.iteration, r.env_steps)
    ]
    if unwritten:  # at their budget, their summary lost: finish them again, training nothing
        finalize(config, comp, unwritten, progress_columns(comp.task))
    pending = [r for r in runs if r.summary is None]
    groups: dict[int, list[SeedRun]] = {}
    for run in pending:
        groups.setdefault(run.iteration, []).append(run)
    if config.max_env_steps:  # a step budget: the bar counts environment steps of all seeds
        total = sum(max(0, config.max_env_steps - r.env_steps) for r in pending)
    else:
        total = sum(config.iterations - it for it in groups)  # one update per group iteration
    desc = f"{comp.task.name} {config.algo}-{config.policy}"
    unit = "steps" if config.max_env_steps else "it"
    bar = progress_bar(total, desc, unit, options.progress, options.stream)
    try:
        board.open(runs)
        for _, group in sorted(groups.items()):
            GroupRun(config, comp, group, bar, board).run()
    finally:
        bar.close()
        board.close()
    summaries = [r.summary for r in runs]
    assert all(s is not None for s in summaries)
    return RunResult(config, out, summaries, time.perf_counter() - started)  # type: ignore[arg-type]


class GroupRun:
    """A group of seeds that stand at the same iteration, stepped together until each has
    used its budget.

    A seed that reaches its budget is evaluated, written and dropped from the group; the
    others go on. Every random draw comes from a seed's own streams, so which seeds share a
    group never changes a seed's results.
    """

    def __init__(
        self,
        config: TrainConfig,
        comp: Components,
        group: list[SeedRun],
        bar: Any,
        board: TensorBoardLog | NoLog,
    ):
        self.config, self.comp, self.bar = config, comp, bar
        self.board = board  # --tensorboard's event folders (NoLog: none)
        self.columns = progress_columns(comp.task)
        self.members = list(group)
        self.state = {k: np.stack([r.state[k] for r in group]) for k in group[0].state}
        self.sampler = Sampler(
            comp.task,
            comp.policy,
            [r.rngs["train"] for r in group],
            config.batch_size,
            config.gamma,
            comp.demonstrations,
            config.backend,
        )
        self.wall0 = {r.seed: r.wall_s for r in group}
        self.t0 = self.last_save = time.perf_counter()

    def run(self) -> None:
        """Iterate until every member is finished, or until a stop is requested: then every
        member is checkpointed at the last whole iteration and :class:`RunStopped` raised."""
        if self.members[0].iteration == 0 and not self.members[0].rows:
            self._evaluate_start()
        k = self.members[0].iteration
        while self.members:
            k += 1
            streams = [r.rngs["train"].bit_generator.state for r in self.members]
            try:  # the update writes nothing; an abandoned one's draws are put back
                self.state, stats = stopping.attempt(
                    lambda: self.comp.algorithm.iterate(self.state, self.sampler)
                )
            except stopping.Aborted:
                for run, before in zip(self.members, streams, strict=True):
                    run.rngs["train"].bit_generator.state = before
                self._stop(k - 1)
            elapsed = time.perf_counter() - self.t0
            training = training_cells(self.comp.task, stats.batch)
            theta_norms = self._theta_norms()
            for i, run in enumerate(self.members):
                wall = self.wall0[run.seed] + elapsed
                run.record(k, stats, i, self.state, training, wall, float(theta_norms[i]))
            done = np.array(
                [budget_used(self.config, r.iteration, r.env_steps) for r in self.members]
            )
            self._evaluate_due(k, stats, done)
            self.board.write(self.members)  # the rows of iteration k are complete now
            self._advance_bar(stats)
            if done.any():
                self._finish(done)
            self._checkpoint_if_due(k)
            if stopping.requested() is not None and self.members:
                self._stop(k)

    def _stop(self, k: int) -> None:
        """Checkpoint every member at iteration ``k`` and raise :class:`RunStopped`."""
        for run in self.members:
            run.save(self.config, self.columns)
        folders = sorted({str(r.folder.parent) for r in self.members})
        seeds = ",".join(str(r.seed) for r in self.members)
        signum = stopping.requested() or 15
        raise stopping.RunStopped(
            signum, f"at iteration {k} of seeds {seeds} (checkpointed in {', '.join(folders)})"
        )

    def _theta_norms(self) -> np.ndarray:
        """‖θ‖ of every member's learned parameters (an ``obs_norm`` location's statistics,
        which no update moves, left out)."""
        learned = self.comp.policy.learned_params(self.state["theta"])
        return np.array([np.linalg.norm(row) for row in learned])  # row by row, as ever

    def _evaluate_start(self) -> None:
        """Iteration 0's row: the initial (or warm-start) policy's evaluation, both modes."""
        task, theta = self.comp.task, self.state["theta"]
        rngs = mode_rngs(self.members, periodic=True)
        ev = evaluate_modes(
            task, self.comp.policy, theta, rngs, self.config.eval_episodes, self.config.backend
        )
        theta_norms = self._theta_norms()
        for i, run in enumerate(self.members):
            run.rows = [
                {
                    "iteration": 0,
                    "env_steps": 0,
                    "trajectories": 0,
                    **eval_columns(task, ev, i),
                    "theta_norm": float(theta_norms[i]),
                    "wall_s": run.wall_s,
                }
            ]

    def _evaluate_due(self, k: int, stats: Any, done: np.ndarray) -> None:
        """Evaluate the members that finished or whose evaluation is due at iteration ``k``."""
        config, members = self.config, self.members
        if config.eval_every_steps:
            every = config.eval_every_steps
            before = [r.env_steps - int(n) for r, n in zip(members, stats.env_steps, strict=True)]
            due = np.array(
                [r.env_steps // every > b // every for r, b in zip(members, before, strict=True)]
            )
        else:
            due = np.full(len(members), k % config.eval_every == 0)
        evaluated = np.flatnonzero(done | due)
        if not evaluated.size:
            return
        ev = evaluate_modes(
            self.comp.task,
            self.comp.policy,
            self.state["theta"][evaluated],
            mode_rngs([members[i] for i in evaluated], periodic=True),
            config.eval_episodes,
            config.backend,
        )
        for j, i in enumerate(evaluated):
            members[i].rows[-1].update(eval_columns(self.comp.task, ev, j))
        self.bar.set_postfix(eval_success=f"{ev[''].success_rate.mean():.2f}", refresh=False)

    def _advance_bar(self, stats: Any) -> None:
        budget = self.config.max_env_steps
        if not budget:
            self.bar.update(1)
            return
        self.bar.update(
            sum(
                min(int(n), max(0, budget - (r.env_steps - int(n))))
                for r, n in zip(self.members, stats.env_steps, strict=True)
            )
        )

    def _finish(self, done: np.ndarray) -> None:
        """Finalize the members that are done and drop them from the group."""
        finalize(
            self.config,
            self.comp,
            [r for r, d in zip(self.members, done, strict=True) if d],
            self.columns,
        )
        keep = np.flatnonzero(~done)
        self.members = [self.members[i] for i in keep]
        self.state = {key: value[keep] for key, value in self.state.items()}
        self.sampler.rngs = [r.rngs["train"] for r in self.members]

    def _checkpoint_if_due(self, k: int) -> None:
        every = self.config.checkpoint_every
        due = (
            k % every == 0 if every else time.perf_counter() - self.last_save >= CHECKPOINT_SECONDS
        )
        if due and self.members:
            for run in self.members:
                run.save(self.config, self.columns)
            self.last_save = time.perf_counter()


def mode_rngs(runs: list[SeedRun], periodic: bool) -> dict[str, list[np.random.Generator]]:
    """Each evaluation mode's generators of ``runs``: the periodic streams themselves, or
    copies of the final ones."""
    if periodic:
        return {m: [r.rngs[s[0]] for r in runs] for m, s in MODE_STREAMS.items()}
    return {m: [copy.deepcopy(r.rngs[s[1]]) for r in runs] for m, s in MODE_STREAMS.items()}


def finalize(
    config: TrainConfig, comp: Components, runs: list[SeedRun], columns: list[str]
) -> None:
    """Evaluate the final policies of ``runs`` on fresh episodes; write their summaries."""
    task = comp.task
    theta = np.stack([r.state["theta"] for r in runs])
    # Copies: the checkpoint keeps the final stream unused, so a run extended to a larger
    # budget evaluates its final policy on the same episodes an uninterrupted run would.
    final_rngs = mode_rngs(runs, periodic=False)
    final = evaluate_modes(
        task, comp.policy, theta, final_rngs, config.final_eval_episodes, config.backend
    )
    for i, run in enumerate(runs):
        run.summary = final_summary(
            task,
            final,
            i,
            config.final_eval_episodes,
            seed=run.seed,
            iterations=run.iteration,
            env_steps=run.env_steps,
            trajectories=run.trajectories,
            wall_s=run.wall_s,
            theta=run.state["theta"].tolist(),
        )
        run.save(config, columns)
        write_json(run.folder / "summary.json", run.summary)


__all__ = [
    "Components",
    "GroupRun",
    "SeedRun",
    "build",
    "finalize",
    "load_demonstrations",
    "mode_rngs",
    "train",
]
