"""The model and the vectorized training environment of a peer's config — Stable-Baselines3's
PPO and SAC, SBX's SAC (:mod:`htspg.runs.sb3_trainer` trains them into run folders)."""

from __future__ import annotations

from typing import Any

import numpy as np

from htspg.envs import ENV_IDS
from htspg.envs.base import BatchedTask
from htspg.errors import HtspgError
from htspg.runs.config import TrainConfig

#: the class behind each peer name, in its library (``stable_baselines3``, ``sbx``)
SB3_CLASSES = {"sb3-ppo": "PPO", "sb3-sac": "SAC", "sbx-sac": "SAC"}
#: the peers with one environment copy (SAC's)
ONE_COPY = ("sb3-sac", "sbx-sac")
#: environment copies PPO steps together (SB3's 2048-step rollout split over them)
PPO_ENVS = 8
#: SB3's default rollout length of PPO (``n_steps`` with one environment)
PPO_ROLLOUT = 2048


def make_model(sb3: Any, config: TrainConfig, task: BatchedTask, seed: int) -> tuple[Any, Any]:
    """The model of a peer config, built by its library's module ``sb3`` (SB3's or SBX's), and
    its (vectorized) training environment (:func:`make_env`).

    ``sb3-ppo``'s policy is SB3's ``MlpPolicy`` for ``gaussian`` and
    :class:`htspg.sb3.HeavyTailedPolicy` of the config's family (and shape parameter)
    otherwise, its rollout SB3's 2048 steps split over the copies. ``sb3-sac`` has SB3's SAC
    ``MlpPolicy`` for ``gaussian`` and :class:`htspg.sb3.HeavyTailedSACPolicy` (the family
    squashed by tanh, SB3's SAC networks) otherwise, its networks ``net_arch``. ``sbx-sac`` has
    SBX's SAC ``MlpPolicy`` for ``gaussian`` (with the exact squashing correction) and
    :class:`htspg.sbx.HeavyTailedSACPolicy` otherwise. With ``zoo``, the SB3 peers take
    rl-zoo3's tuned settings for the environment instead (:mod:`htspg.runs.zoo`).

    The exploration noise is white unless the learner asks otherwise: ``noise_color`` > 0
    takes the htspg policy of the family (the Gaussian too) with that colour, one sequence a
    block of the environment's episode length; ``use_sde`` is SB3's gSDE on its
    ``MlpPolicy``; ``pink_noise`` (SAC) puts pink-noise-rl's ``PinkNoiseDist`` into SB3's SAC
    as pink-noise-rl's README does, its generator seeded by the seed.
    """
    env_id = train_env_id(task)
    env = make_env(config, task, seed)
    cls = model_class(sb3, config)
    learner = config.learner()
    if getattr(learner, "zoo", False):
        from htspg.runs.zoo import zoo_settings

        zoo = zoo_settings(config.algo, train_env_id(task))
        return cls("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **zoo.kwargs), env
    policy, policy_kwargs = _policy(config, env_id)
    kwargs: dict[str, Any] = {"policy_kwargs": policy_kwargs} if policy_kwargs else {}
    if getattr(learner, "use_sde", False):
        kwargs["use_sde"] = True
    if config.algo in ONE_COPY:
        kwargs.setdefault("policy_kwargs", {})["net_arch"] = list(learner.net_arch)
        model = cls(policy, env, seed=seed, device="cpu", verbose=0, **kwargs)
        if getattr(learner, "pink_noise", False):
            model.actor.action_dist = pink_noise_dist(env_id, model, seed)
        return model, env
    kwargs["n_steps"] = PPO_ROLLOUT // PPO_ENVS
    return cls(policy, env, seed=seed, device="cpu", verbose=0, **kwargs), env


def _policy(config: TrainConfig, env_id: str) -> tuple[Any, dict[str, Any]]:
    """The policy of a peer config and the keywords of htspg's (none for the library's own
    ``MlpPolicy``): the library's for the white Gaussian (SBX's: with the exact squashing
    correction), htspg's policy of the family otherwise."""
    learner = config.learner()
    epsilon = getattr(learner, "squash_epsilon", 0.0)
    if config.policy == "gaussian" and learner.noise_color == 0 and epsilon == 0:
        return "MlpPolicy", {}
    if config.algo == "sbx-sac":
        from htspg.sbx import HeavyTailedSACPolicy as policy
    else:
        from htspg.sb3 import HeavyTailedPolicy, HeavyTailedSACPolicy

        policy = HeavyTailedSACPolicy if config.algo == "sb3-sac" else HeavyTailedPolicy
    kwargs: dict[str, Any] = {"family": config.policy, "family_kwargs": dict(config.family_params)}
    if epsilon > 0:
        kwargs["squash_epsilon"] = epsilon
    if learner.noise_color > 0:
        kwargs.update(noise_color=learner.noise_color, noise_seq_len=episode_length(env_id))
    return policy, kwargs


def model_class(sb3: Any, config: TrainConfig) -> Any:
    """The class of the library ``sb3`` that trains a peer config (``PPO``, ``SAC``)."""
    return getattr(sb3, SB3_CLASSES[config.algo])


def make_env(config: TrainConfig, task: BatchedTask, seed: int) -> Any:
    """The vectorized training environment of a peer config: :data:`PPO_ENVS` copies for
    ``sb3-ppo``, one for the SACs; with ``zoo``, rl-zoo3's number of copies and, if it
    normalizes, a ``VecNormalize`` around them. Each copy is the task's Gymnasium face, or the
    Gymnasium environment the task names as ``train_env_id`` (``mcc``: Gymnasium's own
    ``MountainCarContinuous-v0``)."""
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env

    env_id = train_env_id(task)
    if getattr(config.learner(), "zoo", False):
        from stable_baselines3.common.vec_env import VecNormalize

        from htspg.runs.zoo import zoo_settings

        zoo = zoo_settings(config.algo, env_id)
        env = make_vec_env(lambda: gym.make(env_id), n_envs=zoo.n_envs, seed=seed)
        return env if zoo.normalize is None else VecNormalize(env, **zoo.normalize)
    copies = 1 if config.algo in ONE_COPY else PPO_ENVS
    return make_vec_env(lambda: gym.make(env_id), n_envs=copies, seed=seed)


def episode_length(env_id: str) -> int:
    """The time limit of the Gymnasium environment ``env_id`` (the coloured noise's block
    length, as pink-noise-rl advises), or :data:`htspg.colored_noise.DEFAULT_SEQ_LEN`."""
    import gymnasium as gym

    from htspg.colored_noise import DEFAULT_SEQ_LEN

    return int(gym.spec(env_id).max_episode_steps or DEFAULT_SEQ_LEN)


def pink_noise_dist(env_id: str, model: Any, seed: int) -> Any:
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


__all__ = [
    "ONE_COPY",
    "PPO_ENVS",
    "PPO_ROLLOUT",
    "SB3_CLASSES",
    "episode_length",
    "make_env",
    "make_model",
    "model_class",
    "pink_noise_dist",
    "train_env_id",
]
