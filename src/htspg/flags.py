"""``htspg train``'s flags, generated from the parameters' own definitions.

Three sources (:func:`train_params`), each written once: the run-level fields of
:class:`~htspg.runs.config.TrainConfig`, every registered learner's hyperparameter
fields, and every policy family's shape parameters. A field becomes ``--its-name``, typed by
its annotation, with its docstring as the help; a flag shared by several algorithms (``--lr``)
appears once and says which take it. Every generated flag defaults to "unset", so that a value
the user gives wins over the task's defaults and nothing else does.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable
from typing import Any

from htspg.params import Param, parse_text


def _type(param: Param) -> Any:
    def convert(text: str) -> Any:
        try:
            return parse_text(param, text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    convert.__name__ = param.name  # argparse names the type in some messages
    return convert


def add_param_flags(
    parser: argparse.ArgumentParser | Any,
    params: Iterable[tuple[Param, list[str]]],
    skip: Iterable[str] = (),
) -> list[str]:
    """Add one flag per parameter (``owners``: who takes it, for the help); returns the
    destination names added. A bool becomes ``--x`` / ``--no-x``."""
    added: list[str] = []
    skipped = set(skip)
    for param, owners in params:
        if param.name in skipped or param.name in added:
            continue
        help_text = param.doc or param.name
        if owners:
            help_text = f"[{', '.join(owners)}] {help_text}"
        default = _default_text(param.default)
        if default:
            help_text += f" (default {default})"
        if param.type is bool:
            parser.add_argument(
                param.flag, action=argparse.BooleanOptionalAction, default=None, help=help_text
            )
        else:
            parser.add_argument(
                param.flag, type=_type(param), default=None, metavar=_metavar(param), help=help_text
            )
        added.append(param.name)
    return added


def _metavar(param: Param) -> str:
    if param.type is int:
        return "N"
    if param.type is float:
        return "X"
    return param.name.upper()


def _default_text(value: Any) -> str:
    if value is None or value == "":
        return ""
    if isinstance(value, tuple):
        return ",".join(str(v) for v in value)
    return str(value)


def grouped(params_by_owner: dict[str, list[Param]]) -> list[tuple[Param, list[str]]]:
    """Each distinct parameter name once, with every owner that takes it (first doc wins)."""
    first: dict[str, Param] = {}
    owners: dict[str, list[str]] = {}
    for owner, params in params_by_owner.items():
        for p in params:
            first.setdefault(p.name, p)
            owners.setdefault(p.name, []).append(owner)
    return [(first[name], owners[name]) for name in first]


def given(args: argparse.Namespace, names: Iterable[str]) -> dict[str, Any]:
    """The values of ``names`` the user set on the command line."""
    return {n: getattr(args, n) for n in names if getattr(args, n, None) is not None}


def train_params() -> tuple[list[Param], dict[str, list[Param]], dict[str, list[Param]]]:
    """What ``htspg train`` has flags for: the run-level fields, every learner's
    hyperparameters and every family's shape parameters (by learner and by family)."""
    from htspg.distributions import family_names, family_params
    from htspg.params import params_of
    from htspg.runs.config import TrainConfig, run_fields
    from htspg.runs.learners import learner_names, params_class

    run = [p for p in params_of(TrainConfig) if p.name in run_fields()]
    algos = {a: params_of(params_class(a)) for a in learner_names()}
    families = {f: family_params(f) for f in family_names()}
    return run, algos, families


def defaults_epilog() -> str:
    """The end of ``htspg train --help``: the values a flag left unset takes, task by task."""
    from htspg.envs import TASKS

    lines = ["defaults by task (a flag you set wins):"]
    for name, task in TASKS.items():
        values = ", ".join(f"{k}={v}" for k, v in task.defaults.items())
        lines.append(f"  {name:<10} {values}")
        for algo, extra in task.algorithm_defaults.items():
            more = ", ".join(f"{k}={v}" for k, v in extra.items())
            lines.append(f"  {name + ' ' + algo:<10} {more}")
    figures = sorted({task.figure for task in TASKS.values() if task.figure})
    for figure in figures:
        names = ", ".join(n for n, t in TASKS.items() if t.figure == figure)
        lines.append(
            f"  then, for {names}: the {figure} figure's step budget (max_env_steps, "
            f"eval_every_steps) and its tuned values for the (env, algo, policy), from "
            f"src/htspg/data/tuned/{figure}.json; --iterations alone replaces the budget"
        )
    lines.append(
        "\nexample: htspg train --env mario --algo htspg --policy cauchy --seeds 0-9 --json"
    )
    return "\n".join(lines)


__all__ = ["add_param_flags", "defaults_epilog", "given", "grouped", "train_params"]
