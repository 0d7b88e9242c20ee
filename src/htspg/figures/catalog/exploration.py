"""``exploration-map``: which exploration noise to use on a sparse-reward task — the tail of
the noise (family: Gaussian, Student-t ν = 2, Cauchy) crossed with its colour (β = 0 white,
1 pink, 2 red; htspg's Gaussian copula of a 1/f^β sequence, :mod:`htspg.colored_noise`),
against the noise users install instead: SB3's SAC and PPO as shipped, SB3's gSDE and
pink-noise-rl's ``PinkNoiseDist``, each run as its users run it.

The grid's SAC is SBX's (:data:`GRID_SAC`; SB3's JAX sibling, ≈ 3× SB3's SAC here at 64-64,
docs/sbx.md) with htspg's policy (:class:`htspg.sbx.HeavyTailedSACPolicy`) in every cell, the
white Gaussian too, and SB3's squashing correction ``log(1 - a² + 10⁻⁶)`` in every cell
(:data:`MAP_SQUASH_EPSILON`): the cells differ only in the family and the colour, the
log-density of a saturated action is bounded as in SB3's SAC, and SBX's exact correction, whose
expectation under a Cauchy is −∞, stays out of the entropy term. SB3's SAC as shipped is a row
of its own, the reference every SAC row is compared with, so that the two libraries'
agreement is read off the same table (SB3's and SBX's white Gaussian). PPO (SB3's; 1.7 k
steps/s) runs the grid on the three cheap tasks. Every SAC row has 64-64 networks (rl-zoo3's
for MountainCarContinuous; SB3's and SBX's default is 256-256) — the one change from the
shipped defaults, the same for every row; nothing else is tuned, per cell or per task.

On DeepMind Control's ball_in_cup-catch (≈ 10⁵ SAC steps a seed) the whole grid does not
fit: it runs the competitors and the grid's white Gaussian, plus the cells that the three cheap
tasks single out, chosen from their results before this task is run (:data:`SINGLED_OUT`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any

from htspg.envs import TASKS
from htspg.figures.catalog.labels import FAMILY_LABELS
from htspg.figures.exploration_map import map_outputs
from htspg.figures.figure import Entry, Figure, Size, entry_key, share_words, step_budget

#: the grid: the families of the noise's marginal and the colours β of its sequence
MAP_FAMILIES = ("gaussian", "student-t", "cauchy")
MAP_BETAS = (0.0, 1.0, 2.0)
#: the learner of the SAC grid (SBX's), and of the SAC competitors (SB3's, as users install
#: them)
GRID_SAC = "sbx-sac"
SB3_SAC = "sb3-sac"
SB3_PPO = "sb3-ppo"
#: step budgets per seed, per task and learner: SAC's at least MountainCarContinuous's 5·10⁴
#: (where pink-noise-rl's own example solves it by 10⁴), PPO's those of ``beyond-paper``
MAP_BUDGETS: dict[str, dict[str, int]] = {
    "mcc": {"sac": 50_000, "ppo": 100_000},
    "pendulum": {"sac": 30_000, "ppo": 50_000},
    "pmc": {"sac": 20_000, "ppo": 50_000},
    "ball-in-cup": {"sac": 100_000},
}
#: the tasks of the whole grid (SAC and PPO), and the costly one of :data:`SINGLED_OUT`
CHEAP_TASKS = ("mcc", "pendulum", "pmc")
COSTLY_TASK = "ball-in-cup"
#: the SAC grid cells (family, β) that ball_in_cup-catch runs beside its competitors and
#: the grid's white Gaussian: filled from the cheap tasks' aggregate before that task is run
#: (the best heavy-tailed cell and the Gaussian of the same β), none until then
SINGLED_OUT: tuple[tuple[str, float], ...] = ()
#: SAC's networks in every SAC row
MAP_SAC_NET = (64, 64)
#: the squashing correction's ε in every cell of the SBX grid (SB3's SAC's)
MAP_SQUASH_EPSILON = 1e-6
#: evaluations per run, and ``--quick``'s share of the budgets, evaluations and seeds
MAP_EVALUATIONS = 10
MAP_QUICK_FACTOR = 0.1
MAP_QUICK_EVALUATIONS = 5
MAP_QUICK_SEEDS = 2


def learner_kind(algo: str) -> str:
    """``sac`` or ``ppo``: the map's budgets and panels are per learner, whatever library."""
    return "sac" if algo.endswith("sac") else "ppo"


@dataclass(frozen=True)
class MapBudget:
    """An entry's step budget: its task's for its learner (:data:`MAP_BUDGETS`), an iteration
    cap it never reaches and :data:`MAP_EVALUATIONS` evaluations spaced by steps; ``--quick``:
    a tenth of the budget and :data:`MAP_QUICK_EVALUATIONS` evaluations. The map is not
    tuned."""

    def overrides(self, entry: Entry, size: Size) -> dict[str, Any]:
        """The entry's ``max_env_steps``, iteration cap and ``eval_every_steps`` at ``size``."""
        quick = size == "quick"
        steps = MAP_BUDGETS[entry.env][learner_kind(entry.algo)]
        steps = int(steps * (MAP_QUICK_FACTOR if quick else 1.0))
        evaluations = MAP_QUICK_EVALUATIONS if quick else MAP_EVALUATIONS
        return step_budget(steps, evaluations)

    def words(self, env: str, size: Size) -> str:
        """``a tenth of the step budget`` for ``--quick``."""
        return f"{share_words(MAP_QUICK_FACTOR)} of the step budget" if size == "quick" else ""


def _tag(beta: float) -> str:
    return f"beta{beta:g}"


def grid_entry(env: str, algo: str, family: str, beta: float) -> Entry:
    """The cell (family, β) of ``algo``'s grid on ``env``."""
    library = "SBX" if algo.startswith("sbx") else "SB3"
    kind = learner_kind(algo)
    overrides: dict[str, Any] = {"noise_color": beta, "tag": _tag(beta)}
    if kind == "sac":
        overrides["net_arch"] = MAP_SAC_NET
    if algo.startswith("sbx"):
        overrides["squash_epsilon"] = MAP_SQUASH_EPSILON
    label = f"{kind.upper()} ({library}, {FAMILY_LABELS[family]}, β = {beta:g})"
    return Entry(env, algo, family, overrides, label, panel=panel_name(env, kind))


def panel_name(env: str, kind: str) -> str:
    """``MountainCarContinuous-v0: SAC`` — one panel per task and learner."""
    return f"{TASKS[env].title}: {kind.upper()}"


#: the competitors per learner: (tag, what it adds, its label)
SAC_COMPETITORS = (
    ("", {}, "SAC (SB3 as shipped, white Gaussian)"),
    ("gsde", {"use_sde": True}, "SAC (SB3, gSDE)"),
    ("pink", {"pink_noise": True}, "SAC (SB3, pink-noise-rl's PinkNoiseDist)"),
)
PPO_COMPETITORS = (("gsde", {"use_sde": True}, "PPO (SB3, gSDE)"),)


def competitor_entries(env: str, kind: str) -> list[Entry]:
    """The noise users install, on ``env`` for ``kind``: SB3's SAC as shipped (64-64), its
    gSDE and pink-noise-rl's pink noise; PPO's gSDE (PPO as shipped is the grid's white
    Gaussian cell: SB3's own ``MlpPolicy``)."""
    entries = []
    algo = SB3_SAC if kind == "sac" else SB3_PPO
    for tag, extra, label in SAC_COMPETITORS if kind == "sac" else PPO_COMPETITORS:
        if not extra and algo == GRID_SAC:
            continue  # SB3's SAC as shipped is then the grid's white Gaussian cell
        overrides: dict[str, Any] = dict(extra)
        if kind == "sac":
            overrides["net_arch"] = MAP_SAC_NET
        if tag:
            overrides["tag"] = tag
        entries.append(Entry(env, algo, "gaussian", overrides, label, panel_name(env, kind)))
    return entries


def map_entries() -> list[Entry]:
    """Per cheap task: SAC's grid and competitors, PPO's grid and competitor; on
    ball_in_cup-catch: SAC's competitors, the grid's white Gaussian and :data:`SINGLED_OUT`."""
    entries = []
    for env in CHEAP_TASKS:
        for algo in (GRID_SAC, SB3_PPO):
            kind = learner_kind(algo)
            for family in MAP_FAMILIES:
                entries.extend(grid_entry(env, algo, family, beta) for beta in MAP_BETAS)
            entries.extend(competitor_entries(env, kind))
    cells = dict.fromkeys((("gaussian", 0.0), *SINGLED_OUT))
    entries.extend(grid_entry(COSTLY_TASK, GRID_SAC, f, b) for f, b in cells)
    entries.extend(competitor_entries(COSTLY_TASK, "sac"))
    return entries


def reference_key(env: str, kind: str) -> str:
    """The row every other row of a panel is compared with: SB3's SAC as shipped, or SB3's
    PPO as shipped (the grid's white Gaussian cell)."""
    if kind == "sac" and GRID_SAC != SB3_SAC:
        return f"{env}/{SB3_SAC}-gaussian"
    return entry_key(grid_entry(env, SB3_SAC if kind == "sac" else SB3_PPO, "gaussian", 0.0))


def map_comparisons(entries: list[Entry]) -> tuple[tuple[str, str], ...]:
    """Every row against its panel's SB3 default, and each heavy-tailed coloured cell against
    the Gaussian cell of the same β (one family for Holm's correction: the figure's)."""
    keys = {entry_key(e) for e in entries}
    pairs = []
    for e in entries:
        reference = reference_key(e.env, learner_kind(e.algo))
        if entry_key(e) != reference:
            pairs.append((entry_key(e), reference))
    for e in entries:
        beta = e.overrides.get("noise_color", 0.0)
        if e.policy == "gaussian" or not beta:
            continue
        gaussian = entry_key(grid_entry(e.env, e.algo, "gaussian", beta))
        if gaussian in keys:
            pairs.append((entry_key(e), gaussian))
    return tuple(pairs)


def figures() -> tuple[Figure, ...]:
    """``exploration-map``."""
    entries = map_entries()
    return (
        Figure(
            "exploration-map",
            "Exploration map for sparse rewards: the noise's tail (Gaussian, Student-t ν=2, "
            "Cauchy) × its colour (β = 0, 1, 2) in SAC (SBX) and PPO (SB3), against SB3's SAC "
            "and PPO as shipped, SB3's gSDE and pink-noise-rl, on MountainCarContinuous-v0, "
            "Sparse Pendulum, Pathological Mountain Car and ball_in_cup-catch (DMC)",
            tuple(entries),
            comparisons=map_comparisons(entries),
            quick_seeds=MAP_QUICK_SEEDS,
            budget=MapBudget(),
            tuning=None,
            outputs={
                "map": partial(
                    map_outputs,
                    grid_algos=(GRID_SAC, SB3_PPO),
                    task_sets=(CHEAP_TASKS, (*CHEAP_TASKS, COSTLY_TASK)),
                    family_labels=FAMILY_LABELS,
                )
            },
        ),
    )
