"""Behaviour-cloning fits shared by the runs of one output folder.

A warm start's fit is a deterministic function of θ0, the policy, the demonstrations and the
fit's settings, and it draws from no random stream (:mod:`htspg.imitation`). Runs that differ
only in what happens after the warm start — on ``hopper``, a family's Algorithm 1 and its
labelled variants on one seed; in its step-size tuning, the candidates at one scale — would each
repeat the same 10–40 s of Adam (docs/design.md §7). The first run that needs a fit stores it
in ``OUT/<env>/.bc-fits/<key>.npz`` and the others load it, so every number is the one a fresh
fit gives. Two processes that need the same fit at once both fit it and write the same file
atomically. A damaged file is fitted again and replaced.

``htspg reproduce`` shares one cache between the figures of its ``--out``
(:func:`share_fits`): ``hopper`` loads the fits ``hopper-snapshots`` made of the same θ0,
family and scale.
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from htspg.demos import Demonstrations
from htspg.errors import HtspgError
from htspg.imitation import CloneFit, FitQuality
from htspg.runs.config import TrainConfig
from htspg.runs.files import load_checkpoint, save_checkpoint

#: raised whenever :func:`htspg.imitation.clone`'s arithmetic changes, so that fits stored
#: by an earlier version are not taken for the new one's
FIT_REVISION = 1
CACHE_FOLDER = ".bc-fits"
#: the configuration fields the policy and its fit depend on (θ0 and the data come as arrays)
FIT_FIELDS = (
    "env",
    "policy",
    "family_params",
    "sigma",
    "learn_sigma",
    "location",
    "hidden",
    "obs_norm",
    "bc_steps",
    "bc_holdout",
    "bc_patience",
)


def fit_key(config: TrainConfig, theta0: np.ndarray, demos: Demonstrations) -> str:
    """The hex digest naming the fit of ``theta0`` on ``demos`` under ``config``'s policy and
    behaviour-cloning settings (and this fit revision and torch version)."""
    header = {"revision": FIT_REVISION, "torch": torch.__version__, **fit_settings(config)}
    digest = hashlib.sha256(json.dumps(header, sort_keys=True, default=list).encode())
    for array in (theta0, demos.obs, demos.action, demos.episode_length):
        contiguous = np.ascontiguousarray(array)
        digest.update(f"{contiguous.dtype}{contiguous.shape}".encode())
        digest.update(contiguous.tobytes())
    return digest.hexdigest()


def fit_settings(config: TrainConfig) -> dict[str, Any]:
    """The configuration's values of :data:`FIT_FIELDS`: what the policy and its fit depend
    on besides θ0 and the demonstrations."""
    return {name: getattr(config, name) for name in FIT_FIELDS}


def cache_folder(seed_folder: Path) -> Path:
    """The fit cache of the output folder a seed's run folder ``OUT/<env>/<config>/seed_k``
    belongs to: ``OUT/<env>/.bc-fits``."""
    return Path(seed_folder).parent.parent / CACHE_FOLDER


def share_fits(runs: Path, shared: Path, envs: Iterable[str]) -> None:
    """Make each ``runs/<env>/.bc-fits`` (a figure's caches) a link to ``shared/<env>``, so
    that the figures under one output folder load each other's fits. Fits already in a
    figure's own cache are moved into the shared one first (the keys name their contents,
    so two files of one key hold the same fit)."""
    for env in envs:
        link, target = Path(runs) / env / CACHE_FOLDER, Path(shared) / env
        try:
            target.mkdir(parents=True, exist_ok=True)
            if link.is_symlink() and link.resolve() == target.resolve():
                continue
            if link.is_dir() and not link.is_symlink():
                for path in link.glob("*.npz"):
                    if (target / path.name).exists():
                        path.unlink()
                    else:
                        path.replace(target / path.name)
                for path in link.glob(".*.tmp"):
                    path.unlink()  # left by an interrupted write (htspg.atomic)
                link.rmdir()
            elif link.is_symlink():
                link.unlink()  # a link to another output folder's cache
            link.parent.mkdir(parents=True, exist_ok=True)
            link.symlink_to(target.resolve(), target_is_directory=True)
        except OSError as exc:
            raise HtspgError(
                f"cannot share the behaviour-cloning fits of {link} in {target} "
                f"({exc.strerror or exc}); choose another --out"
            ) from exc


def cached_fit(folder: Path, key: str, fit: Callable[[], CloneFit]) -> CloneFit:
    """The fit stored under ``key`` in ``folder``; if there is none (or it is damaged), the
    one ``fit()`` makes, stored there first."""
    path = folder / f"{key}.npz"
    if path.exists():
        try:
            return _load(path, key)
        except HtspgError:
            print(
                f"htspg: note: the stored fit {path} cannot be read; fitting again", file=sys.stderr
            )
    result = fit()
    _save(path, key, result)
    return result


def _save(path: Path, key: str, result: CloneFit) -> None:
    save_checkpoint(path, {"theta": result.theta}, result.record(key=key))


def _load(path: Path, key: str) -> CloneFit:
    arrays, meta = load_checkpoint(path)
    try:
        if meta["key"] != key:
            raise ValueError(f"it holds the fit {meta['key']}")
        held, unseen = meta["holdout"], meta.get("unseen")  # None: stored before it was
        return CloneFit(
            theta=arrays["theta"],
            steps_run=int(meta["steps_run"]),
            best_step=int(meta["best_step"]),
            train=FitQuality(**meta["train"]),
            holdout=None if held is None else FitQuality(**held),
            unseen=None if unseen is None else FitQuality(**unseen),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise HtspgError(f"behaviour-cloning fit {path} is damaged ({exc})") from exc
