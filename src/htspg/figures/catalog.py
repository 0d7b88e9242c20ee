"""The paper's figures as runnable definitions (``htspg reproduce NAME``), their tuning grids,
and the tuned hyperparameters stored beside them in ``tuned/<figure>.json``.

Every entry of a figure gets the same environment-step budget per seed (``max_env_steps``)
and every tuned entry the same tuning budget: six candidate settings of its step size (and β
or α where it has one; TRPO and LOGO three initial scales; ``hopper`` a scale-then-step
search), scored on tuning seeds 100–104, which are never reported.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, NamedTuple

from htspg.distributions import family_names
from htspg.envs import TASKS
from htspg.figures.figure import Entry, Figure
from htspg.runs.config import defaults_for
from htspg.runs.defaults import ITERATION_CAP, budget_values, load_tuned
from htspg.runs.learners import PEERS

TUNING_SEEDS = tuple(range(100, 105))
REPORT_SEEDS = tuple(range(10))
#: figures whose ``--quick`` version takes another fraction: PPO simulates about 1600 steps/s
#: here, a thousand times fewer than HT-SPG on the 1-D tasks, so its quick figure takes a tenth
FIGURE_QUICK_FACTORS = {"peers-heavy-tailed": 0.1, "pendulum-long": 0.025, "beyond-paper": 0.05}
#: figures that give their tasks a multiple of the task's budget (``hopper-heavy-tailed``:
#: half of Hopper's 10⁶ steps, so that 60 runs and their tuning fit in 2.5 hours of 2 cores;
#: ``hopper``: half too, where LOGO has begun to succeed; with its tuning and the snapshots
#: over the 3 hours of 2 cores issue 11 asks for — MuJoCo alone needs ≈ 3.1 — as measured in
#: docs/results.md, "Wall time on this machine")
#: ``hopper-long``: three times Hopper's 10⁶ steps, a tenth of LOGO's own 3·10⁷
FIGURE_BUDGET_FACTORS = {
    "pendulum-long": 10.0,
    "hopper-heavy-tailed": 0.5,
    "hopper": 0.5,
    "hopper-long": 3.0,
}
#: figures whose evaluations per run differ from the usual 40 (a Hopper evaluation plays up
#: to 1000-step episodes in both modes: in ``hopper``'s 80 runs 40 would cost more than the
#: training of an entry;
#: ``hopper-long``: one every 10⁵ steps)
FIGURE_EVALUATIONS = {"hopper-heavy-tailed": 20, "hopper": 10, "hopper-long": 30}
#: figures tuned with another fraction of their step budget than their ``--quick`` version's
#: (``hopper-heavy-tailed``: half, three candidates; LOGO's success starts after about
#: 4·10⁵ steps, so a tenth would score every candidate at zero)
TUNING_FACTORS = {"hopper-heavy-tailed": 0.5}
#: figures tuned with a number of iterations per seed rather than a share of their step
#: budget (``hopper``: the 200 of issue 11, more than the ≈ 80 that the figure's 5·10⁵ steps
#: hold, so that a step size that erodes the warm start slowly is seen to)
TUNING_ITERATIONS = {"hopper": 200}
#: evaluations of a run tuned by iterations: only the final one scores, so few
TUNING_EVALUATIONS = 4
#: what a figure's tuning ranks its candidates by, then breaks ties with (summary keys, the
#: mean over the tuning seeds); ``hopper``: the sparse return first, since every warm-started
#: candidate reaches 2.0 past its start in almost every episode, so success cannot tell them
#: apart
TUNING_SCORES = {"hopper": ("final_mean_return", "final_success_rate")}
DEFAULT_TUNING_SCORE = ("final_success_rate", "final_mean_return")
#: figures that take the tuned values of another figure (the same entries at another budget)
TUNED_FROM = {
    "pendulum-long": "sparse-1d",
    "hopper-snapshots": "hopper",
    "hopper-long": "hopper",
}
#: the SB3 PPO policies of ``peers-heavy-tailed``: SB3's own Gaussian, and two htspg families
PPO_FAMILIES = {
    "gaussian": "PPO (SB3, Gaussian)",
    "cauchy": "PPO (htspg.sb3, Cauchy)",
    "student-t": "PPO (htspg.sb3, Student-t ν=2)",
}
#: figures tuned with their full step budget, not a quarter of it (``beyond-paper``'s are
#: small already)
FULL_BUDGET_TUNING = ("beyond-paper",)
#: ``hopper-snapshots`` trains for a number of iterations (the paper's 400), not steps
SNAPSHOT_ITERATIONS = 400
SNAPSHOT_QUICK_ITERATIONS = 40
#: the seeds of ``hopper --quick`` and ``hopper-snapshots --quick`` by default: each
#: warm-started seed fits its BC to convergence first (70–170 s of a core a fit and family),
#: so 3 seeds took 11 min 48 s of this 2-core machine on 2026-12-22, over issue 11's 10
HOPPER_QUICK_SEEDS = 2
SIGMAS = (0.01, 0.05, 0.1)
FAMILY_LABELS = {
    "gaussian": "Gaussian",
    "cauchy": "Cauchy",
    "laplace": "Laplace",
    "student-t": "Student-t (ν=2)",
    "logistic": "Logistic",
    "gen-gaussian": "Gen. Gaussian (β=1.5)",
    "gumbel": "Gumbel",
}


def quick_factor(env: str, figure_name: str = "") -> float:
    """The fraction of the step budget that a figure's ``--quick`` version gives a task."""
    return FIGURE_QUICK_FACTORS.get(figure_name, TASKS[env].quick_factor)


def budget_overrides(
    env: str, quick: bool, figure_name: str = "", tuning: bool = False
) -> dict[str, Any]:
    """The step budget of a task (environment steps simulated per seed, all batches, the same
    for every entry of a panel), an iteration cap it never reaches, evaluations spaced by
    steps; ``tuning``: the budget the figure is tuned with (its ``TUNING_ITERATIONS``, else
    its ``TUNING_FACTORS`` share, else its quick one)."""
    if tuning and figure_name in TUNING_ITERATIONS:
        iterations = TUNING_ITERATIONS[figure_name]
        return {
            "iterations": iterations,
            "max_env_steps": 0,
            "eval_every": iterations // TUNING_EVALUATIONS,
            "eval_every_steps": 0,
        }
    factor = quick_factor(env, figure_name) if quick else 1.0
    if tuning:
        factor = TUNING_FACTORS.get(figure_name, quick_factor(env, figure_name))
    values = budget_values(TASKS[env], factor * FIGURE_BUDGET_FACTORS.get(figure_name, 1.0))
    if figure_name in FIGURE_EVALUATIONS:
        values["eval_every_steps"] = values["max_env_steps"] // FIGURE_EVALUATIONS[figure_name]
    return values


def tuned_source(figure_name: str) -> str:
    """The figure whose stored tuning a figure applies (its own, or ``TUNED_FROM``'s)."""
    return TUNED_FROM.get(figure_name, figure_name)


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


def beyond_budget(entry: Entry, quick: bool) -> dict[str, Any]:
    """An entry's step budget in ``beyond-paper`` (its task's, for SAC or for the rest; an
    rl-zoo3 anchor's at most rl-zoo3's own, :data:`ZOO_BUDGETS`), an
    iteration cap it never reaches, :data:`BEYOND_EVALUATIONS` evaluations spaced by steps
    (``quick``: a twentieth of the budget, :data:`BEYOND_QUICK_EVALUATIONS` evaluations)."""
    kind = "sac" if entry.algo == "sb3-sac" else "ppo"
    factor = FIGURE_QUICK_FACTORS["beyond-paper"] if quick else 1.0
    steps = BEYOND_BUDGETS[entry.env][kind]
    if entry.overrides.get("zoo"):
        steps = min(steps, ZOO_BUDGETS[entry.algo])
    steps = int(steps * factor)
    evaluations = BEYOND_QUICK_EVALUATIONS if quick else BEYOND_EVALUATIONS
    return {
        "max_env_steps": steps,
        "iterations": ITERATION_CAP,
        "eval_every_steps": steps // evaluations,
    }


def _beyond_entries() -> list[Entry]:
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


def entry_key(entry: Entry) -> str:
    """A stable name for an entry: ``<env>/<algo>-<policy>[-<tag>]``."""
    tag = entry.overrides.get("tag", "")
    return f"{entry.env}/{entry.algo}-{entry.policy}" + (f"-{tag}" if tag else "")


def _sparse_entries(env: str) -> list[Entry]:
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


def _parametrization_entries() -> list[Entry]:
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


#: HT-SPG on Sparse Hopper: a policy around an MLP 64-64, B = 16; σ and η here are the
#: untuned starting values, which ``htspg tune hopper`` replaces per family. Fewer evaluation
#: episodes than the 1-D tasks': a Hopper episode may last 1000 steps.
HOPPER_HTSPG = {"sigma": 0.1, "lr": 1e-6, "eval_episodes": 5, "final_eval_episodes": 20}
#: the demonstrations under the fair protocol (issue 11): behaviour cloning to convergence —
#: the last of the 5 episodes held out, stopped 200 steps after its best held-out
#: log-likelihood; 14 fits measured took 2 700–9 500 Adam steps, so the cap of 20 000 is
#: there only against a fit that never settles — and the guidance term, w_0 = 0.1 on LOGO's
#: schedule
HOPPER_DEMONSTRATIONS = {
    "bc_warm_start": True,
    "bc_holdout": 0.2,
    "bc_patience": 200,
    "bc_steps": 20_000,
    "guidance": 0.1,
}
#: the tag of HT-SPG's faithful Algorithm 1 on Hopper (its tuned values are stored under it)
HOPPER_ALGORITHM_1 = "alg1"
#: + adam's step size, in parameter units and not tuned (the 3-hour plan has no room for a
#: grid of its own, docs/design.md §7): the Adam rate at which the prototype's REINFORCE step
#: roughly held a behaviour-cloned Hopper policy, where 3·10⁻⁴ degraded it (§5)
HOPPER_ADAM_LR = 3e-5
#: + γ's discount: the random horizon's mean, 198.5 steps at the paper's 0.99 (§3), leaves
#: half the training trajectories without a sparse reward, which starts around step 150
#: (issue 11's audit: 53% earn nothing); 0.995 doubles it to 398.5
HOPPER_LONG_GAMMA = 0.995
#: the labelled variants of Algorithm 1 in ``hopper``: tag → (what each adds, its label).
#: Each changes one thing and runs its family's tuned σ (and, but for + adam, its η):
#: a state-value baseline (§3), Adam on the tracked direction, a longer horizon, and the
#: guidance weight held at a tuned value (:data:`TUNED_AFTER`) rather than decayed from w_0 by
#: LOGO's rule on noisy returns
HOPPER_VARIANTS = {
    "baseline": ({"baseline": True}, "+ baseline (variant)"),
    "adam": ({"optimizer": "adam", "lr": HOPPER_ADAM_LR}, "+ adam (variant)"),
    "gamma": ({"gamma": HOPPER_LONG_GAMMA}, f"+ γ = {HOPPER_LONG_GAMMA} (variant)"),
    "constant-guidance": (
        {"guidance_schedule": "constant"},
        "+ constant guidance (variant)",
    ),
}
#: HT-SPG's families on Hopper, each tuned on its own
HOPPER_FAMILIES = ("cauchy", "gaussian")
#: LOGO on Hopper: its settings (docs/design.md §4) except the batch — chunks of 5 episodes
#: up to 5000 steps an iteration, a quarter of LOGO's 20 000, so that a budget of 10⁶ steps
#: holds 200 iterations; not tuned
HOPPER_LOGO = {
    "batch_size": 5,
    "min_batch_steps": 5000,
    "eval_episodes": 5,
    "final_eval_episodes": 20,
}


def hopper_algorithm_1(family: str) -> Entry:
    """HT-SPG's faithful Algorithm 1 on Sparse Hopper with the converged BC warm start and
    guidance: the row of ``hopper`` and ``hopper-snapshots`` that keeps its name."""
    overrides = {**HOPPER_HTSPG, **HOPPER_DEMONSTRATIONS, "tag": HOPPER_ALGORITHM_1}
    label = f"HT-SPG ({FAMILY_LABELS[family]}), Algorithm 1"
    return Entry("hopper", "htspg", family, overrides, label=label)


def _hopper_entries() -> list[Entry]:
    """Per family, Algorithm 1 and its labelled variants (:data:`HOPPER_VARIANTS`; all with
    the converged BC warm start + guidance); HT-SPG (Cauchy) without demonstrations; LOGO
    (Gaussian)."""
    entries = []
    for family in HOPPER_FAMILIES:
        faithful = hopper_algorithm_1(family)
        entries.append(faithful)
        for tag, (extra, suffix) in HOPPER_VARIANTS.items():
            overrides = {**faithful.overrides, **extra, "tag": tag}
            label = f"HT-SPG ({FAMILY_LABELS[family]}) {suffix}"
            entries.append(Entry("hopper", "htspg", family, overrides, label=label))
    no_demos = {**HOPPER_HTSPG, "tag": "no-demos"}
    label = "HT-SPG (Cauchy), Algorithm 1, no demonstrations"
    entries.append(Entry("hopper", "htspg", "cauchy", no_demos, label=label))
    entries.append(Entry("hopper", "logo", "gaussian", dict(HOPPER_LOGO), "LOGO (Gaussian)"))
    return entries


def _hopper_key(family: str, tag: str) -> str:
    return f"hopper/htspg-{family}-{tag}"


#: the entries ``htspg tune`` leaves alone, by figure: entry key → (the entry whose tuned
#: values it runs with, which of them), or None (its own settings). ``hopper``: each variant
#: runs its family's Algorithm 1 σ (and its η, so that the variant's option is the only
#: change — but + adam, whose step size is in other units); + constant guidance is tuned
#: on top of it instead (:data:`TUNED_AFTER`); the run without demonstrations the Cauchy's;
#: LOGO its own settings
NOT_TUNED: dict[str, dict[str, tuple[str, tuple[str, ...]] | None]] = {
    "hopper": {
        **{
            _hopper_key(family, tag): (_hopper_key(family, HOPPER_ALGORITHM_1), names)
            for family in HOPPER_FAMILIES
            for tag, names in (
                ("baseline", ("sigma", "learn_sigma", "lr")),
                ("adam", ("sigma", "learn_sigma")),
                ("gamma", ("sigma", "learn_sigma", "lr")),
            )
        },
        _hopper_key("cauchy", "no-demos"): (
            _hopper_key("cauchy", HOPPER_ALGORITHM_1),
            ("sigma", "learn_sigma", "lr"),
        ),
        "hopper/logo-gaussian": None,
    }
}
#: the guidance weights ``htspg tune hopper`` tries for + constant guidance (issue 11: "the
#: guidance weight as a tuned value that does not decay on noise alone"): at LOGO's w_0 = 0.1
#: the term pays 0.1 × (−log D ≈ 0.69) ≈ 0.07 a step beside the sparse reward's 1, so the grid
#: rises from w_0 by about √10 a step to a term of ≈ 2 a step, above the sparse reward
HOPPER_GUIDANCE_WEIGHTS = (0.1, 0.3, 1.0, 3.0)


class TunedAfter(NamedTuple):
    """An entry tuned on top of another entry's winner."""

    source: str
    """the entry whose search runs first"""
    names: tuple[str, ...]
    """the values taken from its winner"""
    candidates: tuple[dict[str, Any], ...]
    """the entry's own candidates, one stage"""


#: entries tuned after another entry's search, on top of its chosen values, by figure: entry
#: key → its source, the values it takes and its candidates. ``hopper``: + constant
#: guidance's weight, at its family's Algorithm 1 σ and η (the weight the only change), the
#: same four candidates and 200 iterations for both families
TUNED_AFTER: dict[str, dict[str, TunedAfter]] = {
    "hopper": {
        _hopper_key(family, "constant-guidance"): TunedAfter(
            _hopper_key(family, HOPPER_ALGORITHM_1),
            ("sigma", "learn_sigma", "lr"),
            tuple({"guidance": w} for w in HOPPER_GUIDANCE_WEIGHTS),
        )
        for family in HOPPER_FAMILIES
    }
}
#: the Cauchy's Algorithm 1 against the Gaussian's (``hopper`` and ``hopper-snapshots``)
HOPPER_FAMILY_PAIR = (
    _hopper_key("cauchy", HOPPER_ALGORITHM_1),
    _hopper_key("gaussian", HOPPER_ALGORITHM_1),
)
#: ``hopper``'s comparisons: each variant against its Algorithm 1, the two families'
#: Algorithm 1 against each other, and each against LOGO
HOPPER_PAIRS = (
    *(
        (_hopper_key(family, tag), _hopper_key(family, HOPPER_ALGORITHM_1))
        for family in HOPPER_FAMILIES
        for tag in HOPPER_VARIANTS
    ),
    HOPPER_FAMILY_PAIR,
    *(
        (_hopper_key(family, HOPPER_ALGORITHM_1), "hopper/logo-gaussian")
        for family in HOPPER_FAMILIES
    ),
)
#: ``htspg tune hopper``'s search for each family's Algorithm 1, in two stages (issue 11):
#: first the scale — σ ∈ {0.1, 0.05, 0.02}, and log σ learned from 0.05 (the warm start
#: fits it too) — each at the middle step size per σ², then five step sizes per σ² at the
#: chosen scale (the middle one is the first stage's run, reused). Gradients scale like
#: 1/σ², so η/σ² fixes how far a step moves the mean action in units of σ: 3·10⁻⁵ moves it
#: by about 0.03σ, and the five span 0.003σ–0.3σ (η = 10⁻⁶ at σ = 0.1, the old setting,
#: among them; η = 3·10⁻⁶ and 10⁻⁵ at σ = 0.1 wore the warm start down in a probe)
HOPPER_SIGMAS = (0.1, 0.05, 0.02)
HOPPER_LEARNED_SIGMA0 = 0.05
HOPPER_STEP_PER_SIGMA2 = 3e-5
HOPPER_STEP_FACTORS = (1 / 10, 1 / 3, 1.0, 3.0, 10.0)
#: figures whose HT-SPG entries are tuned scale first, then step size
SCALE_THEN_STEP = ("hopper",)


def scaled_candidate(sigma: float, learn_sigma: bool, factor: float = 1.0) -> dict[str, Any]:
    """A candidate at scale ``sigma`` (the initial one when learned) whose step size is
    ``factor`` times the middle step size per σ², :data:`HOPPER_STEP_PER_SIGMA2` (three
    significant digits, so that the same point is the same dict in both stages)."""
    lr = float(f"{factor * HOPPER_STEP_PER_SIGMA2 * sigma**2:.3g}")
    return {"sigma": sigma, "learn_sigma": learn_sigma, "lr": lr}


def scale_then_step(stage: int, winner: dict[str, Any] | None) -> list[dict[str, Any]]:
    """The candidates of a scale-then-step search at ``stage``: the scales (0), the step
    sizes at the scale of the best so far, ``winner`` (1), then none."""
    if stage == 0:
        fixed = [scaled_candidate(sigma, False) for sigma in HOPPER_SIGMAS]
        return [*fixed, scaled_candidate(HOPPER_LEARNED_SIGMA0, True)]
    if stage == 1 and winner is not None:
        sigma, learned = winner["sigma"], winner["learn_sigma"]
        return [scaled_candidate(sigma, learned, m) for m in HOPPER_STEP_FACTORS]
    return []


#: ``hopper-heavy-tailed``'s families: LOGO's Gaussian and two heavy tails
HEAVY_TAILED_FAMILIES = {"gaussian": "Gaussian", "cauchy": "Cauchy", "student-t": "Student-t ν=2"}
#: TRPO's and LOGO's batches and evaluations in ``hopper-heavy-tailed``: ``hopper``'s LOGO's
#: (chunks of 5 episodes up to 5000 steps an iteration)
HEAVY_TAILED_BATCH = HOPPER_LOGO
#: the initial scales σ0 ``htspg tune hopper-heavy-tailed`` tries for each family (log σ is
#: learned from there); LOGO's own σ0 = 1 first, so that where all candidates score alike
#: (no sparse reward at all) LOGO's default is kept
HEAVY_TAILED_SIGMAS = (1.0, 0.3, 0.1)


def _heavy_tailed_entries() -> list[Entry]:
    """LOGO with demonstrations and TRPO from scratch, each with a Gaussian, a Cauchy and a
    Student-t (ν = 2) policy (learned log-scale, MLP 64-64 location), LOGO's settings."""
    panels = {
        "logo": ("Sparse Hopper with demonstrations: LOGO", "LOGO"),
        "trpo": ("Sparse Hopper from scratch: TRPO", "TRPO"),
    }
    return [
        Entry("hopper", algo, family, dict(HEAVY_TAILED_BATCH), f"{name} ({label})", panel)
        for algo, (panel, name) in panels.items()
        for family, label in HEAVY_TAILED_FAMILIES.items()
    ]


#: ``hopper-heavy-tailed``'s comparisons: each heavy tail against the Gaussian, per learner
HEAVY_TAILED_PAIRS = tuple(
    (f"hopper/{algo}-{family}", f"hopper/{algo}-gaussian")
    for algo in ("logo", "trpo")
    for family in ("cauchy", "student-t")
)


def _snapshot_entries() -> list[Entry]:
    """``hopper``'s Algorithm 1 of each family: the same entries (and tuned values)."""
    return [hopper_algorithm_1(family) for family in HOPPER_FAMILIES]


def _peers_heavy_tailed_entries() -> list[Entry]:
    """PPO with SB3's Gaussian and htspg's Cauchy and Student-t policies on each sparse 1-D
    task, and HT-SPG (Cauchy) with its ``sparse-1d`` tuned step size as the reference."""
    tuned = load_tuned("sparse-1d").get("entries", {})
    entries = []
    for env in ("mario", "pmc", "pendulum"):
        for family, label in PPO_FAMILIES.items():
            entries.append(Entry(env, "sb3-ppo", family, label=label))
        reference = Entry(env, "htspg", "cauchy")
        chosen = tuned.get(entry_key(reference), {}).get("chosen", {})
        entries.append(Entry(env, "htspg", "cauchy", dict(chosen)))
    return entries


def without_zoo(fig: Figure) -> Figure:
    """``fig`` without its rl-zoo3 anchor entries (``zoo=True``) and the pairs naming them."""
    keep = tuple(e for e in fig.entries if not e.overrides.get("zoo"))
    keys = {entry_key(e) for e in keep}
    pairs = tuple(p for p in fig.comparisons if set(p) <= keys)
    return replace(fig, entries=keep, comparisons=pairs)


def snapshot_overrides(quick: bool) -> dict[str, Any]:
    """``hopper-snapshots``' budget: 400 iterations (40 with ``--quick``), 20 evaluations."""
    iterations = SNAPSHOT_QUICK_ITERATIONS if quick else SNAPSHOT_ITERATIONS
    return {"iterations": iterations, "eval_every": iterations // 20}


#: ``hopper-long``'s comparisons: the two families' Algorithm 1 against each other and each
#: against LOGO
HOPPER_LONG_PAIRS = (
    HOPPER_FAMILY_PAIR,
    *(
        (_hopper_key(family, HOPPER_ALGORITHM_1), "hopper/logo-gaussian")
        for family in HOPPER_FAMILIES
    ),
)


def _hopper_long_entries() -> list[Entry]:
    """``hopper``'s Algorithm 1 of each family and its LOGO (Gaussian): the same entries and
    tuned values, at :data:`FIGURE_BUDGET_FACTORS` ``hopper-long``'s budget."""
    logo = Entry("hopper", "logo", "gaussian", dict(HOPPER_LOGO), "LOGO (Gaussian)")
    return [*_snapshot_entries(), logo]


def _hopper_figures() -> dict[str, Figure]:
    """The Sparse Hopper figures (run by name, not by ``reproduce all``)."""
    return {
        "hopper": Figure(
            "hopper",
            "Sparse Hopper, fair protocol: HT-SPG's Algorithm 1 and its + baseline, + adam, "
            "+ γ and + constant guidance variants (Cauchy and Gaussian, converged BC warm "
            "start + guidance, σ and η tuned per family), HT-SPG without demonstrations, and "
            "LOGO with the same demonstrations",
            tuple(_hopper_entries()),
            comparisons=HOPPER_PAIRS,
            quick_seeds=HOPPER_QUICK_SEEDS,
        ),
        "hopper-snapshots": Figure(
            "hopper-snapshots",
            "Sparse Hopper snapshots: HT-SPG's Algorithm 1 with a Cauchy and a Gaussian policy "
            "(converged BC warm start + guidance, each family's tuned σ and η), evaluated at "
            "iteration 400",
            tuple(_snapshot_entries()),
            comparisons=(HOPPER_FAMILY_PAIR,),
            quick_seeds=HOPPER_QUICK_SEEDS,
        ),
        "hopper-long": Figure(
            "hopper-long",
            "Sparse Hopper at a tenth of LOGO's budget: HT-SPG's Algorithm 1 (Cauchy and "
            "Gaussian, converged BC warm start + guidance, each family's tuned σ and η) and "
            "LOGO (Gaussian) with the same demonstrations, 3·10⁶ steps a seed",
            tuple(_hopper_long_entries()),
            comparisons=HOPPER_LONG_PAIRS,
            quick_seeds=HOPPER_QUICK_SEEDS,
        ),
        "hopper-heavy-tailed": Figure(
            "hopper-heavy-tailed",
            "Heavy tails inside the learners that learn the robot: LOGO with demonstrations "
            "and TRPO from scratch, each with a Gaussian, a Cauchy and a Student-t policy, on "
            "Sparse Hopper",
            tuple(_heavy_tailed_entries()),
            comparisons=HEAVY_TAILED_PAIRS,
        ),
    }


def _base_figures() -> dict[str, Figure]:
    return {
        "headline": Figure(
            "headline",
            "HT-SPG (Cauchy) vs RPG (Gaussian) on 1D Mario and Pathological Mountain Car",
            (
                Entry("mario", "htspg", "cauchy"),
                Entry("mario", "rpg", "gaussian"),
                Entry("pmc", "htspg", "cauchy"),
                Entry("pmc", "rpg", "gaussian"),
            ),
        ),
        "parametrization": Figure(
            "parametrization",
            "Importance of policy parametrization: HT-SPG on 1D Mario with seven families "
            "at three scales σ",
            tuple(_parametrization_entries()),
        ),
        "sparse-1d": Figure(
            "sparse-1d",
            "Proof of concept: HT-SPG vs RPG (Gaussian, Cauchy) and STORM-PG on the sparse 1-D "
            "tasks, plus HT-SPG with independent batches",
            tuple(e for env in ("mario", "pmc", "pendulum") for e in _sparse_entries(env)),
        ),
        "pendulum-long": Figure(
            "pendulum-long",
            "Sparse Pendulum at 10× the budget: sparse-1d's panel and tuned values, 10⁷ steps",
            tuple(_sparse_entries("pendulum")),
        ),
        **_hopper_figures(),
        "beyond-paper": Figure(
            "beyond-paper",
            "Beyond the paper's toys: heavy-tailed PPO and SAC (SB3 defaults) vs their "
            "Gaussian policies on Gymnasium's MountainCarContinuous-v0, Sparse Pendulum and "
            "Pathological Mountain Car, with HT-SPG and RPG (Cauchy) and rl-zoo3's tuned PPO "
            "and SAC",
            tuple(_beyond_entries()),
            comparisons=BEYOND_PAIRS,
            quick_seeds=BEYOND_QUICK_SEEDS,
        ),
        "peers-heavy-tailed": Figure(
            "peers-heavy-tailed",
            "Heavy tails for a strong peer: SB3 PPO with its Gaussian policy vs htspg's Cauchy "
            "and Student-t policies on the sparse 1-D tasks, with HT-SPG (Cauchy) for reference",
            tuple(_peers_heavy_tailed_entries()),
        ),
    }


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
        for algo in PEERS:
            peers.append(Entry(env, algo, "gaussian", dict(shared), label=PEER_LABELS[algo]))
    if not peers:
        return fig
    return replace(
        fig,
        entries=(*fig.entries, *peers),
        description=fig.description + ", with SB3 PPO and SAC peers",
    )


#: what ``reproduce all`` runs: the 1-D figures (the Hopper ones are run by name)
FIGURE_NAMES = ("parametrization", "sparse-1d")
#: figures that take no tuned values of their own: the headline runs the defaults, and
#: ``peers-heavy-tailed`` runs SB3's defaults beside HT-SPG with ``sparse-1d``'s tuned values
UNTUNED_FIGURES = ("headline", "peers-heavy-tailed")


def tuning_candidates(
    entry: Entry, figure_name: str = "", stage: int = 0, winner: dict[str, Any] | None = None
) -> list[dict[str, Any]]:
    """The candidate settings of an entry at a stage of its figure's tuning (none: the
    search is over). Stage 0 of most figures is the only one: six candidates of the step
    size, and β or α where it has one; for TRPO and LOGO (no step size), three initial
    scales σ0. An HT-SPG entry of a :data:`SCALE_THEN_STEP` figure is searched in two
    stages, :func:`scale_then_step`, the second around ``winner``, the best so far."""
    after = TUNED_AFTER.get(figure_name, {}).get(entry_key(entry))
    if after is not None:
        return [] if stage else [dict(c) for c in after.candidates]
    if figure_name in SCALE_THEN_STEP and entry.algo == "htspg":
        return scale_then_step(stage, winner)
    if stage:
        return []
    # the task's untuned default: tuning must not start from its own earlier result
    untuned = defaults_for(entry.env, entry.algo, entry.policy, tuned=False)
    if entry.algo in ("trpo", "logo"):
        # the trust region bounds the KL of a step whatever the family: what each family
        # needs of its own is the scale it starts exploring from
        return [{"sigma": sigma} for sigma in HEAVY_TAILED_SIGMAS]
    lr = entry.overrides.get("lr") or untuned["lr"]
    if entry.algo in ("htspg", "momentum"):
        return [{"lr": lr * m, "beta": b} for b in (0.2, 0.5) for m in (1 / 3, 1, 3)]
    if entry.algo == "storm-pg":
        return [{"lr": lr * m, "alpha": a} for a in (0.5, 0.9) for m in (1 / 3, 1, 3)]

    return [{"lr": lr * m} for m in (1 / 10, 1 / 3, 1, 3, 10, 30)]


def tuned_entries(fig: Figure) -> list[Entry]:
    """The entries of ``fig`` that ``htspg tune`` tunes: all but the SB3 peers (SB3's or
    rl-zoo3's settings) and the figure's :data:`NOT_TUNED` ones."""
    skipped = NOT_TUNED.get(fig.name, {})
    return [e for e in fig.entries if e.algo not in PEERS and entry_key(e) not in skipped]


def tuned_overrides(
    figure_name: str, key: str, chosen: dict[str, dict[str, Any]]
) -> dict[str, Any]:
    """The tuned values that entry ``key`` of a figure runs with, from ``chosen`` (the
    ``entries`` of its stored tuning): its own; for a :data:`NOT_TUNED` entry those it takes
    from another entry (none when it keeps its own settings); for a :data:`TUNED_AFTER` one
    its source's named values, then its own."""
    source_name = tuned_source(figure_name)
    shared = NOT_TUNED.get(source_name, {})
    if key in shared:
        taken = shared[key]
        return {} if taken is None else _values_of(chosen, *taken)
    own = dict(chosen.get(key, {}).get("chosen", {}))
    return {**inherited_values(source_name, key, chosen), **own}


def _values_of(
    chosen: dict[str, dict[str, Any]], source: str, names: tuple[str, ...]
) -> dict[str, Any]:
    """The values ``names`` of entry ``source``'s winner in ``chosen`` (none while it has none)."""
    values = chosen.get(source, {}).get("chosen", {})
    return {k: v for k, v in values.items() if k in names}


def inherited_values(
    figure_name: str, key: str, chosen: dict[str, dict[str, Any]]
) -> dict[str, Any]:
    """The values a :data:`TUNED_AFTER` entry ``key`` takes from its source entry's record in
    ``chosen`` (none for any other entry, or while its source has no winner)."""
    after = TUNED_AFTER.get(figure_name, {}).get(key)
    return {} if after is None else _values_of(chosen, after.source, after.names)


def missing_source(figure_name: str, key: str, chosen: dict[str, dict[str, Any]]) -> str | None:
    """The source of a :data:`TUNED_AFTER` entry ``key`` while it has no winner in ``chosen``
    (None for any other entry, or once its source has one)."""
    after = TUNED_AFTER.get(figure_name, {}).get(key)
    if after is None or "chosen" in chosen.get(after.source, {}):
        return None
    return after.source


def tuning_rounds(figure_name: str, keys: list[str]) -> list[list[str]]:
    """``keys`` (tuned entries of a figure) in the order their searches run: first those of
    their own, then the :data:`TUNED_AFTER` ones, which build on the first round's winners."""
    after = TUNED_AFTER.get(figure_name, {})
    rounds = [[k for k in keys if k not in after], [k for k in keys if k in after]]
    return [r for r in rounds if r]


def figure(name: str, quick: bool = False, tuned: bool = True, tuning: bool = False) -> Figure:
    """A figure with its budgets and, where stored, its tuned hyperparameters applied
    (``tuning``: the budget its tuning runs with, :func:`budget_overrides`)."""
    from htspg.errors import choice_error

    figures = _base_figures()
    if name not in figures:
        raise choice_error("figure", name, [*figures, "all"])
    fig = figures[name]
    chosen = load_tuned(tuned_source(name)).get("entries", {}) if tuned else {}
    entries = []
    for e in fig.entries:
        overrides = {**e.overrides, **budget_overrides(e.env, quick, name, tuning)}
        if name == "beyond-paper":
            overrides = {**e.overrides, **beyond_budget(e, quick)}
        if name == "headline":
            overrides = dict(e.overrides)  # the headline figure runs the plain defaults
        if name == "hopper-snapshots":
            overrides = {**e.overrides, **snapshot_overrides(quick)}
        overrides.update(tuned_overrides(name, entry_key(e), chosen))
        entries.append(replace(e, overrides=overrides))
    suffix = ""
    if quick and name != "headline":
        factor = quick_factor(fig.entries[0].env, name)
        shares = {0.25: "a quarter", 0.1: "a tenth", 0.05: "a twentieth", 0.025: "a fortieth"}
        share = shares.get(factor, f"{factor:g}")
        suffix = f" (quick: {share} of the step budget)"
        if fig.quick_seeds:
            suffix = f" (quick: {share} of the step budget, {fig.quick_seeds} seeds by default)"
    if quick and name == "hopper-snapshots":
        suffix = (
            f" (quick: {SNAPSHOT_QUICK_ITERATIONS} iterations, not 400, {fig.quick_seeds} seeds "
            "by default)"
        )
    return replace(fig, entries=tuple(entries), description=fig.description + suffix)


def figure_descriptions() -> dict[str, str]:
    """Name → one-line description, for ``htspg list``."""
    return {name: fig.description for name, fig in _base_figures().items()}
