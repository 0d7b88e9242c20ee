"""A figure as data: its curves (:class:`Entry`), and the protocol it runs them under — the
seeds, the step budget at full size, in its ``--quick`` version and in its tuning
(:class:`StepBudget`, :class:`IterationBudget`), how ``htspg tune`` chooses its
hyperparameters (:class:`Tuning`), and the reports it adds. Nothing anywhere asks a figure's
name what to do: a figure says it here. The paper's figures are the values of
:mod:`htspg.figures.catalog`; :mod:`htspg.figures.reproduce` runs them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal, NamedTuple, Protocol

from htspg.envs import TASKS
from htspg.errors import HtspgError
from htspg.runs.config import defaults_for
from htspg.runs.defaults import ITERATION_CAP, budget_values
from htspg.runs.learners import PEERS

#: the seeds a figure reports, and the seeds its tuning runs on (never reported)
REPORT_SEEDS = tuple(range(10))
TUNING_SEEDS = tuple(range(100, 105))
#: evaluations of a run tuned by iterations: only the final one scores, so few
TUNING_EVALUATIONS = 4
#: what a tuning ranks its candidates by, then breaks ties with (summary keys, the mean over
#: the tuning seeds)
DEFAULT_TUNING_SCORE = ("final_success_rate", "final_mean_return")
#: the initial scales σ0 tried for TRPO and LOGO, which have no step size (log σ is learned
#: from there); LOGO's own σ0 = 1 first, so that where all candidates score alike (no sparse
#: reward at all) LOGO's default is kept
TRUST_REGION_SIGMAS = (1.0, 0.3, 0.1)
#: a figure at its full size, in its ``--quick`` version, or as its tuning runs it
Size = Literal["full", "quick", "tuning"]
SHARE_WORDS = {
    0.5: "half",
    0.25: "a quarter",
    0.1: "a tenth",
    0.05: "a twentieth",
    0.025: "a fortieth",
}
ALGO_LABELS = {"htspg": "HT-SPG", "rpg": "RPG", "momentum": "Momentum", "storm-pg": "STORM-PG"}


def share_words(share: float) -> str:
    """A share of a budget in words: ``a quarter``; an unnamed one as a number."""
    return SHARE_WORDS.get(share, f"{share:g}")


def step_budget(steps: int, evaluations: int) -> dict[str, int]:
    """The budget of an entry that ends after ``steps`` environment steps (the iterations
    uncapped), evaluated ``evaluations`` times along the way."""
    return {
        "max_env_steps": steps,
        "iterations": ITERATION_CAP,
        "eval_every_steps": steps // evaluations,
    }


@dataclass(frozen=True)
class Entry:
    """One curve of a figure: a configuration trained on every seed of the figure."""

    env: str
    algo: str
    policy: str
    overrides: dict[str, Any] = field(default_factory=dict)
    label: str = ""
    panel: str = ""  # the panel the curve goes into; default the task's

    def display(self) -> str:
        """The legend label, e.g. ``HT-SPG (Cauchy)``."""
        return self.label or f"{ALGO_LABELS.get(self.algo, self.algo)} ({self.policy.capitalize()})"


def entry_key(entry: Entry) -> str:
    """A stable name for an entry: ``<env>/<algo>-<policy>[-<tag>]``."""
    tag = entry.overrides.get("tag", "")
    return f"{entry.env}/{entry.algo}-{entry.policy}" + (f"-{tag}" if tag else "")


class Budget(Protocol):
    """How long each entry of a figure trains, at each :data:`Size`."""

    def overrides(self, entry: Entry, size: Size) -> dict[str, Any]:
        """The run-level values that set ``entry``'s budget and evaluations at ``size``."""
        ...

    def words(self, env: str, size: Size) -> str:
        """That budget in words (empty where ``size`` changes nothing)."""
        ...


@dataclass(frozen=True)
class StepBudget:
    """Every entry trains ``factor`` times its task's step budget per seed
    (``BatchedTask.budget``), with an iteration cap it never reaches and evaluations spaced
    by steps: the same environment steps for every curve of a panel."""

    factor: float = 1.0
    """the multiple of the task's budget the figure runs"""
    quick: float | None = None
    """the share of it that ``--quick`` runs (None: the task's ``quick_factor``)"""
    evaluations: int | None = None
    """evaluations per run (None: the usual 40, ``EVALUATIONS_PER_RUN``)"""
    tuning: float | None = None
    """the share of it that the tuning runs (None: the ``--quick`` share)"""
    tuning_iterations: int = 0
    """tune with this many iterations per seed instead of a share of the steps"""

    def share(self, env: str, size: Size) -> float:
        """The share of the figure's budget that ``env``'s entries run at ``size``."""
        quick = TASKS[env].quick_factor if self.quick is None else self.quick
        if size == "full":
            return 1.0
        return quick if size == "quick" or self.tuning is None else self.tuning

    def task_values(self, env: str, size: Size) -> dict[str, Any]:
        """The budget of a task at ``size``: its steps, the iteration cap, evaluations."""
        if size == "tuning" and self.tuning_iterations:
            iterations = self.tuning_iterations
            return {
                "iterations": iterations,
                "max_env_steps": 0,
                "eval_every": iterations // TUNING_EVALUATIONS,
                "eval_every_steps": 0,
            }
        values = budget_values(TASKS[env], self.share(env, size) * self.factor)
        if self.evaluations:
            values["eval_every_steps"] = values["max_env_steps"] // self.evaluations
        return values

    def overrides(self, entry: Entry, size: Size) -> dict[str, Any]:
        """:meth:`task_values` of the entry's task."""
        return self.task_values(entry.env, size)

    def words(self, env: str, size: Size) -> str:
        """``a quarter of the step budget``, ``200 iterations per seed``, ..."""
        if size == "tuning" and self.tuning_iterations:
            return f"{self.tuning_iterations} iterations per seed"
        share = self.share(env, size)
        if size == "tuning":
            whole = "the figure's environment-step budget per seed"
            return whole if share == 1.0 else f"{share_words(share)} of {whole}"
        return "" if size == "full" else f"{share_words(share)} of the step budget"


@dataclass(frozen=True)
class IterationBudget:
    """Every entry trains a number of iterations (its task's step budget left as it is),
    with evaluations every ``iterations // evaluations``."""

    iterations: int
    quick: int
    """the iterations of the ``--quick`` version"""
    evaluations: int

    def overrides(self, entry: Entry, size: Size) -> dict[str, Any]:
        """``iterations`` and ``eval_every`` at ``size`` (the tuning: the full number)."""
        iterations = self.quick if size == "quick" else self.iterations
        return {"iterations": iterations, "eval_every": iterations // self.evaluations}

    def words(self, env: str, size: Size) -> str:
        """``40 iterations, not 400`` for ``--quick``."""
        if size == "quick":
            return f"{self.quick} iterations, not {self.iterations}"
        return f"{self.iterations} iterations per seed" if size == "tuning" else ""


@dataclass(frozen=True)
class DefaultBudget:
    """Every entry trains with its task's defaults at every size (those of a task that names
    a figure include that figure's full step budget)."""

    def overrides(self, entry: Entry, size: Size) -> dict[str, Any]:
        """Nothing: the defaults decide."""
        return {}

    def words(self, env: str, size: Size) -> str:
        """Nothing: ``--quick`` changes nothing."""
        return ""


class TunedAfter(NamedTuple):
    """An entry tuned on top of another entry's winner."""

    source: str
    """the entry whose search runs first"""
    names: tuple[str, ...]
    """the values taken from its winner"""
    candidates: tuple[dict[str, Any], ...]
    """the entry's own candidates, one stage"""


#: a search: the candidates of an entry at a stage (none: the search is over), given the
#: best so far (None at stage 0)
Search = Callable[[Entry, int, "dict[str, Any] | None"], list[dict[str, Any]]]
#: an entry key's source of tuned values when it is not tuned itself: (the entry whose
#: winner it runs with, which of its values), or None (its own settings)
Borrowed = tuple[str, tuple[str, ...]] | None


def step_size_search(
    entry: Entry, stage: int, winner: dict[str, Any] | None
) -> list[dict[str, Any]]:
    """One stage of six candidates: the step size times {1/3, 1, 3} with β ∈ {0.2, 0.5}
    (HT-SPG, momentum) or α ∈ {0.5, 0.9} (STORM-PG), else times {1/10, 1/3, 1, 3, 10, 30};
    for TRPO and LOGO, which have none, three initial scales :data:`TRUST_REGION_SIGMAS`."""
    if stage:
        return []
    if entry.algo in ("trpo", "logo"):
        # the trust region bounds the KL of a step whatever the family: what each family
        # needs of its own is the scale it starts exploring from
        return [{"sigma": sigma} for sigma in TRUST_REGION_SIGMAS]
    # the task's untuned default: tuning must not start from its own earlier result
    untuned = defaults_for(entry.env, entry.algo, entry.policy, tuned=False)
    lr = entry.overrides.get("lr") or untuned["lr"]
    if entry.algo in ("htspg", "momentum"):
        return [{"lr": lr * m, "beta": b} for b in (0.2, 0.5) for m in (1 / 3, 1, 3)]
    if entry.algo == "storm-pg":
        return [{"lr": lr * m, "alpha": a} for a in (0.5, 0.9) for m in (1 / 3, 1, 3)]
    return [{"lr": lr * m} for m in (1 / 10, 1 / 3, 1, 3, 10, 30)]


def _values_of(
    chosen: dict[str, dict[str, Any]], source: str, names: tuple[str, ...]
) -> dict[str, Any]:
    """The values ``names`` of entry ``source``'s winner in ``chosen`` (none while it has none)."""
    values = chosen.get(source, {}).get("chosen", {})
    return {k: v for k, v in values.items() if k in names}


@dataclass(frozen=True)
class Tuning:
    """How ``htspg tune`` chooses a figure's hyperparameters on :data:`TUNING_SEEDS`: every
    entry but the SB3 peers and :attr:`not_tuned` gets the same number of candidates at the
    same budget (the figure's budget at size ``tuning``), the best by :attr:`score` wins."""

    score: tuple[str, str] = DEFAULT_TUNING_SCORE
    """the summary key a candidate is ranked by, then the one breaking ties"""
    not_tuned: Mapping[str, Borrowed] = field(default_factory=dict)
    """entry key → whose tuned values it runs with (:data:`Borrowed`)"""
    after: Mapping[str, TunedAfter] = field(default_factory=dict)
    """entry key → the entry it is tuned after, on top of its winner"""
    searches: Mapping[str, Search] = field(default_factory=dict)
    """algorithm → its search (the rest: :func:`step_size_search`)"""

    def tuned(self, entries: tuple[Entry, ...]) -> list[Entry]:
        """The entries that are tuned: all but the SB3 peers (SB3's or rl-zoo3's settings)
        and :attr:`not_tuned`."""
        return [e for e in entries if e.algo not in PEERS and entry_key(e) not in self.not_tuned]

    def candidates(
        self, entry: Entry, stage: int = 0, winner: dict[str, Any] | None = None
    ) -> list[dict[str, Any]]:
        """The candidate settings of an entry at a stage of the search (none: it is over)."""
        after = self.after.get(entry_key(entry))
        if after is not None:
            return [] if stage else [dict(c) for c in after.candidates]
        return self.searches.get(entry.algo, step_size_search)(entry, stage, winner)

    def values_for(self, key: str, chosen: dict[str, dict[str, Any]]) -> dict[str, Any]:
        """The tuned values entry ``key`` runs with, from ``chosen`` (the ``entries`` of the
        stored tuning): its own; a :attr:`not_tuned` entry's borrowed ones (none when it
        keeps its own settings); an :attr:`after` entry's source's named values, then its own."""
        if key in self.not_tuned:
            borrowed = self.not_tuned[key]
            return {} if borrowed is None else _values_of(chosen, *borrowed)
        own = dict(chosen.get(key, {}).get("chosen", {}))
        return {**self.inherited(key, chosen), **own}

    def inherited(self, key: str, chosen: dict[str, dict[str, Any]]) -> dict[str, Any]:
        """The values an :attr:`after` entry ``key`` takes from its source's record in
        ``chosen`` (none for any other entry, or while its source has no winner)."""
        after = self.after.get(key)
        return {} if after is None else _values_of(chosen, after.source, after.names)

    def missing_source(self, key: str, chosen: dict[str, dict[str, Any]]) -> str | None:
        """The source of an :attr:`after` entry ``key`` while it has no winner in ``chosen``
        (None for any other entry, or once its source has one)."""
        after = self.after.get(key)
        if after is None or "chosen" in chosen.get(after.source, {}):
            return None
        return after.source

    def rounds(self, keys: list[str]) -> list[list[str]]:
        """``keys`` in the order their searches run: first those of their own, then the
        :attr:`after` ones, which build on the first round's winners."""
        rounds = [[k for k in keys if k not in self.after], [k for k in keys if k in self.after]]
        return [r for r in rounds if r]


#: an extra output of a whole figure: given the figure, its output folder and its
#: ``results.json`` so far, it writes its files and returns what they show (stored in
#: ``results.json`` under the output's name)
Output = Callable[["Figure", Path, dict[str, Any]], dict[str, Any]]
#: an extra output of a figure with evaluation metrics (Sparse Hopper): given the output
#: folder, the figure's name and its configuration folders by label, it writes its files and
#: returns what they show, for the task's part of ``results.json``
Report = Callable[[Path, str, dict[str, Path]], dict[str, Any]]


@dataclass(frozen=True)
class Figure:
    """A figure: its entries and the protocol they run under."""

    name: str
    description: str
    entries: tuple[Entry, ...]
    seeds: tuple[int, ...] = REPORT_SEEDS
    threshold: float = 0.9
    #: pairs of entry keys ``<env>/<algo>-<policy>[-<tag>]`` (X, Y) whose probability of
    #: improvement P(X > Y) the figure's table adds (:mod:`htspg.figures.comparisons`)
    comparisons: tuple[tuple[str, str], ...] = ()
    #: the seeds (0..N-1) its ``--quick`` version runs when ``--seeds`` is not given (0: 10)
    quick_seeds: int = 0
    #: each entry's budget at full size, in ``--quick`` and in the tuning
    budget: Budget = field(default_factory=StepBudget)
    #: how its entries are tuned; None: it takes no tuned values
    tuning: Tuning | None = field(default_factory=Tuning)
    #: the figure whose tuned values (and tuning protocol) it runs with instead of a tuning
    #: of its own (its ``tuning`` is then not used)
    tuned_from: str = ""
    #: whether ``htspg reproduce all`` runs it
    in_all: bool = False
    #: what it writes beside the curves of a task with evaluation metrics
    reports: tuple[Report, ...] = ()
    #: what it writes from its whole ``results.json``, by name (the exploration map's
    #: heatmaps and aggregate over tasks)
    outputs: Mapping[str, Output] = field(default_factory=dict)

    def only_tasks(self, tasks: Sequence[str]) -> Figure:
        """The figure restricted to the entries of ``tasks`` (and the comparisons among them):
        a part of it to run on its own, into the same run folders."""
        unknown = sorted(set(tasks) - {e.env for e in self.entries})
        if unknown:
            known = sorted({e.env for e in self.entries})
            raise HtspgError(
                f"figure {self.name!r} has no task {', '.join(unknown)}; its tasks: "
                f"{', '.join(known)}"
            )
        entries = tuple(e for e in self.entries if e.env in tasks)
        keys = {entry_key(e) for e in entries}
        pairs = tuple(p for p in self.comparisons if set(p) <= keys)
        return replace(self, entries=entries, comparisons=pairs)

    @property
    def tuned_source(self) -> str:
        """The figure whose stored tuning it applies ("" when it applies none)."""
        return self.tuned_from or (self.name if self.tuning is not None else "")
