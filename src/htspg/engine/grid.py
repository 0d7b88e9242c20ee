"""Declarative experiment grids: envs × algorithms × policies × hyperparameters × seeds → jobs.

A :class:`Grid` says what to train; :meth:`Grid.expand` turns it into :class:`Job` s in a fixed
order (env, algorithm, policy, hyperparameter point, seed chunk). A job is one
:class:`~htspg.runs.config.TrainConfig` over a subset of its seeds plus the output root
its run folders go under (docs/design.md §6), so any executor can run it anywhere that sees the same
files. A job whose seeds all have a ``summary.json`` at the requested budget is finished, and
executors skip it, which is how a re-run sweep continues where it stopped.

A grid in JSON (``htspg sweep grid.json``)::

    {
      "name": "small",
      "envs": ["mario", "pmc"],
      "algos": ["htspg", "rpg"],
      "policies": ["cauchy", "gaussian"],
      "seeds": "0-4",
      "hyperparameters": {"lr": [1e-5, 2e-5]},
      "common": {"iterations": 100, "batch_size": 8},
      "seeds_per_job": 1,
      "out": "runs/small"
    }

``hyperparameters`` is a list of override dicts, or a dict of lists whose product is taken.
With more than one point, each point gets the config ``tag`` that names its values (or its own
``"tag"`` entry), so its runs go to ``OUT/<env>/<algo>-<policy>-<tag>/``. ``common`` overrides
apply to every job; a point's own values win.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from htspg.errors import HtspgError
from htspg.runs.config import TrainConfig, make_config, parse_seeds
from htspg.runs.files import read_json
from htspg.runs.folder import RunResult, finished_summary, run_dir

GRID_KEYS = (
    "name",
    "envs",
    "algos",
    "policies",
    "seeds",
    "hyperparameters",
    "common",
    "seeds_per_job",
    "out",
)


def format_seeds(seeds: Iterable[int]) -> str:
    """The inverse of :func:`~htspg.runs.config.parse_seeds`: ``(0,1,2,5)`` → ``0-2,5``."""
    parts: list[str] = []
    run: list[int] = []
    for seed in seeds:
        if run and seed == run[-1] + 1:
            run.append(seed)
            continue
        if run:
            parts.append(_span(run))
        run = [seed]
    if run:
        parts.append(_span(run))
    return ",".join(parts)


def _span(run: list[int]) -> str:
    return str(run[0]) if len(run) == 1 else f"{run[0]}-{run[-1]}"


@dataclass(frozen=True)
class Job:
    """One training call: a config over some seeds, and the root its run folders go under."""

    config: TrainConfig
    out: Path

    @property
    def label(self) -> str:
        """A short name for logs and tables, e.g. ``mario htspg-cauchy-lr=2e-05 seeds 0-4``."""
        c = self.config
        tag = f"-{c.tag}" if c.tag else ""
        return f"{c.env} {c.algo}-{c.policy}{tag} seeds {format_seeds(c.seeds)}"

    def seed_dirs(self) -> list[Path]:
        """The run folder of each seed, in seed order."""
        c = self.config
        return [run_dir(self.out, c.env, c.algo, c.policy, seed, c.tag) for seed in c.seeds]

    def finished(self) -> bool:
        """Every seed has a ``summary.json`` for this budget, written by this configuration.

        A folder written by another configuration does not count, so the trainer gets to
        report the mismatch instead of the executor silently reusing foreign results.
        """
        return all(finished_summary(self.config, d) is not None for d in self.seed_dirs())

    def load_result(self) -> dict[str, Any]:
        """The finished job's result in the shape of ``RunResult.to_json()``, read from disk."""
        summaries = [finished_summary(self.config, folder) for folder in self.seed_dirs()]
        if any(s is None for s in summaries):
            raise HtspgError(f"job {self.label} is not finished")
        return RunResult(self.config, self.out, summaries, 0.0).to_json()  # type: ignore[arg-type]


def split_jobs(config: TrainConfig, out: Path | str, seeds_per_job: int | None = None) -> list[Job]:
    """One job per chunk of ``seeds_per_job`` consecutive seeds of ``config`` (all when None)."""
    if seeds_per_job is not None and not (isinstance(seeds_per_job, int) and seeds_per_job >= 1):
        raise HtspgError(f"seeds_per_job={seeds_per_job} must be an integer >= 1")
    size = seeds_per_job or len(config.seeds)
    seeds = config.seeds
    return [
        Job(replace(config, seeds=seeds[i : i + size]), Path(out))
        for i in range(0, len(seeds), size)
    ]


def check_disjoint(jobs: Sequence[Job]) -> None:
    """Raise when two jobs would write the same run folder (they would corrupt each other)."""
    owner: dict[Path, str] = {}
    for job in jobs:
        for folder in job.seed_dirs():
            if folder in owner:
                raise HtspgError(
                    f"jobs {owner[folder]!r} and {job.label!r} both write {folder}; give "
                    f"their hyperparameter points distinct tags or drop the duplicate"
                )
            owner[folder] = job.label


def _strings(key: str, value: Any) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not (isinstance(value, list | tuple) and value and all(isinstance(v, str) for v in value)):
        raise HtspgError(f"grid {key!r} must be a name or a non-empty list of names, not {value!r}")
    return tuple(value)


def _seeds(value: Any) -> tuple[int, ...]:
    if isinstance(value, str):
        return parse_seeds(value)
    if isinstance(value, int) and not isinstance(value, bool):
        value = [value]
    if not (
        isinstance(value, list | tuple)
        and value
        and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in value)
    ):
        raise HtspgError(f"grid 'seeds' must be like '0-9' or a list of seeds >= 0, not {value!r}")
    if len(set(value)) != len(value):
        raise HtspgError(f"grid 'seeds' {list(value)} name a seed twice")
    return tuple(value)


def _overrides(key: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise HtspgError(f"grid {key!r} must be an object of config values, not {value!r}")
    if "seeds" in value:
        raise HtspgError(f"grid {key!r} must not set seeds; the grid's 'seeds' decides them")
    return dict(value)


def _points(value: Any) -> tuple[dict[str, Any], ...]:
    if isinstance(value, Mapping):
        keys = list(value)
        lists = [value[k] if isinstance(value[k], list) else [value[k]] for k in keys]
        if any(not v for v in lists):
            raise HtspgError(f"grid 'hyperparameters' {dict(value)} has an empty list of values")
        return tuple(dict(zip(keys, combo, strict=True)) for combo in itertools.product(*lists))
    if not (isinstance(value, list | tuple) and value):
        raise HtspgError(
            "grid 'hyperparameters' must be a non-empty list of override objects or an object "
            f"of value lists, not {value!r}"
        )
    return tuple(_overrides("hyperparameters", v) for v in value)


def point_tag(point: Mapping[str, Any]) -> str:
    """The config tag of a hyperparameter point: its ``tag`` entry, or ``key=value_...``."""
    if "tag" in point:
        return str(point["tag"])
    tag = "_".join(f"{k}={_value_text(v)}" for k, v in point.items()) or "default"
    return re.sub(r"[^A-Za-z0-9_.=+-]", "_", tag)


def _value_text(value: Any) -> str:
    if isinstance(value, list | tuple):
        return "x".join(_value_text(v) for v in value)
    return repr(value) if isinstance(value, float) else str(value)


@dataclass(frozen=True)
class Grid:
    """A sweep: every env × algorithm × policy × hyperparameter point, on every seed.

    Attributes:
        envs: task names (or Gymnasium ids).
        algos: algorithm names.
        policies: policy family names.
        seeds: the seeds every configuration is trained on.
        hyperparameters: override dicts, one per point of the sweep; a point may carry a
            ``tag`` naming its folder (by default a point's tag names its values when the
            grid has several points).
        common: overrides applied to every configuration (a point's own values win).
        seeds_per_job: seeds a job trains together; None puts all of a configuration's seeds
            in one job (they step together, which is fastest), 1 gives one job per seed (the
            most parallelism).
        out: the output root (``--out`` overrides it).
        name: a name for logs.
    """

    envs: tuple[str, ...]
    algos: tuple[str, ...]
    policies: tuple[str, ...]
    seeds: tuple[int, ...] = (0,)
    hyperparameters: tuple[dict[str, Any], ...] = ({},)
    common: dict[str, Any] = field(default_factory=dict)
    seeds_per_job: int | None = None
    out: str = "runs"
    name: str = "grid"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Grid:
        """A grid from its JSON form (see the module docstring); unknown keys are errors."""
        if not isinstance(data, Mapping):
            raise HtspgError(f"a grid must be a JSON object, not {type(data).__name__}")
        unknown = sorted(set(data) - set(GRID_KEYS))
        if unknown:
            raise HtspgError(f"unknown grid keys {unknown}; allowed: {list(GRID_KEYS)}")
        missing = [k for k in ("envs", "algos", "policies") if k not in data]
        if missing:
            raise HtspgError(f"a grid must name {missing}")
        spj = data.get("seeds_per_job")
        if spj is not None and (not isinstance(spj, int) or isinstance(spj, bool) or spj < 1):
            raise HtspgError(f"grid 'seeds_per_job' must be an integer >= 1 or null, not {spj!r}")
        return cls(
            envs=_strings("envs", data["envs"]),
            algos=_strings("algos", data["algos"]),
            policies=_strings("policies", data["policies"]),
            seeds=_seeds(data.get("seeds", [0])),
            hyperparameters=_points(data.get("hyperparameters", [{}])),
            common=_overrides("common", data.get("common", {})),
            seeds_per_job=spj,
            out=str(data.get("out", "runs")),
            name=str(data.get("name", "grid")),
        )

    @classmethod
    def from_json(cls, path: Path | str) -> Grid:
        """Load a grid from a JSON file."""
        try:
            return cls.from_dict(read_json(Path(path)))
        except HtspgError as exc:
            if str(path) in str(exc):
                raise
            raise HtspgError(f"grid {path}: {exc}") from exc

    def to_dict(self) -> dict[str, Any]:
        """The JSON form; ``Grid.from_dict(g.to_dict()) == g``."""
        return {
            "name": self.name,
            "envs": list(self.envs),
            "algos": list(self.algos),
            "policies": list(self.policies),
            "seeds": list(self.seeds),
            "hyperparameters": [dict(p) for p in self.hyperparameters],
            "common": dict(self.common),
            "seeds_per_job": self.seeds_per_job,
            "out": self.out,
        }

    def expand(self, out: Path | str | None = None) -> list[Job]:
        """Every job of the grid, in order env, algorithm, policy, hyperparameter point, seeds.

        Every configuration is validated here, so a bad value fails before anything runs.
        """
        root = Path(self.out if out is None else out)
        several = len(self.hyperparameters) > 1
        jobs: list[Job] = []
        for env, algo, policy, point in itertools.product(
            self.envs, self.algos, self.policies, self.hyperparameters
        ):
            values = {**self.common, **point}
            if several and "tag" not in point:
                values["tag"] = "-".join(t for t in (self.common.get("tag"), point_tag(point)) if t)
            try:
                config = make_config(env, algo, policy, seeds=self.seeds, foreign="drop", **values)
            except HtspgError as exc:
                tag = f"-{values['tag']}" if values.get("tag") else ""
                raise HtspgError(f"grid {self.name!r}, {env} {algo}-{policy}{tag}: {exc}") from exc
            jobs.extend(split_jobs(config, root, self.seeds_per_job))
        check_disjoint(jobs)
        return jobs


__all__ = ["Grid", "Job", "check_disjoint", "format_seeds", "point_tag", "split_jobs"]
