"""``beyond-paper``: heavy tails beyond the paper's toys — SB3's PPO and SAC with heavy-tailed
policies against their Gaussian ones on Gymnasium's MountainCarContinuous-v0, Sparse Pendulum
and Pathological Mountain Car, with HT-SPG and RPG (Cauchy) and rl-zoo3's tuned PPO and SAC
as anchors. Its budgets are per task and learner (:class:`BeyondBudget`); its tuning runs the
full budget, small already.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from htspg.envs import TASKS
from htspg.figures.catalog.labels import PPO_FAMILIES
from htspg.figures.figure import Entry, Figure, Size, share_words, step_budget

#: ``beyond-paper``'s step budgets per seed: per task, one for PPO and the paper's methods
#: (one panel), one for SAC (SB3's SAC steps 10-20x slower than its PPO here: 90-170 steps/s
#: with 64-64 networks), chosen so that the full figure takes about 3 hours of 2 cores
BEYOND_BUDGETS = {
    "mcc": {"ppo": 100_000, "sac": 30_000},
    "pendulum": {"ppo": 50_000, "sac": 15_000},
    "pmc": {"ppo": 50_000, "sac": 10_000},
}
#: rl-zoo3's own budgets (``n_timesteps``) for MountainCarContinuous-v0, which cap its anchor
#: rows' (tests check them against rl-zoo3's files)
ZOO_BUDGETS = {"sb3-ppo": 20_000, "sb3-sac": 50_000}
#: ``beyond-paper``'s evaluations per run (fewer than the paper's figures' 40: an
#: evaluation of MountainCarContinuous plays 999-step episodes, in both modes)
BEYOND_EVALUATIONS = 20
#: ``beyond-paper --quick``: a twentieth of the budgets, 5 evaluations, seeds 0-2 (an SB3
#: evaluation costs one ``predict`` call per step of a 999-step episode, whatever the budget)
BEYOND_QUICK_FACTOR = 0.05
BEYOND_QUICK_EVALUATIONS = 5
BEYOND_QUICK_SEEDS = 3
#: the SAC policies of ``beyond-paper``: SB3's Gaussian and two squashed htspg families
SAC_FAMILIES = {
    "gaussian": "SAC (SB3, Gaussian)",
    "student-t": "SAC (htspg.sb3, squashed Student-t ν=2)",
    "cauchy": "SAC (htspg.sb3, squashed Cauchy)",
}
#: SAC's networks in ``beyond-paper``: 64-64 (rl-zoo3's for MountainCarContinuous), not SB3's
#: 256-256, for speed (171 env-steps/s here instead of 77)
BEYOND_SAC = {"net_arch": (64, 64)}


#: ``beyond-paper``'s comparisons (X, Y): each heavy-tailed policy against the Gaussian one of
#: the same learner, and HT-SPG against RPG (both Cauchy), on every task
BEYOND_PAIRS = tuple(
    (f"{env}/{x}", f"{env}/{y}")
    for env in BEYOND_BUDGETS
    for x, y in (
        ("sb3-ppo-cauchy", "sb3-ppo-gaussian"),
        ("sb3-ppo-student-t", "sb3-ppo-gaussian"),
        ("sb3-sac-student-t", "sb3-sac-gaussian"),
        ("sb3-sac-cauchy", "sb3-sac-gaussian"),
        ("htspg-cauchy", "rpg-cauchy"),
    )
)


@dataclass(frozen=True)
class BeyondBudget:
    """An entry's step budget: its task's, for SAC or for the rest (:data:`BEYOND_BUDGETS`);
    an rl-zoo3 anchor's at most rl-zoo3's own (:data:`ZOO_BUDGETS`); an iteration cap it never
    reaches; :data:`BEYOND_EVALUATIONS` evaluations spaced by steps. ``--quick``: a twentieth
    of the budget, :data:`BEYOND_QUICK_EVALUATIONS` evaluations; the tuning: the full budget."""

    def overrides(self, entry: Entry, size: Size) -> dict[str, Any]:
        """The entry's ``max_env_steps``, iteration cap and ``eval_every_steps`` at ``size``."""
        quick = size == "quick"
        kind = "sac" if entry.algo == "sb3-sac" else "ppo"
        factor = BEYOND_QUICK_FACTOR if quick else 1.0
        steps = BEYOND_BUDGETS[entry.env][kind]
        if entry.overrides.get("zoo"):
            steps = min(steps, ZOO_BUDGETS[entry.algo])
        steps = int(steps * factor)
        evaluations = BEYOND_QUICK_EVALUATIONS if quick else BEYOND_EVALUATIONS
        return step_budget(steps, evaluations)

    def words(self, env: str, size: Size) -> str:
        """``a twentieth of the step budget`` for ``--quick``; the tuning's full budget."""
        if size == "quick":
            return f"{share_words(BEYOND_QUICK_FACTOR)} of the step budget"
        return "the figure's environment-step budget per seed" if size == "tuning" else ""


def beyond_entries() -> list[Entry]:
    """Per task: SB3 PPO (Gaussian, Cauchy, Student-t) with HT-SPG and RPG (Cauchy) in one
    panel, SB3 SAC (Gaussian, squashed Student-t and Cauchy, 64-64) in another; on
    MountainCarContinuous also rl-zoo3's tuned PPO (gSDE) and SAC as anchors."""
    entries = []
    for env in BEYOND_BUDGETS:
        title = TASKS[env].title
        ppo = f"{title}: PPO, HT-SPG, RPG"
        sac = f"{title}: SAC (64-64)"
        for family, label in PPO_FAMILIES.items():
            entries.append(Entry(env, "sb3-ppo", family, label=label, panel=ppo))
        if env == "mcc":
            zoo = {"zoo": True, "tag": "zoo"}
            entries.append(Entry(env, "sb3-ppo", "gaussian", zoo, "PPO (rl-zoo3 tuned, gSDE)", ppo))
        entries.append(Entry(env, "htspg", "cauchy", panel=ppo))
        entries.append(Entry(env, "rpg", "cauchy", panel=ppo))
        for family, label in SAC_FAMILIES.items():
            entries.append(Entry(env, "sb3-sac", family, dict(BEYOND_SAC), label, sac))
        if env == "mcc":
            entries.append(
                Entry(env, "sb3-sac", "gaussian", {"zoo": True, "tag": "zoo"},
                      "SAC (rl-zoo3 tuned, gSDE, 64-64)", sac)
            )  # fmt: skip
    return entries


def figures() -> tuple[Figure, ...]:
    """``beyond-paper``."""
    return (
        Figure(
            "beyond-paper",
            "Beyond the paper's toys: heavy-tailed PPO and SAC (SB3 defaults) vs their "
            "Gaussian policies on Gymnasium's MountainCarContinuous-v0, Sparse Pendulum and "
            "Pathological Mountain Car, with HT-SPG and RPG (Cauchy) and rl-zoo3's tuned PPO "
            "and SAC",
            tuple(beyond_entries()),
            comparisons=BEYOND_PAIRS,
            quick_seeds=BEYOND_QUICK_SEEDS,
            budget=BeyondBudget(),
        ),
    )
