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
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import torch

from htspg import __version__
from htspg.algorithms import PEER_ALGORITHMS, Algorithm, Sampler, make_algorithm
from htspg.algorithms.storm_pg import default_horizon
from htspg.distributions import make_family
from htspg.envs import make_task
from htspg.envs.base import BatchedTask
from htspg.errors import HtspgError
from htspg.experiments.config import TrainConfig
from htspg.experiments.evaluation import Evaluation, evaluate
from htspg.experiments.store import (
    CHECKPOINT_NAME,
    load_checkpoint,
    read_json,
    run_dir,
    save_checkpoint,
    write_json,
    write_progress,
)
from htspg.imitation import behaviour_clone, load_demonstrations
from htspg.policies import Policy, make_location

CHECKPOINT_SECONDS = 30.0
STREAMS = ("init", "train", "eval", "final")


@dataclass
class Components:
    """The objects a config builds: task, policy and algorithm."""

    task: BatchedTask
    policy: Policy
    algorithm: Algorithm


def build(config: TrainConfig) -> Components:
    """Build the task, policy and algorithm a config describes."""
    task = make_task(config.env)
    family = make_family(config.policy, **config.family_params())
    location = make_location(config.location, task.obs_dim, task.act_dim, config.hidden)
    policy = Policy(family, location, config.sigma, config.learn_sigma)
    algorithm = make_algorithm(
        config.algo,
        lr=config.lr,
        beta=config.beta,
        independent_batches=config.independent_batches,
        alpha=config.alpha,
        initial_batch_size=config.initial_batch_size or 4 * config.batch_size,
        horizon=config.horizon or default_horizon(config.gamma),
        weight_clip=config.weight_clip or None,
        gamma=config.gamma,
        max_kl=config.max_kl,
        min_batch_steps=config.min_batch_steps,
        delta0=config.delta0,
        demos=config.demos,
        guidance=config.guidance,
    )
    return Components(task, policy, algorithm)


def progress_columns(task: BatchedTask) -> list[str]:
    """The columns of ``progress.csv`` for a task."""
    others = [f"{e}_rate" for e in task.event_reduce if e != task.success_event]
    return [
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
        "estimate_norm",
        "grad_norm",
        "theta_norm",
        "wall_s",
    ]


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
            rngs = {name: _generator(None, s) for name, s in zip(STREAMS, streams, strict=True)}
            theta0 = comp.policy.initial_params(rngs["init"])
            if config.bc_warm_start:
                theta0 = behaviour_clone(
                    comp.policy, theta0, load_demonstrations(config.demos), config.bc_steps
                )
            state = {k: v[0] for k, v in comp.algorithm.initial_state(theta0[None]).items()}
            return cls(seed, folder, rngs, state)
        arrays, meta = load_checkpoint(ckpt)
        if meta.get("fingerprint") != config.fingerprint():
            old, new = meta.get("fingerprint") or {}, config.fingerprint()
            diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
            raise HtspgError(
                f"checkpoint {ckpt} was written by a different configuration (differs in: "
                f"{', '.join(diff)}); run with --restart to start over, or use another --out"
            )
        if meta["iteration"] > config.iterations:
            raise HtspgError(
                f"checkpoint {ckpt} is at iteration {meta['iteration']}, beyond --iterations "
                f"{config.iterations}; raise --iterations or use --restart"
            )
        rngs = {
            name: _generator(meta["rng"][name], s) for name, s in zip(STREAMS, streams, strict=True)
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
        summary = folder / "summary.json"
        if _finished(config, run) and summary.exists():
            run.summary = read_json(summary)
        return run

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


@dataclass(frozen=True)
class RunResult:
    """The outcome of ``train``: the config, each seed's summary, totals."""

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


ProgressFactory = Callable[[int, str], Any]


def train(
    config: TrainConfig,
    out: Path | str = "runs",
    *,
    restart: bool = False,
    progress: bool = True,
    stream: TextIO | None = None,
) -> RunResult:
    """Train every seed of ``config``; write, resume or reuse their run folders under ``out``.

    The Stable-Baselines3 peers (``sb3-ppo``, ``sb3-sac``) are trained by
    :func:`htspg.experiments.peers.train_peer` into the same run-folder layout.
    """
    config.validate()
    if config.algo in PEER_ALGORITHMS:
        from htspg.experiments.peers import train_peer

        return train_peer(config, out, restart=restart, progress=progress, stream=stream)
    started = time.perf_counter()
    torch.set_num_threads(1)
    out = Path(out)
    _check_writable(out)
    comp = build(config)
    runs = [SeedRun.open(config, comp, out, seed, restart) for seed in config.seeds]
    for run in runs:
        _write_config(run, config, comp)
    pending = [r for r in runs if r.summary is None]
    groups: dict[int, list[SeedRun]] = {}
    for run in pending:
        groups.setdefault(run.iteration, []).append(run)
    if config.max_env_steps:  # a step budget: the bar counts environment steps of all seeds
        total = sum(max(0, config.max_env_steps - r.env_steps) for r in pending)
    else:
        total = sum(config.iterations - it for it in groups)  # one update per group iteration
    desc = f"{comp.task.name} {config.algo}-{config.policy}"
    bar = _progress_bar(total, desc, "steps" if config.max_env_steps else "it", progress, stream)
    try:
        for _, group in sorted(groups.items()):
            _run_group(config, comp, group, bar)
    finally:
        bar.close()
    summaries = [r.summary for r in runs]
    assert all(s is not None for s in summaries)
    return RunResult(config, out, summaries, time.perf_counter() - started)  # type: ignore[arg-type]


def _check_writable(out: Path) -> None:
    """Create ``out`` if needed and check that a file can be written in it.

    The probe file has a unique name, so that jobs running in parallel into the same folder
    do not delete each other's probe.
    """
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".htspg-write-test-"):
            pass
    except OSError as exc:
        raise HtspgError(
            f"output folder {out} is not writable ({exc.strerror}); choose another --out"
        ) from exc


def _write_config(run: SeedRun, config: TrainConfig, comp: Components) -> None:
    d = config.to_json()
    d.pop("seeds")
    write_json(
        run.folder / "config.json",
        {
            "seed": run.seed,
            **d,
            "task": {"id": comp.task.env_id, **comp.task.config()},
            "num_params": comp.policy.num_params,
            "htspg_version": __version__,
        },
    )


def _progress_bar(total: int, desc: str, unit: str, enabled: bool, stream: TextIO | None) -> Any:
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


def _eval_columns(task: BatchedTask, ev: Evaluation, i: int) -> dict[str, float]:
    row = {
        "eval_mean_return": float(ev.mean_return[i]),
        "eval_success_rate": float(ev.success_rate[i]),
        "eval_episode_length": float(ev.episode_length[i]),
    }
    for name, values in ev.events.items():
        if name != task.success_event:
            row[f"eval_{name}_rate"] = float(values[i])
    return row


def _finished(config: TrainConfig, run: SeedRun) -> bool:
    """Whether a seed has used its budget: the iterations, or the environment steps if set."""
    if run.iteration >= config.iterations:
        return True
    return bool(config.max_env_steps) and run.env_steps >= config.max_env_steps


def _run_group(config: TrainConfig, comp: Components, group: list[SeedRun], bar: Any) -> None:
    """Step a group of seeds that stand at the same iteration until each has used its budget.

    A seed that reaches its budget is evaluated, written and dropped from the group; the
    others go on. Every random draw comes from a seed's own streams, so which seeds share a
    group never changes a seed's results.
    """
    task, policy, algorithm = comp.task, comp.policy, comp.algorithm
    columns = progress_columns(task)
    state = {k: np.stack([r.state[k] for r in group]) for k in group[0].state}
    members = list(group)
    sampler = Sampler(
        task, policy, [r.rngs["train"] for r in members], config.batch_size, config.gamma
    )
    wall0 = {r.seed: r.wall_s for r in members}
    t0 = last_save = time.perf_counter()
    if members[0].iteration == 0:
        ev = evaluate(
            task, policy, state["theta"], [r.rngs["eval"] for r in members], config.eval_episodes
        )
        for i, run in enumerate(members):
            run.rows = [
                {
                    "iteration": 0,
                    "env_steps": 0,
                    "trajectories": 0,
                    **_eval_columns(task, ev, i),
                    "theta_norm": float(np.linalg.norm(state["theta"][i])),
                    "wall_s": run.wall_s,
                }
            ]
    k = members[0].iteration
    while members:
        k += 1
        state, stats = algorithm.iterate(state, sampler)
        elapsed = time.perf_counter() - t0
        batch = stats.batch
        train_events = {name: batch.per_seed(v) for name, v in batch.events.items()}
        mean_return = batch.per_seed(batch.episode_return)
        for i, run in enumerate(members):
            run.iteration = k
            run.env_steps += int(stats.env_steps[i])
            run.trajectories += int(stats.trajectories[i])
            run.wall_s = wall0[run.seed] + elapsed
            row: dict[str, Any] = {
                "iteration": k,
                "env_steps": run.env_steps,
                "trajectories": run.trajectories,
                "mean_return": float(mean_return[i]),
                "success_rate": float(train_events[task.success_event][i]),
                "estimate_norm": float(stats.estimate_norm[i]),
                "grad_norm": float(stats.direction_norm[i]),
                "theta_norm": float(np.linalg.norm(state["theta"][i])),
                "wall_s": run.wall_s,
            }
            for name, values in train_events.items():
                if name != task.success_event:
                    row[f"{name}_rate"] = float(values[i])
            run.rows.append(row)
            run.state = {key: value[i] for key, value in state.items()}
        done = np.array([_finished(config, r) for r in members])
        if config.eval_every_steps:
            before = [r.env_steps - int(n) for r, n in zip(members, stats.env_steps, strict=True)]
            due_eval = np.array(
                [
                    r.env_steps // config.eval_every_steps > b // config.eval_every_steps
                    for r, b in zip(members, before, strict=True)
                ]
            )
        else:
            due_eval = np.full(len(members), k % config.eval_every == 0)
        evaluated = np.flatnonzero(done | due_eval)
        if evaluated.size:
            ev = evaluate(
                task,
                policy,
                state["theta"][evaluated],
                [members[i].rngs["eval"] for i in evaluated],
                config.eval_episodes,
            )
            for j, i in enumerate(evaluated):
                members[i].rows[-1].update(_eval_columns(task, ev, j))
            bar.set_postfix(eval_success=f"{ev.success_rate.mean():.2f}", refresh=False)
        if config.max_env_steps:
            bar.update(
                sum(
                    min(int(n), max(0, config.max_env_steps - (r.env_steps - int(n))))
                    for r, n in zip(members, stats.env_steps, strict=True)
                )
            )
        else:
            bar.update(1)
        if done.any():
            _finalize(config, comp, [r for r, d in zip(members, done, strict=True) if d], columns)
            keep = np.flatnonzero(~done)
            members = [members[i] for i in keep]
            state = {key: value[keep] for key, value in state.items()}
            sampler.rngs = [r.rngs["train"] for r in members]
        due = (
            k % config.checkpoint_every == 0
            if config.checkpoint_every
            else time.perf_counter() - last_save >= CHECKPOINT_SECONDS
        )
        if due and members:
            for run in members:
                run.save(config, columns)
            last_save = time.perf_counter()


def _finalize(
    config: TrainConfig, comp: Components, runs: list[SeedRun], columns: list[str]
) -> None:
    """Evaluate the final policies of ``runs`` on fresh episodes; write their summaries."""
    task = comp.task
    theta = np.stack([r.state["theta"] for r in runs])
    # Copies: the checkpoint keeps the final stream unused, so a run extended to a larger
    # budget evaluates its final policy on the same episodes an uninterrupted run would.
    final_rngs = [copy.deepcopy(r.rngs["final"]) for r in runs]
    final = evaluate(task, comp.policy, theta, final_rngs, config.final_eval_episodes)
    for i, run in enumerate(runs):
        run.summary = {
            "seed": run.seed,
            "final_success_rate": float(final.success_rate[i]),
            "final_mean_return": float(final.mean_return[i]),
            **{
                f"final_{name}_rate": float(v[i])
                for name, v in final.events.items()
                if name != task.success_event
            },
            "final_episode_length": float(final.episode_length[i]),
            "final_eval_episodes": config.final_eval_episodes,
            "iterations": run.iteration,
            "env_steps": run.env_steps,
            "trajectories": run.trajectories,
            "wall_s": run.wall_s,
            "theta": run.state["theta"].tolist(),
        }
        run.save(config, columns)
        write_json(run.folder / "summary.json", run.summary)
