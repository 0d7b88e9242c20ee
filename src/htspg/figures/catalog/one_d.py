"""The figures of the sparse 1-D tasks (1D Mario, Pathological Mountain Car, Sparse
Pendulum): the headline, the policy parametrization, the proof of concept, its long
Pendulum run, and heavy tails in SB3's PPO.

Every entry of a figure gets the same environment-step budget per seed (``max_env_steps``)
and every tuned entry the same tuning budget: six candidate settings of its step size (and β
or α where it has one) at the ``--quick`` budget, scored on tuning seeds 100–104, which are
never reported.
"""

from __future__ import annotations

from htspg.distributions import family_names
from htspg.figures.catalog.labels import FAMILY_LABELS, PPO_FAMILIES
from htspg.figures.figure import DefaultBudget, Entry, Figure, StepBudget, entry_key
from htspg.runs.config import defaults_for
from htspg.runs.defaults import load_tuned

#: the scales σ of ``parametrization``
SIGMAS = (0.01, 0.05, 0.1)
#: the tasks of the sparse 1-D figures
TASKS_1D = ("mario", "pmc", "pendulum")


def sparse_entries(env: str) -> list[Entry]:
    """``sparse-1d``'s panel of a task: HT-SPG (Cauchy), RPG (Gaussian, Cauchy), STORM-PG
    (Gaussian), and HT-SPG with independent batches."""
    return [
        Entry(env, "htspg", "cauchy"),
        Entry(env, "rpg", "gaussian"),
        Entry(env, "rpg", "cauchy"),
        Entry(env, "storm-pg", "gaussian", label="STORM-PG (Gaussian)"),
        Entry(
            env,
            "htspg",
            "cauchy",
            {"independent_batches": True, "tag": "independent"},
            label="HT-SPG (Cauchy), independent batches",
        ),
    ]


def parametrization_entries() -> list[Entry]:
    """HT-SPG on 1D Mario with every family at each scale of :data:`SIGMAS`."""
    base = defaults_for("mario", "htspg", "cauchy", tuned=False)
    entries = []
    for sigma in SIGMAS:
        # gradients scale like 1/σ², so the step size does too
        lr = base["lr"] * (sigma / base["sigma"]) ** 2
        for family in family_names():
            entries.append(
                Entry(
                    "mario",
                    "htspg",
                    family,
                    {"sigma": sigma, "lr": lr, "tag": f"sigma{sigma:g}"},
                    label=FAMILY_LABELS.get(family, family),
                    panel=f"1D Mario, HT-SPG, σ = {sigma:g}",
                )
            )
    return entries


def peers_heavy_tailed_entries() -> list[Entry]:
    """PPO with SB3's Gaussian and htspg's Cauchy and Student-t policies on each sparse 1-D
    task, and HT-SPG (Cauchy) with its ``sparse-1d`` tuned step size as the reference."""
    tuned = load_tuned("sparse-1d").get("entries", {})
    entries = []
    for env in TASKS_1D:
        for family, label in PPO_FAMILIES.items():
            entries.append(Entry(env, "sb3-ppo", family, label=label))
        reference = Entry(env, "htspg", "cauchy")
        chosen = tuned.get(entry_key(reference), {}).get("chosen", {})
        entries.append(Entry(env, "htspg", "cauchy", dict(chosen)))
    return entries


def figures() -> tuple[Figure, ...]:
    """The sparse 1-D figures; ``parametrization`` and ``sparse-1d`` make ``reproduce all``."""
    return (
        Figure(
            "headline",
            "HT-SPG (Cauchy) vs RPG (Gaussian) on 1D Mario and Pathological Mountain Car",
            (
                Entry("mario", "htspg", "cauchy"),
                Entry("mario", "rpg", "gaussian"),
                Entry("pmc", "htspg", "cauchy"),
                Entry("pmc", "rpg", "gaussian"),
            ),
            # the plain defaults, which for these tasks are sparse-1d's budget and tuning
            budget=DefaultBudget(),
            tuning=None,
        ),
        Figure(
            "parametrization",
            "Importance of policy parametrization: HT-SPG on 1D Mario with seven families "
            "at three scales σ",
            tuple(parametrization_entries()),
            in_all=True,
        ),
        Figure(
            "sparse-1d",
            "Proof of concept: HT-SPG vs RPG (Gaussian, Cauchy) and STORM-PG on the sparse 1-D "
            "tasks, plus HT-SPG with independent batches",
            tuple(e for env in TASKS_1D for e in sparse_entries(env)),
            in_all=True,
        ),
        Figure(
            "pendulum-long",
            "Sparse Pendulum at 10× the budget: sparse-1d's panel and tuned values, 10⁷ steps",
            tuple(sparse_entries("pendulum")),
            budget=StepBudget(factor=10.0, quick=0.025),
            tuned_from="sparse-1d",
        ),
        Figure(
            "peers-heavy-tailed",
            "Heavy tails for a strong peer: SB3 PPO with its Gaussian policy vs htspg's Cauchy "
            "and Student-t policies on the sparse 1-D tasks, with HT-SPG (Cauchy) for reference",
            tuple(peers_heavy_tailed_entries()),
            # PPO simulates about 1600 steps/s here, a thousand times fewer than HT-SPG on
            # the 1-D tasks, so its quick figure takes a tenth
            budget=StepBudget(quick=0.1),
            # SB3's defaults beside HT-SPG with sparse-1d's tuned values
            tuning=None,
        ),
    )
