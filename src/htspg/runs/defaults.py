"""The tuned hyperparameters stored in ``tuned/<figure>.json`` and the figures' step budgets:
what ``htspg reproduce`` runs, and what ``htspg train`` takes as its defaults (one source).

A figure's entries are tuned by ``htspg tune`` on seeds 100–104 (never reported); each entry's
winner is stored under its key ``<env>/<algo>-<policy>[-<tag>]``. A task that names a figure
(``BatchedTask.figure``) trains by default with that figure's budget and, for an untagged
entry of the same (env, algo, policy), its tuned values, so that ``htspg train`` with the
defaults shows what the figure shows.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from htspg.envs.base import BatchedTask
from htspg.errors import HtspgError

TUNED_DIR = Path(__file__).parents[1] / "data" / "tuned"
#: evaluations over a run with a step budget, spaced evenly by environment steps
EVALUATIONS_PER_RUN = 40
#: the iteration cap of a run with a step budget, which the budget always reaches first
ITERATION_CAP = 1_000_000


def load_tuned(name: str) -> dict[str, Any]:
    """The stored tuning result of a figure (empty when it has not been tuned)."""
    return read_tuned(TUNED_DIR / f"{name}.json")


def read_tuned(path: Path) -> dict[str, Any]:
    """The tuning record stored at ``path`` (empty when there is none); a damaged one is an
    :class:`HtspgError` naming the file."""
    try:
        return json.loads(path.read_text()) if path.exists() else {}
    except (OSError, ValueError) as exc:
        raise HtspgError(
            f"cannot read the stored tuning {path} ({exc}); restore it (git checkout -- {path}) "
            "or tune its figure again"
        ) from exc


def tuned_values(figure: str, key: str) -> dict[str, Any]:
    """The values chosen for entry ``key`` of ``figure`` (empty if none were)."""
    return dict(load_tuned(figure).get("entries", {}).get(key, {}).get("chosen", {}))


def budget_values(task: type[BatchedTask] | BatchedTask, factor: float = 1.0) -> dict[str, Any]:
    """A task's step budget (times ``factor``), the iteration cap it never reaches, and
    evaluations spaced by steps."""
    steps = int(task.budget * factor)
    return {
        "max_env_steps": steps,
        "iterations": ITERATION_CAP,
        "eval_every_steps": steps // EVALUATIONS_PER_RUN,
    }


__all__ = [
    "EVALUATIONS_PER_RUN",
    "ITERATION_CAP",
    "TUNED_DIR",
    "budget_values",
    "load_tuned",
    "read_tuned",
    "tuned_values",
]
