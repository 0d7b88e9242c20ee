"""rl-zoo3's tuned hyperparameters, read from rl-zoo3's own files (the optional extra
``htspg[zoo]``), for the SB3 peers' ``zoo`` option.

rl-zoo3 keeps them in ``rl_zoo3/hyperparams/<algo>.yml``, one entry per Gymnasium id. The
package is found, not imported: importing ``rl_zoo3`` patches Gymnasium's wrappers for the
whole process. An entry is turned into SB3 arguments as ``rl_zoo3.train`` turns it
(``rl_zoo3.exp_manager``): ``policy_kwargs`` and a string ``normalize`` are evaluated,
``normalize`` wraps the training environments in ``VecNormalize`` (with the entry's ``gamma``),
``n_envs`` copies are stepped, ``lin_<x>`` is a schedule falling linearly from x to 0. The
entry's ``n_timesteps`` is not used: the figure sets the step budget.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from htspg.errors import HtspgError

#: the rl-zoo3 file of each peer
ZOO_FILES = {"sb3-ppo": "ppo.yml", "sb3-sac": "sac.yml"}
#: entry keys this reader does not turn into SB3 arguments (rl-zoo3 wraps environments or adds
#: callbacks for them); an entry with one is refused
UNSUPPORTED = ("env_wrapper", "vec_env_wrapper", "frame_stack", "callback", "n_timesteps_eval")


@dataclass(frozen=True)
class ZooSettings:
    """What an rl-zoo3 entry asks of a peer: SB3 constructor arguments, environment copies,
    observation/reward normalization (``VecNormalize`` arguments; None: none)."""

    source: str
    """the file the entry was read from"""
    kwargs: dict[str, Any]
    n_envs: int = 1
    normalize: dict[str, Any] | None = None
    entry: dict[str, Any] = field(default_factory=dict)
    """the entry as written in the file"""


def zoo_file(algo: str) -> Path:
    """The rl-zoo3 hyperparameter file of a peer, or an error saying how to install it."""
    spec = importlib.util.find_spec("rl_zoo3")
    if spec is None or not spec.submodule_search_locations:
        raise HtspgError(
            "zoo=True reads rl-zoo3's hyperparameter files: install htspg[zoo] "
            "(pip install 'htspg[zoo]')"
        )
    if algo not in ZOO_FILES:
        raise HtspgError(f"rl-zoo3 hyperparameters are read for {', '.join(ZOO_FILES)}, not {algo}")
    return Path(spec.submodule_search_locations[0]) / "hyperparams" / ZOO_FILES[algo]


def zoo_entry(algo: str, env_id: str) -> tuple[Path, dict[str, Any]]:
    """The file and rl-zoo3's entry for ``env_id`` (a Gymnasium id) of a peer."""
    import yaml

    path = zoo_file(algo)
    entries = yaml.safe_load(path.read_text()) or {}
    if env_id not in entries:
        raise HtspgError(f"rl-zoo3 has no tuned {algo} hyperparameters for {env_id} in {path}")
    return path, dict(entries[env_id])


def _schedule(value: Any) -> Any:
    """rl-zoo3's ``lin_<x>``: a schedule from x (progress 1) to 0 (progress 0); else as is."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[len("lin_") :])
        return lambda progress: progress * start
    return value


def zoo_settings(algo: str, env_id: str) -> ZooSettings:
    """rl-zoo3's tuned settings of ``algo`` (``sb3-ppo``, ``sb3-sac``) for ``env_id``."""
    import torch

    path, entry = zoo_entry(algo, env_id)
    values = dict(entry)
    bad = sorted(set(values) & set(UNSUPPORTED))
    if bad:
        raise HtspgError(f"rl-zoo3's {env_id} entry in {path} uses {bad}, not supported here")
    if values.pop("policy", "MlpPolicy") != "MlpPolicy":
        raise HtspgError(f"rl-zoo3's {env_id} entry in {path} names a policy other than MlpPolicy")
    values.pop("n_timesteps", None)
    n_envs = int(values.pop("n_envs", 1))
    normalize = values.pop("normalize", False)
    if isinstance(normalize, str):
        normalize = eval(normalize, {"__builtins__": {}}, {"dict": dict})  # noqa: S307
    norm = None
    if normalize:
        norm = dict(normalize) if isinstance(normalize, dict) else {}
        if "gamma" in values:
            norm["gamma"] = values["gamma"]
    if isinstance(values.get("policy_kwargs"), str):
        scope = {"dict": dict, "nn": torch.nn}
        values["policy_kwargs"] = eval(values["policy_kwargs"], {"__builtins__": {}}, scope)  # noqa: S307
    kwargs = {key: _schedule(value) for key, value in values.items()}
    return ZooSettings(str(path), kwargs, n_envs, norm, entry)


__all__ = ["ZOO_FILES", "ZooSettings", "zoo_entry", "zoo_file", "zoo_settings"]
