"""The Sparse Hopper figures: the fair protocol (``hopper``: HT-SPG's Algorithm 1 with the
converged behaviour-cloning warm start and guidance, its labelled variants, and LOGO), its
snapshots at iteration 400, its long run at a tenth of LOGO's budget, and heavy tails inside
TRPO and LOGO (``hopper-heavy-tailed``). Run by name, not by ``reproduce all``.
"""

from __future__ import annotations

from typing import Any

from htspg.figures.catalog.labels import FAMILY_LABELS
from htspg.figures.figure import (
    Borrowed,
    Entry,
    Figure,
    IterationBudget,
    StepBudget,
    TunedAfter,
    Tuning,
)
from htspg.figures.replays import frames_of_extremes, snapshot_outputs

#: the seeds of ``hopper --quick`` (and its snapshots and long run) by default: each
#: warm-started seed fits its BC to convergence first (70–170 s of a core a fit and family),
#: so 3 seeds took 11 min 48 s of this 2-core machine on 2026-12-22, over the 10 a quick
#: figure should take
HOPPER_QUICK_SEEDS = 2
#: ``hopper-snapshots`` trains for a number of iterations (the paper's 400), not steps
SNAPSHOT_ITERATIONS = 400
SNAPSHOT_QUICK_ITERATIONS = 40
#: HT-SPG on Sparse Hopper: a policy around an MLP 64-64, B = 16; σ and η here are the
#: untuned starting values, which ``htspg tune hopper`` replaces per family. Fewer evaluation
#: episodes than the 1-D tasks': a Hopper episode may last 1000 steps.
HOPPER_HTSPG = {"sigma": 0.1, "lr": 1e-6, "eval_episodes": 5, "final_eval_episodes": 20}
#: the demonstrations under the fair protocol: behaviour cloning to convergence —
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
#: (an audit of the training batches: 53% earn nothing); 0.995 doubles it to 398.5
HOPPER_LONG_GAMMA = 0.995
#: the labelled variants of Algorithm 1 in ``hopper``: tag → (what each adds, its label).
#: Each changes one thing and runs its family's tuned σ (and, but for + adam, its η):
#: a state-value baseline (§3), Adam on the tracked direction, a longer horizon, and the
#: guidance weight held at a tuned value (:data:`HOPPER_TUNED_AFTER`) rather than decayed
#: from w_0 by LOGO's rule on noisy returns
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


def hopper_entries() -> list[Entry]:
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


#: the entries ``htspg tune hopper`` leaves alone: entry key → (the entry whose tuned
#: values it runs with, which of them), or None (its own settings). Each variant
#: runs its family's Algorithm 1 σ (and its η, so that the variant's option is the only
#: change — but + adam, whose step size is in other units); + constant guidance is tuned
#: on top of it instead (:data:`HOPPER_TUNED_AFTER`); the run without demonstrations the
#: Cauchy's; LOGO its own settings
HOPPER_NOT_TUNED: dict[str, Borrowed] = {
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
#: the guidance weights ``htspg tune hopper`` tries for + constant guidance (a tuned weight
#: that does not decay on noise alone): at LOGO's w_0 = 0.1
#: the term pays 0.1 × (−log D ≈ 0.69) ≈ 0.07 a step beside the sparse reward's 1, so the grid
#: rises from w_0 by about √10 a step to a term of ≈ 2 a step, above the sparse reward
HOPPER_GUIDANCE_WEIGHTS = (0.1, 0.3, 1.0, 3.0)


#: the entries of ``hopper`` tuned after another entry's search, on top of its chosen values:
#: entry key → its source, the values it takes and its candidates. + constant guidance's
#: weight, at its family's Algorithm 1 σ and η (the weight the only change), the
#: same four candidates and 200 iterations for both families
HOPPER_TUNED_AFTER: dict[str, TunedAfter] = {
    _hopper_key(family, "constant-guidance"): TunedAfter(
        _hopper_key(family, HOPPER_ALGORITHM_1),
        ("sigma", "learn_sigma", "lr"),
        tuple({"guidance": w} for w in HOPPER_GUIDANCE_WEIGHTS),
    )
    for family in HOPPER_FAMILIES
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
#: ``htspg tune hopper``'s search for each family's Algorithm 1, in two stages:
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


def heavy_tailed_entries() -> list[Entry]:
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


def snapshot_entries() -> list[Entry]:
    """``hopper``'s Algorithm 1 of each family: the same entries (and tuned values)."""
    return [hopper_algorithm_1(family) for family in HOPPER_FAMILIES]


#: ``hopper-long``'s comparisons: the two families' Algorithm 1 against each other and each
#: against LOGO
HOPPER_LONG_PAIRS = (
    HOPPER_FAMILY_PAIR,
    *(
        (_hopper_key(family, HOPPER_ALGORITHM_1), "hopper/logo-gaussian")
        for family in HOPPER_FAMILIES
    ),
)


def hopper_long_entries() -> list[Entry]:
    """``hopper``'s Algorithm 1 of each family and its LOGO (Gaussian): the same entries and
    tuned values, at three times Hopper's budget."""
    logo = Entry("hopper", "logo", "gaussian", dict(HOPPER_LOGO), "LOGO (Gaussian)")
    return [*snapshot_entries(), logo]


def hopper_search(entry: Entry, stage: int, winner: dict[str, Any] | None) -> list[dict[str, Any]]:
    """``hopper``'s search for an HT-SPG entry: :func:`scale_then_step`."""
    return scale_then_step(stage, winner)


#: ``htspg tune hopper``: Algorithm 1 of each family scale first, then step size, 200
#: iterations per candidate (more than the ≈ 80 that the figure's 5·10⁵ steps hold, so that a
#: step size that erodes the warm start slowly is seen to); ranked by the sparse return first,
#: since every warm-started candidate reaches 2.0 past its start in almost every episode, so
#: success cannot tell them apart
HOPPER_TUNING = Tuning(
    score=("final_mean_return", "final_success_rate"),
    not_tuned=HOPPER_NOT_TUNED,
    after=HOPPER_TUNED_AFTER,
    searches={"htspg": hopper_search},
)


def figures() -> tuple[Figure, ...]:
    """``hopper``, ``hopper-snapshots``, ``hopper-long`` and ``hopper-heavy-tailed``."""
    return (
        Figure(
            "hopper",
            "Sparse Hopper, fair protocol: HT-SPG's Algorithm 1 and its + baseline, + adam, "
            "+ γ and + constant guidance variants (Cauchy and Gaussian, converged BC warm "
            "start + guidance, σ and η tuned per family), HT-SPG without demonstrations, and "
            "LOGO with the same demonstrations",
            tuple(hopper_entries()),
            comparisons=HOPPER_PAIRS,
            quick_seeds=HOPPER_QUICK_SEEDS,
            # half of Hopper's 10⁶ steps, where LOGO has begun to succeed; with its tuning
            # and the snapshots within about 3 hours of 2 cores (docs/results.md, "Wall time
            # on this machine"); 10 evaluations: a Hopper evaluation plays up to 1000-step
            # episodes in both modes, and 40 in 80 runs would cost more than an entry's
            # training
            budget=StepBudget(factor=0.5, evaluations=10, tuning_iterations=200),
            tuning=HOPPER_TUNING,
        ),
        Figure(
            "hopper-snapshots",
            "Sparse Hopper snapshots: HT-SPG's Algorithm 1 with a Cauchy and a Gaussian policy "
            "(converged BC warm start + guidance, each family's tuned σ and η), evaluated at "
            "iteration 400",
            tuple(snapshot_entries()),
            comparisons=(HOPPER_FAMILY_PAIR,),
            quick_seeds=HOPPER_QUICK_SEEDS,
            budget=IterationBudget(SNAPSHOT_ITERATIONS, SNAPSHOT_QUICK_ITERATIONS, evaluations=20),
            tuned_from="hopper",
            reports=(snapshot_outputs,),
        ),
        Figure(
            "hopper-long",
            "Sparse Hopper at a tenth of LOGO's budget: HT-SPG's Algorithm 1 (Cauchy and "
            "Gaussian, converged BC warm start + guidance, each family's tuned σ and η) and "
            "LOGO (Gaussian) with the same demonstrations, 3·10⁶ steps a seed",
            tuple(hopper_long_entries()),
            comparisons=HOPPER_LONG_PAIRS,
            quick_seeds=HOPPER_QUICK_SEEDS,
            # three times Hopper's 10⁶ steps (a tenth of LOGO's own 3·10⁷), an evaluation
            # every 10⁵ steps
            budget=StepBudget(factor=3.0, evaluations=30),
            tuned_from="hopper",
        ),
        Figure(
            "hopper-heavy-tailed",
            "Heavy tails inside the learners that learn the robot: LOGO with demonstrations "
            "and TRPO from scratch, each with a Gaussian, a Cauchy and a Student-t policy, on "
            "Sparse Hopper",
            tuple(heavy_tailed_entries()),
            comparisons=HEAVY_TAILED_PAIRS,
            # half of Hopper's 10⁶ steps, so that 60 runs and their tuning fit in 2.5 hours
            # of 2 cores; tuned at half of that, three candidates: LOGO's success starts
            # after about 4·10⁵ steps, so a tenth would score every candidate at zero
            budget=StepBudget(factor=0.5, evaluations=20, tuning=0.5),
            reports=(frames_of_extremes,),
        ),
    )
