"""What ``htspg reproduce``'s options do to a figure: ``--backend`` (every entry's rollout
backend), ``--with-peers`` (SB3 PPO and SAC added to the sparse 1-D panels), and leaving out
the rl-zoo3 anchors where rl-zoo3 is not installed."""

from __future__ import annotations

import importlib.util
import sys
from dataclasses import replace

from htspg.envs import TASKS
from htspg.figures.figure import Entry, Figure, entry_key
from htspg.runs.learners import PEERS

#: the labels of the SB3 peers that ``--with-peers`` adds to a figure
PEER_LABELS = {"sb3-ppo": "PPO (SB3, Gaussian)", "sb3-sac": "SAC (SB3, Gaussian)"}
#: what a peer copies from its panel's first entry, so it runs under the same protocol
SHARED_KEYS = (
    "max_env_steps",
    "iterations",
    "eval_every_steps",
    "eval_episodes",
    "final_eval_episodes",
)


def with_backend(fig: Figure, backend: str) -> Figure:
    """``fig`` with every entry's trajectories played by the rollout ``backend`` (a run-level
    value: the numbers of the compiled and the numpy path may differ in the last bits)."""
    entries = tuple(replace(e, overrides={**e.overrides, "backend": backend}) for e in fig.entries)
    return replace(fig, entries=entries)


def with_peers(fig: Figure) -> Figure:
    """``fig`` with SB3 PPO and SAC added to each of its panels of a sparse 1-D task.

    A peer joins the panel of a task of the ``sparse-1d`` suite when the figure has an entry
    of that task in the task's own panel with a step budget; it copies that entry's budget
    and evaluation settings, so it gets the same environment steps per seed and the same
    success measures.
    """
    if any(e.algo in PEERS for e in fig.entries):
        return fig  # it has its peers already (``peers-heavy-tailed``)
    peers: list[Entry] = []
    for env in (name for name, task in TASKS.items() if task.suite == "sparse-1d"):
        base = next(
            (
                e
                for e in fig.entries
                if e.env == env and not e.panel and e.overrides.get("max_env_steps")
            ),
            None,
        )
        if base is None:
            continue
        shared = {k: base.overrides[k] for k in SHARED_KEYS if k in base.overrides}
        for algo in PEER_LABELS:
            peers.append(Entry(env, algo, "gaussian", dict(shared), label=PEER_LABELS[algo]))
    if not peers:
        return fig
    return replace(
        fig,
        entries=(*fig.entries, *peers),
        description=fig.description + ", with SB3 PPO and SAC peers",
    )


def without_zoo(fig: Figure) -> Figure:
    """``fig`` without its rl-zoo3 anchor entries (``zoo=True``) and the pairs naming them."""
    keep = tuple(e for e in fig.entries if not e.overrides.get("zoo"))
    keys = {entry_key(e) for e in keep}
    pairs = tuple(p for p in fig.comparisons if set(p) <= keys)
    return replace(fig, entries=keep, comparisons=pairs)


def zoo_available(fig: Figure) -> Figure:
    """``fig``, or without its rl-zoo3 anchors (with a note) when rl-zoo3 is not installed."""
    if importlib.util.find_spec("rl_zoo3") is not None:
        return fig
    lean = without_zoo(fig)
    if lean.entries != fig.entries:
        print(
            f"note: rl-zoo3 is not installed; {fig.name}'s rl-zoo3 rows are left out "
            "(pip install 'htspg[zoo]')",
            file=sys.stderr,
        )
    return lean
