"""Demonstrations for Sparse Hopper (docs/design.md §5): a sub-optimal dense-reward
demonstrator's episodes.

As in LOGO: a policy trained on the dense Hopper reward to a modest return (LOGO's averaged
about 1369), five of its deterministic episodes recorded. The demonstrator is
Stable-Baselines3's PPO with its default hyperparameters on ``Hopper-v5``, stopped once the
mean return of its last ``window`` training episodes reaches ``target_return`` (or at
``max_steps``). Its episodes are recorded on ``htspg/SparseHopper-v0`` (the same dynamics), so
each step keeps the sparse reward, the dense reward and the torso's x.

The file is a small ``.npz`` (observations, actions, rewards, episode lengths) with its
provenance — the command that made it, the seed, the returns, the package versions — inside
and beside it as ``.json``. ``htspg demonstrations make`` writes it, ``htspg demonstrations
show`` reads it.
"""

from __future__ import annotations

import io
import json
import sys
import time
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from htspg.atomic import atomic_write_bytes, atomic_write_text
from htspg.errors import HtspgError

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: the demonstrations shipped with the package
DEFAULT_PATH = Path(__file__).parent / "data" / "hopper_demos.npz"
ARRAYS = ("obs", "action", "reward", "dense_reward", "x_position", "episode_length")


@dataclass(frozen=True)
class Demonstrations:
    """Recorded episodes, their steps laid out episode after episode.

    Attributes:
        obs: the observation before each action, ``[N, 11]``.
        action: the action sent to the environment (the deterministic action, in [-1, 1]).
        reward: the sparse reward of each step.
        dense_reward: the dense Hopper-v5 reward of each step.
        x_position: the torso's x after each step.
        episode_length: steps of each episode.
        provenance: how the file was made (command, seed, returns, versions).
    """

    obs: Array
    action: Array
    reward: Array
    dense_reward: Array
    x_position: Array
    episode_length: IntArray
    provenance: dict[str, Any] = field(default_factory=dict)

    @property
    def episodes(self) -> int:
        """The number of episodes."""
        return len(self.episode_length)

    def _per_episode(self, values: Array) -> Array:
        ends = np.cumsum(self.episode_length)
        return np.add.reduceat(values, ends - self.episode_length) if len(values) else values

    @property
    def dense_return(self) -> Array:
        """Each episode's dense (Hopper-v5) return."""
        return self._per_episode(self.dense_reward)

    @property
    def sparse_return(self) -> Array:
        """Each episode's sparse return (steps more than 2.0 past the start)."""
        return self._per_episode(self.reward)

    def summary(self) -> dict[str, Any]:
        """Episodes, lengths and returns, as JSON-ready numbers."""
        return {
            "episodes": self.episodes,
            "steps": int(self.episode_length.sum()),
            "episode_length": self.episode_length.tolist(),
            "dense_return": [round(float(r), 1) for r in self.dense_return],
            "sparse_return": [float(r) for r in self.sparse_return],
            "mean_dense_return": float(self.dense_return.mean()),
            "mean_sparse_return": float(self.sparse_return.mean()),
            "final_x": [
                round(float(x), 3) for x in self.x_position[np.cumsum(self.episode_length) - 1]
            ],
        }

    def save(self, path: Path | str) -> tuple[Path, Path]:
        """Write ``path`` (.npz, provenance inside) and the provenance beside it (.json),
        atomically: a full disk is one clear error and leaves the old files whole."""
        path = Path(path)
        arrays = {name: getattr(self, name) for name in ARRAYS}
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays, provenance=np.array(json.dumps(self.provenance)))
        atomic_write_bytes(path, buf.getvalue())
        side = path.with_suffix(".json")
        atomic_write_text(side, json.dumps(self.provenance, indent=2) + "\n")
        return path, side

    @classmethod
    def load(cls, path: Path | str = DEFAULT_PATH) -> Demonstrations:
        """Read a file written by :meth:`save`."""
        path = Path(path)
        if not path.exists():
            raise HtspgError(
                f"no demonstrations at {path}; make them with `htspg demonstrations make`"
            )
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {name: data[name] for name in ARRAYS}
                provenance = json.loads(str(data["provenance"]))
        except (KeyError, ValueError, OSError) as exc:
            raise HtspgError(f"{path} is not a demonstrations file ({exc})") from exc
        arrays["episode_length"] = arrays["episode_length"].astype(np.int64)
        return cls(**arrays, provenance=provenance)


def train_demonstrator(
    seed: int = 0,
    max_steps: int = 400_000,
    target_return: float = 1300.0,
    window: int = 20,
    log: Any = None,
) -> tuple[Any, dict[str, Any]]:
    """SB3 PPO (default hyperparameters, CPU) on dense ``Hopper-v5`` until the mean return of
    its last ``window`` training episodes reaches ``target_return``, or ``max_steps``."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)
    log = log or sys.stderr

    class StopAtTarget(BaseCallback):
        """Stop once the rolling training return has reached the target (checked at the end
        of each rollout, so the rollout that reached it is still trained on)."""

        def __init__(self) -> None:
            super().__init__()
            self.rolling = float("nan")
            self.reached = False

        def _on_step(self) -> bool:
            return not self.reached

        def _on_rollout_end(self) -> None:
            episodes = [e["r"] for e in self.model.ep_info_buffer][-window:]
            if len(episodes) >= window:
                self.rolling = float(np.mean(episodes))
                self.reached = self.rolling >= target_return
            print(
                f"demonstrator: {self.num_timesteps} steps, rolling return {self.rolling:.0f}",
                file=log,
                flush=True,
            )

    env = gym.make("Hopper-v5")
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0)
    callback = StopAtTarget()
    started = time.perf_counter()
    model.learn(total_timesteps=max_steps, callback=callback, progress_bar=False)
    info = {
        "algorithm": "stable-baselines3 PPO, default hyperparameters, MlpPolicy, CPU",
        "train_env": "Hopper-v5 (dense reward)",
        "seed": seed,
        "max_steps": max_steps,
        "target_return": target_return,
        "window": window,
        "train_steps": int(callback.num_timesteps),
        "rolling_return": callback.rolling,
        "train_wall_s": round(time.perf_counter() - started, 1),
    }
    return model, info


def record(model: Any, episodes: int = 5, seed: int = 0) -> Demonstrations:
    """Deterministic episodes of ``model`` on ``htspg/SparseHopper-v0``, reset seeds
    ``seed, seed + 1, …``."""
    import gymnasium as gym

    import htspg  # noqa: F401  (registers the environment)

    env = gym.make("htspg/SparseHopper-v0")
    columns: dict[str, list] = {name: [] for name in ARRAYS[:-1]}
    lengths = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        done, steps = False, 0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            next_obs, reward, terminated, truncated, info = env.step(action)
            for name, value in (
                ("obs", obs),
                ("action", action),
                ("reward", reward),
                ("dense_reward", info["dense_reward"]),
                ("x_position", info["x_position"]),
            ):
                columns[name].append(value)
            obs, steps, done = next_obs, steps + 1, terminated or truncated
        lengths.append(steps)
    arrays = {name: np.asarray(values, dtype=np.float64) for name, values in columns.items()}
    return Demonstrations(**arrays, episode_length=np.asarray(lengths, dtype=np.int64))


def versions() -> dict[str, str]:
    """Versions of the packages that determine the demonstrations."""
    out = {}
    for name in ("htspg", "gymnasium", "mujoco", "stable-baselines3", "torch", "numpy"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def make_demonstrations(
    out: Path | str = DEFAULT_PATH,
    *,
    seed: int = 0,
    max_steps: int = 400_000,
    target_return: float = 1300.0,
    window: int = 20,
    episodes: int = 5,
    command: str = "",
    log: Any = None,
) -> Demonstrations:
    """Train the demonstrator, record ``episodes`` episodes, write them with provenance."""
    model, info = train_demonstrator(seed, max_steps, target_return, window, log)
    demos = record(model, episodes, seed=10_000 + seed)
    provenance = {
        "command": command
        or f"htspg demonstrations make --seed {seed} --max-steps {max_steps} "
        f"--target-return {target_return:g} --window {window} --episodes {episodes}",
        "demonstrator": info,
        "record_env": "htspg/SparseHopper-v0 (Hopper-v5 dynamics), deterministic actions",
        "record_reset_seeds": [10_000 + seed + k for k in range(episodes)],
        **demos.summary(),
        "versions": versions(),
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    demos = Demonstrations(**{n: getattr(demos, n) for n in ARRAYS}, provenance=provenance)
    demos.save(out)
    return demos


def describe(demos: Demonstrations, path: str | Path = "") -> str:
    """A human-readable account of a demonstrations file."""
    s = demos.summary()
    p = demos.provenance
    lines = [
        f"{path}: {s['episodes']} episodes, {s['steps']} steps",
        f"  mean dense return {s['mean_dense_return']:.1f}, "
        f"mean sparse return {s['mean_sparse_return']:.1f}",
    ]
    for k in range(s["episodes"]):
        lines.append(
            f"  episode {k}: {s['episode_length'][k]} steps, dense return "
            f"{s['dense_return'][k]:.1f}, sparse return {s['sparse_return'][k]:.0f}, "
            f"final x {s['final_x'][k]:.2f}"
        )
    if p:
        lines.append(f"  made by: {p.get('command', '?')} ({p.get('created_utc', '?')})")
        demo = p.get("demonstrator", {})
        if demo:
            lines.append(
                f"  demonstrator: {demo.get('algorithm')}, {demo.get('train_steps')} steps, "
                f"rolling training return {demo.get('rolling_return', float('nan')):.0f}"
            )
        lines.append(
            "  versions: " + ", ".join(f"{k} {v}" for k, v in p.get("versions", {}).items())
        )
    return "\n".join(lines)
