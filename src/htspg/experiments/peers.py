"""Stable-Baselines3 peers: PPO and SAC trained into htspg's run folders.

The trainer of the Stable-Baselines3 peers (:data:`htspg.experiments.learners.PEERS`; their
default hyperparameters, CPU, one torch thread). ``htspg reproduce sparse-1d --with-peers``
adds SB3 PPO and SAC to the panels of the sparse 1-D tasks, so a reader sees HT-SPG next to
what they would otherwise pick, and ``htspg reproduce peers-heavy-tailed`` gives PPO
heavy-tailed policies. A peer is an ordinary
:class:`~htspg.experiments.config.TrainConfig` with ``algo`` ``sb3-ppo`` or ``sb3-sac``:
``sb3-ppo`` with policy ``gaussian`` is SB3's own ``MlpPolicy`` (diagonal Gaussian), with any
other family :class:`htspg.sb3.HeavyTailedPolicy` (same networks, same initial scale
``log_std_init = 0``); ``sb3-sac`` with ``gaussian`` is SB3's own SAC ``MlpPolicy``
(tanh-squashed Gaussian), with any other family :class:`htspg.sb3.HeavyTailedSACPolicy` (the
family squashed by tanh, SB3's SAC networks and log-scale head).
:func:`htspg.experiments.training.train` hands such configs to :func:`train_peer`, so every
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
policy updates: PPO's rollout-and-update rounds, SAC's gradient steps. Resuming: a seed with a
``summary.json`` for this configuration and budget is reused; an unfinished seed restarts from
step 0 (SB3 peers restart, they do not resume from a checkpoint).
"""

from __future__ import annotations

import copy
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from htspg.envs import ENV_IDS, make_task
from htspg.envs.base import BatchedTask
from htspg.errors import HtspgError
from htspg.experiments.config import TrainConfig
from htspg.experiments.evaluation import Evaluation
from htspg.experiments.learners import PEERS
from htspg.experiments.runfolder import (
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
from htspg.experiments.stopping import RunStopped, requested
from htspg.experiments.store import write_json, write_progress

#: the SB3 class behind each peer name
SB3_CLASSES = {"sb3-ppo": "PPO", "sb3-sac": "SAC"}
#: environment copies PPO steps together (SB3's 2048-step rollout split over them)
PPO_ENVS = 8
#: SB3's default rollout length of PPO (``n_steps`` with one environment)
PPO_ROLLOUT = 2048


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


def evaluate_model(
    model: Any,
    task: BatchedTask,
    rng: np.random.Generator,
    episodes: int,
    deterministic: bool = False,
) -> Evaluation:
    """Play ``episodes`` fixed-length episodes of ``task`` with the SB3 model's stochastic
    policy, or with ``deterministic`` its ``predict(obs, deterministic=True)`` action.

    Initial states come from ``rng``; the actions are sampled under a torch generator seeded
    from ``rng`` and restored afterwards. A model trained on normalized observations
    (``VecNormalize``, as rl-zoo3's ``normalize: true``) sees them normalized by its training
    statistics. Results are shaped ``[1]`` (one seed), as
    :func:`~htspg.experiments.evaluation.evaluate` gives them.

    A stochastic policy with coloured noise (``noise_color`` > 0) gives each episode its own
    sequence, from a process of ``episodes`` sequences seeded like the torch generator
    (finished episodes' rows are padded, so that a row stays one episode), and training's
    process continues afterwards as if untouched. pink-noise-rl's ``PinkNoiseDist``, as
    shipped, gives every episode the same value of its one sequence; afterwards its process
    is put back where training left it.
    """
    normalizer = model.get_vec_normalize_env()
    state = task.initial_state(rng, episodes)
    active = np.arange(episodes)
    total_return = np.zeros(episodes)
    length = np.zeros(episodes)
    totals = {name: np.zeros(episodes) for name in task.event_reduce}
    colour = None if deterministic else _colour(model)
    with torch.random.fork_rng(devices=[]), _pink_kept(model), ExitStack() as stack:
        seed = int(rng.integers(2**62))
        torch.manual_seed(seed)
        if colour is not None:
            stack.enter_context(colour.fresh(episodes, seed))
        for _ in range(task.max_episode_steps):
            obs = task.observe(state).astype(np.float32)
            if normalizer is not None:
                obs = normalizer.normalize_obs(obs)
            if colour is not None:  # a row per episode, finished ones padded
                rows = np.zeros((episodes, *obs.shape[1:]), np.float32)
                rows[active] = obs
                action = model.predict(rows, deterministic=deterministic)[0][active]
            else:
                action, _ = model.predict(obs, deterministic=deterministic)
            tr = task.step(state, np.asarray(action, np.float64).reshape(len(active), -1))
            total_return[active] += tr.reward
            length[active] += 1
            for name, values in tr.events.items():
                totals[name][active] += values
            keep = ~tr.terminated
            active, state = active[keep], tr.next_state[keep]
            if not active.size:
                break
    events = {}
    for name, reduce in task.event_reduce.items():
        if reduce == "any":
            per_episode = (totals[name] > 0).astype(np.float64)
        elif reduce == "mean":
            per_episode = totals[name] / length
        else:
            per_episode = totals[name]
        events[name] = np.array([per_episode.mean()])
    return Evaluation(
        success_rate=events[task.success_event],
        mean_return=np.array([total_return.mean()]),
        events=events,
        episode_length=np.array([length.mean()]),
    )


def _colour(model: Any) -> Any:
    """The policy's coloured exploration (:class:`htspg.sb3.ColoredExploration`), if any."""
    policy = model.policy
    return getattr(getattr(policy, "actor", policy), "colour", None)


def _pink_process_owner(model: Any) -> Any:
    """The action distribution holding pink-noise-rl's process (its ``gen``), if any."""
    dist = getattr(getattr(model.policy, "actor", None), "action_dist", None)
    return dist if type(dist).__module__.startswith("pink.") else None


@contextmanager
def _pink_kept(model: Any) -> Iterator[None]:
    """Restore pink-noise-rl's process (its distribution's ``gen``) on leaving: evaluating the
    model does not move the noise its training draws."""
    owner = _pink_process_owner(model)
    saved = None if owner is None else copy.deepcopy(owner.gen)
    try:
        yield
    finally:
        if owner is not None:
            owner.gen = saved


def evaluate_modes(
    model: Any, task: BatchedTask, rngs: dict[str, np.random.Generator], episodes: int
) -> dict[str, Evaluation]:
    """:func:`evaluate_model` in both modes (stochastic ``""``, deterministic ``"det_"``),
    each on its own stream."""
    return {
        mode: evaluate_model(model, task, rngs[mode], episodes, deterministic=mode == "det_")
        for mode in MODE_STREAMS
    }


@dataclass
class _Recorder:
    """SB3's per-step callback: evaluates on schedule, writes progress, stops at the budget."""

    model: Any
    config: TrainConfig
    task: BatchedTask
    rngs: dict[str, np.random.Generator]  # per evaluation mode (MODES): its periodic stream
    folder: Path
    bar: Any
    started: float
    rows: list[dict[str, Any]] = field(default_factory=list)
    episode_returns: list[float] = field(default_factory=list)
    trajectories: int = 0
    reported: int = 0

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

    def __call__(self, local_vars: dict[str, Any], global_vars: dict[str, Any]) -> bool:
        """Called by SB3 after every environment step; ``False`` ends training."""
        for info in local_vars["infos"]:
            if "episode" in info:  # SB3's Monitor wrapper reports each finished episode
                self.trajectories += 1
                self.episode_returns.append(float(info["episode"]["r"]))
        if requested() is not None:  # SB3's runs are not checkpointed: the seed restarts
            raise RunStopped(
                requested() or 15, f"in {self.folder} (an SB3 peer's seed restarts from step 0)"
            )
        steps = int(self.model.num_timesteps)
        every = self.config.eval_every_steps or self.config.max_env_steps
        if steps >= self.config.max_env_steps or steps // every > self.reported // every:
            self.record(steps)
        return steps < self.config.max_env_steps


def train_peer(config: TrainConfig, out: Path, options: TrainOptions) -> RunResult:
    """Train every seed of an ``sb3-ppo`` / ``sb3-sac`` config into its run folder.

    Seeds run one after another; a finished seed is reused, an unfinished one restarts.
    """
    config.validate()
    if config.algo not in PEERS:
        raise HtspgError(f"train_peer trains {', '.join(PEERS)}, not {config.algo!r}")
    sb3 = require_sb3()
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
            done = None if options.restart else _finished_summary(config, folder)
            if done is not None:
                summaries[seed] = done
        pending = [s for s in config.seeds if s not in summaries]
        desc = f"{task.name} {config.algo}-{config.policy}"
        total = config.max_env_steps * len(pending)
        bar = progress_bar(total, desc, "steps", options.progress, options.stream)
        try:
            for seed in pending:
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


def make_model(sb3: Any, config: TrainConfig, task: BatchedTask, seed: int) -> tuple[Any, Any]:
    """The SB3 model of a peer config and its (vectorized) training environment.

    ``sb3-ppo`` steps :data:`PPO_ENVS` copies with SB3's 2048-step rollout split over them;
    its policy is SB3's ``MlpPolicy`` for ``gaussian`` and :class:`htspg.sb3.HeavyTailedPolicy`
    of the config's family (and shape parameter) otherwise. ``sb3-sac`` steps one copy, with
    SB3's SAC ``MlpPolicy`` for ``gaussian`` and :class:`htspg.sb3.HeavyTailedSACPolicy` (the
    family squashed by tanh, SB3's SAC networks) otherwise, its networks ``net_arch``. With
    ``zoo``, both take rl-zoo3's tuned settings for the environment instead
    (:mod:`htspg.experiments.zoo`). The environment is the task's Gymnasium face, or the
    Gymnasium environment the task names as ``train_env_id`` (``mcc``: Gymnasium's own
    ``MountainCarContinuous-v0``).

    The exploration noise is white unless the learner asks otherwise: ``noise_color`` > 0
    takes the htspg policy of the family (the Gaussian too) with that colour, one sequence a
    block of the environment's episode length; ``use_sde`` is SB3's gSDE on its
    ``MlpPolicy``; ``pink_noise`` (SAC) puts pink-noise-rl's ``PinkNoiseDist`` into SB3's SAC
    as pink-noise-rl's README does, its generator seeded by the seed.
    """
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env

    env_id = train_env_id(task)
    learner = config.learner()
    if learner.zoo:
        return _zoo_model(sb3, config, env_id, seed)
    policy: Any = "MlpPolicy"
    kwargs: dict[str, Any] = {}
    if config.policy != "gaussian" or learner.noise_color > 0:
        from htspg.sb3 import HeavyTailedPolicy, HeavyTailedSACPolicy

        policy = HeavyTailedSACPolicy if config.algo == "sb3-sac" else HeavyTailedPolicy
        kwargs["policy_kwargs"] = {
            "family": config.policy,
            "family_kwargs": dict(config.family_params),
        }
        if learner.noise_color > 0:
            kwargs["policy_kwargs"].update(
                noise_color=learner.noise_color, noise_seq_len=episode_length(env_id)
            )
    if learner.use_sde:
        kwargs["use_sde"] = True
    if config.algo == "sb3-sac":
        kwargs.setdefault("policy_kwargs", {})["net_arch"] = list(learner.net_arch)
        env = make_vec_env(lambda: gym.make(env_id), n_envs=1, seed=seed)
        model = sb3.SAC(policy, env, seed=seed, device="cpu", verbose=0, **kwargs)
        if learner.pink_noise:
            model.actor.action_dist = _pink_noise_dist(env_id, model, seed)
        return model, env
    env = make_vec_env(lambda: gym.make(env_id), n_envs=PPO_ENVS, seed=seed)
    model = sb3.PPO(
        policy, env, n_steps=PPO_ROLLOUT // PPO_ENVS, seed=seed, device="cpu", verbose=0, **kwargs
    )
    return model, env


def episode_length(env_id: str) -> int:
    """The time limit of the Gymnasium environment ``env_id`` (the coloured noise's block
    length, as pink-noise-rl advises), or :data:`htspg.colored_noise.DEFAULT_SEQ_LEN`."""
    import gymnasium as gym

    from htspg.colored_noise import DEFAULT_SEQ_LEN

    return int(gym.spec(env_id).max_episode_steps or DEFAULT_SEQ_LEN)


def _pink_noise_dist(env_id: str, model: Any, seed: int) -> Any:
    """pink-noise-rl's ``PinkNoiseDist(seq_len, action_dim)`` as its README builds it for
    SB3's SAC (the episode length, the action dimensions), with its ``rng`` argument seeded."""
    try:
        from pink import PinkNoiseDist
    except ImportError as exc:
        raise HtspgError(
            "pink_noise needs pink-noise-rl: install htspg[pink] (pip install 'htspg[pink]')"
        ) from exc
    action_dim = int(model.action_space.shape[-1])
    rng = np.random.default_rng(seed)
    return PinkNoiseDist(episode_length(env_id), action_dim, rng=rng)


def train_env_id(task: BatchedTask) -> str:
    """The Gymnasium id a peer trains on: the task's ``train_env_id`` if it names one (a
    Gymnasium environment it batches), else its own face's."""
    return str(getattr(task, "train_env_id", "") or ENV_IDS[task.name])


def _zoo_model(sb3: Any, config: TrainConfig, env_id: str, seed: int) -> tuple[Any, Any]:
    """A peer with rl-zoo3's tuned settings for ``env_id``: its SB3 arguments, its number of
    environment copies and, if it normalizes, a ``VecNormalize`` around them."""
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from htspg.experiments.zoo import zoo_settings

    zoo = zoo_settings(config.algo, env_id)
    env = make_vec_env(lambda: gym.make(env_id), n_envs=zoo.n_envs, seed=seed)
    if zoo.normalize is not None:
        env = VecNormalize(env, **zoo.normalize)
    cls = sb3.SAC if config.algo == "sb3-sac" else sb3.PPO
    return cls("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **zoo.kwargs), env


def _train_seed(
    sb3: Any, config: TrainConfig, task: BatchedTask, folder: Path, seed: int, bar: Any
) -> dict[str, Any]:
    """Train one seed from scratch; write its folder; return its summary."""
    started = time.perf_counter()
    (folder / "summary.json").unlink(missing_ok=True)
    streams = dict(zip(STREAMS, np.random.SeedSequence(seed).spawn(len(STREAMS)), strict=True))
    model, env = make_model(sb3, config, task, seed)
    _write_config(folder, config, task, model, seed, sb3.__version__)
    generators = {name: np.random.Generator(np.random.PCG64(s)) for name, s in streams.items()}
    periodic = {mode: generators[names[0]] for mode, names in MODE_STREAMS.items()}
    recorder = _Recorder(model, config, task, periodic, folder, bar, started)
    recorder.record(0)
    callback: Any = recorder
    if _colour(model) is not None:  # each episode restarts its environment's sequence
        from stable_baselines3.common.callbacks import CallbackList, ConvertCallback

        from htspg.sb3 import ColoredNoiseCallback

        callback = CallbackList([ColoredNoiseCallback(), ConvertCallback(recorder)])
    model.learn(total_timesteps=config.max_env_steps, callback=callback, progress_bar=False)
    env.close()
    finals = {mode: generators[names[1]] for mode, names in MODE_STREAMS.items()}
    final = evaluate_modes(model, task, finals, config.final_eval_episodes)
    model.save(folder / "model.zip")
    normalizer = model.get_vec_normalize_env()
    if normalizer is not None:  # the observation statistics the model was trained under
        normalizer.save(str(folder / "vecnormalize.pkl"))
    summary = final_summary(
        task,
        final,
        0,
        config.final_eval_episodes,
        seed=seed,
        iterations=recorder.iteration(),
        env_steps=int(model.num_timesteps),
        trajectories=recorder.trajectories,
        wall_s=time.perf_counter() - started,
    )
    write_json(folder / "summary.json", summary)
    return summary


def _write_config(
    folder: Path, config: TrainConfig, task: BatchedTask, model: Any, seed: int, version: str
) -> None:
    """``config.json`` as the runner writes it, and SB3's own hyperparameters in ``sb3.json``."""
    num_params = sum(p.numel() for p in model.policy.parameters())
    write_config(folder, config, seed, task, int(num_params))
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
    if config.learner().zoo:
        from htspg.experiments.zoo import zoo_entry

        source, entry = zoo_entry(config.algo, train_env_id(task))
        record["rl_zoo3"] = {"file": str(source), "entry": entry}
    record["normalized"] = model.get_vec_normalize_env() is not None
    dist = getattr(getattr(model.policy, "actor", model.policy), "action_dist", None)
    record["action_distribution"] = f"{type(dist).__module__}.{type(dist).__name__}"
    write_json(
        folder / "sb3.json",
        {
            "class": SB3_CLASSES[config.algo],
            "policy": type(model.policy).__name__,
            "family": config.policy,
            "n_envs": int(model.n_envs),
            "stable_baselines3_version": version,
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
    "make_model",
    "require_sb3",
    "train_env_id",
    "train_peer",
]
