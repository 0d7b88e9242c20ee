"""The peers — Stable-Baselines3's PPO and SAC, SBX's SAC — trained into htspg's run folders.

The trainer of the peers (:data:`htspg.runs.learners.PEERS`; their libraries' default
hyperparameters, CPU, one torch thread, one XLA thread). ``sbx-sac`` is trained exactly as
``sb3-sac`` below (SBX keeps SB3's API: ``learn``, callbacks, ``save``/``load``, replay
buffer), with SBX's ``MlpPolicy`` or :class:`htspg.sbx.HeavyTailedSACPolicy`.
``htspg reproduce sparse-1d --with-peers`` adds SB3 PPO and SAC to the panels of the sparse
1-D tasks, so a reader sees HT-SPG next to what they would otherwise pick, and
``htspg reproduce peers-heavy-tailed`` gives PPO heavy-tailed policies. A peer is an ordinary
:class:`~htspg.runs.config.TrainConfig` with ``algo`` ``sb3-ppo`` or ``sb3-sac``:
``sb3-ppo`` with policy ``gaussian`` is SB3's own ``MlpPolicy`` (diagonal Gaussian), with any
other family :class:`htspg.sb3.HeavyTailedPolicy` (same networks, same initial scale
``log_std_init = 0``); ``sb3-sac`` with ``gaussian`` is SB3's own SAC ``MlpPolicy``
(tanh-squashed Gaussian), with any other family :class:`htspg.sb3.HeavyTailedSACPolicy` (the
family squashed by tanh, SB3's SAC networks and log-scale head). The learner's
``noise_color``, ``use_sde`` and ``pink_noise`` fields choose the exploration noise instead of
white: htspg's coloured noise for any family, SB3's gSDE, pink-noise-rl's ``PinkNoiseDist``
(:func:`make_model`).
:func:`htspg.runs.train.train` hands such configs to :func:`train_peer`, so every
executor runs them like any other job.

PPO steps :data:`PPO_ENVS` copies of the task's Gymnasium environment
(``htspg.envs.ENV_IDS``) for ``2048 / PPO_ENVS`` steps each, so that a rollout holds SB3's
default 2048 transitions (its other hyperparameters are SB3's defaults); the copies let one
forward pass of the policy serve eight environments, which measured 1.7x faster than one
copy. SAC steps one copy. A seed trains until it has simulated ``max_env_steps`` steps — the
panel's budget (PPO: the first multiple of ``PPO_ENVS`` at or above it). Evaluation follows
the runner's protocol: at step 0 and whenever the simulated steps cross a multiple of
``eval_every_steps`` (and at the end), the stochastic policy
(``model.predict(obs, deterministic=False)`` on the batched task's observations) and the
deterministic one (``deterministic=True``) each play ``eval_episodes`` fresh fixed-length
episodes of the batched task, and the final policy plays ``final_eval_episodes``. SB3's
``seed=`` seeds training; the evaluation episodes draw from the seed's own numpy streams (the
runner's ``eval``/``final`` streams, ``eval_det``/``final_det`` for the deterministic policy)
and sample their actions under a forked torch generator, so evaluating never changes what
training does.

The run folder is the runner's (``OUT/<env>/sb3-ppo-gaussian/seed_<k>/`` with ``config.json``,
``progress.csv`` and ``summary.json``), plus the final SB3 model (``model.zip``), SB3's
hyperparameters (``sb3.json``) and, for a model trained on normalized observations (rl-zoo3's
``normalize``), its ``VecNormalize`` statistics (``vecnormalize.pkl``). ``iteration`` counts
policy updates: PPO's rollout-and-update rounds, SAC's gradient steps.

Resuming: a seed with a ``summary.json`` for this configuration and budget is reused. An
unfinished seed keeps ``checkpoint.zip`` (:mod:`htspg.runs.peer_checkpoint`: the model,
the replay buffer, the environments, the random states, the counters, the progress rows and
the evaluation streams), written at a rollout boundary every ``checkpoint_every`` iterations
(0: every :data:`~htspg.runs.folder.CHECKPOINT_SECONDS` of work) and at the first
boundary after a SIGTERM or SIGINT, which then stops the run; the same command continues the
seed from it to the numbers of an uninterrupted run. A finished seed deletes its checkpoint.
"""

from __future__ import annotations

import json
import pickle
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from htspg.atomic import atomic_write_bytes
from htspg.envs import make_task
from htspg.envs.base import BatchedTask
from htspg.errors import HtspgError
from htspg.runs.config import TrainConfig, fingerprint_diff
from htspg.runs.files import write_json, write_progress
from htspg.runs.folder import (
    CHECKPOINT_SECONDS,
    MODE_STREAMS,
    STREAMS,
    RunResult,
    TrainOptions,
    check_writable,
    eval_columns,
    final_summary,
    finished_summary,
    locked,
    progress_bar,
    progress_columns,
    run_dir,
    write_config,
    written_by,
)
from htspg.runs.learners import PEERS
from htspg.runs.peer_checkpoint import (
    PEER_CHECKPOINT_NAME,
    load_peer_checkpoint,
    model_bytes,
    read_peer_record,
    restore_random_state,
    rollout_callback,
    save_peer_checkpoint,
)
from htspg.runs.peer_evaluation import colour_of, evaluate_model, evaluate_modes
from htspg.runs.sb3_models import (
    PPO_ENVS,
    SB3_CLASSES,
    episode_length,
    make_env,
    make_model,
    model_class,
    pink_noise_dist,
    train_env_id,
)
from htspg.runs.stopping import RunStopped, requested
from htspg.threads import default_to_one_thread


def require_sb3() -> Any:
    """The ``stable_baselines3`` module, or an error saying how to install it."""
    try:
        import stable_baselines3
    except ImportError as exc:
        raise HtspgError(
            "the SB3 peers (sb3-ppo, sb3-sac, --with-peers) need Stable-Baselines3: "
            "install htspg[sb3] (pip install 'htspg[sb3]')"
        ) from exc
    return stable_baselines3


def require_sbx() -> Any:
    """The ``sbx`` module (XLA kept on one thread unless ``XLA_FLAGS`` says otherwise), or an
    error saying how to install it."""
    default_to_one_thread(("XLA_FLAGS",))
    try:
        import sbx
    except ImportError as exc:
        raise HtspgError(
            "the SBX peer (sbx-sac) needs SBX: install htspg[sbx] (pip install 'htspg[sbx]')"
        ) from exc
    return sbx


def require_library(algo: str) -> Any:
    """The module of the library that trains the peer ``algo`` (:func:`require_sb3`,
    :func:`require_sbx`)."""
    return require_sbx() if PEERS[algo].extra == "sbx" else require_sb3()


def require_libraries(algos: set[str]) -> None:
    """Check, before anything runs, that the libraries of the peers among ``algos`` are
    installed (an error saying how to install the first one missing)."""
    for algo in sorted(algos & set(PEERS)):
        require_library(algo)


@dataclass
class _Recorder:
    """SB3's callback: evaluates on schedule, writes progress, stops at the budget, and
    checkpoints at rollout boundaries (every ``checkpoint_every`` iterations, or
    :data:`CHECKPOINT_SECONDS` of work, and on a stop request)."""

    model: Any
    config: TrainConfig
    task: BatchedTask
    streams: dict[str, np.random.Generator]  # the seed's STREAMS
    folder: Path
    bar: Any
    started: float  # perf_counter() at which this seed's wall_s was 0
    rows: list[dict[str, Any]] = field(default_factory=list)
    episode_returns: list[float] = field(default_factory=list)
    trajectories: int = 0
    reported: int = 0
    restore: dict[str, Any] | None = None  # a resumed run's random states, for its 1st rollout
    saved_iteration: int = 0
    last_save: float = field(default_factory=time.perf_counter)

    @property
    def rngs(self) -> dict[str, np.random.Generator]:
        """Each evaluation mode's periodic stream."""
        return {mode: self.streams[names[0]] for mode, names in MODE_STREAMS.items()}

    def iteration(self) -> int:
        """Policy updates so far: PPO's rollout-and-update rounds, SAC's gradient steps."""
        updates = int(self.model._n_updates)
        return updates // self.model.n_epochs if self.config.algo == "sb3-ppo" else updates

    def record(self, steps: int) -> None:
        """Evaluate the current policy and append a progress row at ``steps`` steps."""
        ev = evaluate_modes(self.model, self.task, self.rngs, self.config.eval_episodes)
        row: dict[str, Any] = {
            "iteration": self.iteration(),
            "env_steps": steps,
            "trajectories": self.trajectories,
            "mean_return": float(np.mean(self.episode_returns)) if self.episode_returns else None,
            **eval_columns(self.task, ev, 0),
            "wall_s": time.perf_counter() - self.started,
        }
        self.rows.append(row)
        self.episode_returns = []
        write_progress(self.folder / "progress.csv", self.rows, progress_columns(self.task, "sb3"))
        self.bar.update(steps - self.reported)
        self.reported = steps
        self.bar.set_postfix(eval_success=f"{ev[''].success_rate[0]:.2f}", refresh=False)

    def on_step(self, local_vars: dict[str, Any]) -> bool:
        """Called by SB3 after every environment step; ``False`` ends training."""
        for info in local_vars["infos"]:
            if "episode" in info:  # SB3's Monitor wrapper reports each finished episode
                self.trajectories += 1
                self.episode_returns.append(float(info["episode"]["r"]))
        steps = int(self.model.num_timesteps)
        every = self.config.eval_every_steps or self.config.max_env_steps
        if steps >= self.config.max_env_steps or steps // every > self.reported // every:
            self.record(steps)
        return steps < self.config.max_env_steps

    def on_rollout_start(self) -> None:
        """At a rollout boundary: a resumed run's random states go back; a checkpoint is
        written when due; a requested stop raises :class:`RunStopped` once it is written."""
        if self.restore is not None:  # this boundary is the checkpoint's own
            restore_random_state(self.model, self.restore)
            self.restore = None
        elif requested() is not None or self._checkpoint_due():
            self.save()
        if requested() is not None:
            raise RunStopped(
                requested() or 15,
                f"at step {self.model.num_timesteps} (checkpointed in {self.folder})",
            )

    def _checkpoint_due(self) -> bool:
        every = self.config.checkpoint_every
        if every:
            return self.iteration() // every > self.saved_iteration // every
        return time.perf_counter() - self.last_save >= CHECKPOINT_SECONDS

    def save(self) -> None:
        """Write the seed's checkpoint (and the progress table it holds)."""
        record = {
            "fingerprint": json.loads(json.dumps(self.config.fingerprint())),
            "max_env_steps": self.config.max_env_steps,
            "env_steps": int(self.model.num_timesteps),
            "iteration": self.iteration(),
            "trajectories": self.trajectories,
            "episode_returns": self.episode_returns,
            "reported": self.reported,
            "wall_s": time.perf_counter() - self.started,
            "streams": {name: rng.bit_generator.state for name, rng in self.streams.items()},
            "rows": self.rows,
        }
        save_peer_checkpoint(self.folder / PEER_CHECKPOINT_NAME, self.model, record)
        write_progress(self.folder / "progress.csv", self.rows, progress_columns(self.task, "sb3"))
        self.saved_iteration, self.last_save = self.iteration(), time.perf_counter()


def train_peer(config: TrainConfig, out: Path, options: TrainOptions) -> RunResult:
    """Train every seed of a peer config (``sb3-ppo``, ``sb3-sac``, ``sbx-sac``) into its run
    folder.

    Seeds run one after another; a finished seed is reused, an unfinished one resumes from
    its checkpoint (``restart``: every seed starts over).
    """
    config.validate()
    if config.algo not in PEERS:
        raise HtspgError(f"train_peer trains {', '.join(PEERS)}, not {config.algo!r}")
    sb3 = require_library(config.algo)
    started = time.perf_counter()
    torch.set_num_threads(1)
    check_writable(out)
    task = make_task(config.env)
    folders = {
        seed: run_dir(out, task.name, config.algo, config.policy, seed, config.tag)
        for seed in config.seeds
    }
    summaries: dict[int, dict[str, Any]] = {}
    with locked(folders.values()):
        for seed, folder in folders.items():
            if options.restart:
                (folder / PEER_CHECKPOINT_NAME).unlink(missing_ok=True)
            done = None if options.restart else _finished_summary(config, folder)
            if done is not None:  # finished: no checkpoint (one a kill left before its removal)
                (folder / PEER_CHECKPOINT_NAME).unlink(missing_ok=True)
                summaries[seed] = done
        pending = [s for s in config.seeds if s not in summaries]
        desc = f"{task.name} {config.algo}-{config.policy}"
        total = config.max_env_steps * len(pending)
        bar = progress_bar(total, desc, "steps", options.progress, options.stream)
        try:
            for seed in pending:
                if requested() is not None:
                    raise RunStopped(requested() or 15, f"before seed {seed} of {desc} started")
                summaries[seed] = _train_seed(sb3, config, task, folders[seed], seed, bar)
        finally:
            bar.close()
    return RunResult(
        config, out, [summaries[s] for s in config.seeds], time.perf_counter() - started
    )


def _finished_summary(config: TrainConfig, folder: Path) -> dict[str, Any] | None:
    """The summary of a seed finished by this configuration at this budget, else None.

    A folder written by another configuration is an error, as for the runner.
    """
    if (folder / "config.json").exists() and not written_by(config, folder):
        raise HtspgError(
            f"run folder {folder} was written by a different configuration; run with "
            "--restart to start over, or use another --out"
        )
    return finished_summary(config, folder)


def _seed_streams(seed: int) -> dict[str, np.random.Generator]:
    """The seed's :data:`STREAMS`, fresh."""
    seqs = np.random.SeedSequence(seed).spawn(len(STREAMS))
    return {
        name: np.random.Generator(np.random.PCG64(s)) for name, s in zip(STREAMS, seqs, strict=True)
    }


def _start(
    sb3: Any, config: TrainConfig, task: BatchedTask, folder: Path, seed: int, bar: Any
) -> _Recorder:
    """A seed at step 0: its model, config files and the initial policy's evaluation row."""
    model, _ = make_model(sb3, config, task, seed)
    _write_config(folder, config, task, model, seed, sb3)
    recorder = _Recorder(model, config, task, _seed_streams(seed), folder, bar, time.perf_counter())
    recorder.record(0)
    return recorder


def _resume(
    sb3: Any, config: TrainConfig, task: BatchedTask, folder: Path, seed: int, bar: Any
) -> _Recorder:
    """A seed at its checkpoint: the model, buffer, environments, counters, progress rows and
    evaluation streams as they were; the random states wait for its first rollout."""
    path = folder / PEER_CHECKPOINT_NAME
    record = read_peer_record(path)
    _check_resumable(config, path, record)
    loaded = load_peer_checkpoint(path, model_class(sb3, config), make_env(config, task, seed))
    if getattr(config.learner(), "pink_noise", False):  # SB3 does not save it: fresh, inexact
        loaded.model.actor.action_dist = pink_noise_dist(train_env_id(task), loaded.model, seed)
    streams = _seed_streams(seed)
    for name, rng in streams.items():
        rng.bit_generator.state = record["streams"][name]
    recorder = _Recorder(
        loaded.model,
        config,
        task,
        streams,
        folder,
        bar,
        time.perf_counter() - record["wall_s"],
        rows=record["rows"],
        episode_returns=record["episode_returns"],
        trajectories=record["trajectories"],
        reported=record["reported"],
        restore=loaded.random_state,
        saved_iteration=record["iteration"],
    )
    bar.update(record["reported"])
    return recorder


def _check_resumable(config: TrainConfig, path: Path, record: dict[str, Any]) -> None:
    """A checkpoint resumes only the configuration and budget that wrote it."""
    new = json.loads(json.dumps(config.fingerprint()))
    if record["fingerprint"] != new:
        diff = fingerprint_diff(record["fingerprint"], new)
        raise HtspgError(
            f"checkpoint {path} was written by a different configuration (differs in: "
            f"{', '.join(diff)}); run with --restart to start over, or use another --out"
        )
    if record["max_env_steps"] != config.max_env_steps:
        raise HtspgError(
            f"checkpoint {path} was written for --max-env-steps {record['max_env_steps']}, not "
            f"{config.max_env_steps} (SB3's schedules depend on the budget); resume it with "
            "that budget, or run with --restart to start over"
        )


def _train_seed(
    sb3: Any, config: TrainConfig, task: BatchedTask, folder: Path, seed: int, bar: Any
) -> dict[str, Any]:
    """Train one seed, from its checkpoint if it has one; write its folder; return its
    summary."""
    (folder / "summary.json").unlink(missing_ok=True)
    resumes = (folder / PEER_CHECKPOINT_NAME).exists()
    recorder = (_resume if resumes else _start)(sb3, config, task, folder, seed, bar)
    model = recorder.model
    callback: Any = rollout_callback(recorder.on_step, recorder.on_rollout_start)
    if colour_of(model) is not None:  # each episode restarts its environment's sequence
        from stable_baselines3.common.callbacks import CallbackList

        from htspg.sb3 import ColoredNoiseCallback

        callback = CallbackList([ColoredNoiseCallback(), callback])
    try:
        remaining = config.max_env_steps - int(model.num_timesteps)
        model.learn(remaining, callback=callback, reset_num_timesteps=not resumes)
    finally:
        model.get_env().close()
    finals = {mode: recorder.streams[names[1]] for mode, names in MODE_STREAMS.items()}
    final = evaluate_modes(model, task, finals, config.final_eval_episodes)
    atomic_write_bytes(folder / "model.zip", model_bytes(model))
    normalizer = model.get_vec_normalize_env()
    if normalizer is not None:  # the observation statistics the model was trained under
        atomic_write_bytes(folder / "vecnormalize.pkl", pickle.dumps(normalizer))
    summary = final_summary(
        task,
        final,
        0,
        config.final_eval_episodes,
        seed=seed,
        iterations=recorder.iteration(),
        env_steps=int(model.num_timesteps),
        trajectories=recorder.trajectories,
        wall_s=time.perf_counter() - recorder.started,
    )
    write_json(folder / "summary.json", summary)
    (folder / PEER_CHECKPOINT_NAME).unlink(missing_ok=True)  # finished: nothing to resume
    return summary


def parameter_count(model: Any) -> int:
    """The number of trained parameters of a peer's policy: torch's (SB3) or the JAX arrays of
    its train states (SBX's actor, critics and entropy coefficient are not torch modules)."""
    torch_count = sum(p.numel() for p in model.policy.parameters())
    if torch_count:
        return int(torch_count)
    import jax

    states = [getattr(model.policy, n, None) for n in ("actor_state", "qf_state")]
    leaves = jax.tree_util.tree_leaves([s.params for s in states if s is not None])
    return int(sum(leaf.size for leaf in leaves))


def _write_config(
    folder: Path, config: TrainConfig, task: BatchedTask, model: Any, seed: int, library: Any
) -> None:
    """``config.json`` as the runner writes it, and SB3's own hyperparameters in ``sb3.json``."""
    write_config(folder, config, seed, task, parameter_count(model))
    hyper = {
        key: value if isinstance(value, int | float | str | bool) or value is None else repr(value)
        for key, value in sorted(vars(model).items())
        if key
        in (
            "learning_rate",
            "n_steps",
            "batch_size",
            "n_epochs",
            "gamma",
            "gae_lambda",
            "clip_range",
            "ent_coef",
            "vf_coef",
            "max_grad_norm",
            "buffer_size",
            "learning_starts",
            "tau",
            "train_freq",
            "gradient_steps",
            "target_update_interval",
            "use_sde",
            "sde_sample_freq",
        )
    }
    record: dict[str, Any] = {}
    if getattr(config.learner(), "zoo", False):
        from htspg.runs.zoo import zoo_entry

        source, entry = zoo_entry(config.algo, train_env_id(task))
        record["rl_zoo3"] = {"file": str(source), "entry": entry}
    record["normalized"] = model.get_vec_normalize_env() is not None
    dist = getattr(getattr(model.policy, "actor", model.policy), "action_dist", None)
    record["action_distribution"] = f"{type(dist).__module__}.{type(dist).__name__}"
    write_json(
        folder / "sb3.json",
        {
            "class": SB3_CLASSES[config.algo],
            "library": library.__name__,
            "policy": type(model.policy).__name__,
            "family": config.policy,
            "n_envs": int(model.n_envs),
            f"{library.__name__}_version": library.__version__,
            "hyperparameters": hyper,
            "policy_architecture": repr(model.policy),
            **record,
        },
    )


__all__ = [
    "PPO_ENVS",
    "SB3_CLASSES",
    "evaluate_model",
    "episode_length",
    "evaluate_modes",
    "make_env",
    "make_model",
    "model_class",
    "parameter_count",
    "require_libraries",
    "require_library",
    "require_sb3",
    "require_sbx",
    "train_env_id",
    "train_peer",
]
