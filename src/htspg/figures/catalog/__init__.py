"""The paper's figures (``htspg reproduce NAME``), one module per family of figures, each
returning :class:`~htspg.figures.figure.Figure` values that carry their whole protocol:
:mod:`.one_d` (the 1-D tasks), :mod:`.hopper` (Sparse Hopper), :mod:`.beyond_paper`. A figure
of your own is added with :func:`register_figure` (docs/extending.md, recipe 4); a new
family of htspg's (exploration maps, say) is one more module here, listed in
:data:`FAMILIES`.

:func:`figure` gives a figure at a size — full, ``--quick`` or as its tuning runs it — with
its budgets and, where stored, its tuned hyperparameters applied.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

from htspg.errors import HtspgError, choice_error
from htspg.figures.catalog import beyond_paper, hopper, one_d
from htspg.figures.figure import Figure, Size, entry_key
from htspg.runs.defaults import load_tuned

#: the families of figures, in the order ``htspg list`` shows them: each a function
#: returning its figures (made at each call: a figure may read stored tuned values)
FAMILIES: list[Callable[[], tuple[Figure, ...]]] = [
    one_d.figures,
    hopper.figures,
    beyond_paper.figures,
]
#: figures registered at run time (:func:`register_figure`), by name
REGISTERED: dict[str, Figure] = {}


def register_figure(fig: Figure) -> None:
    """Add a figure of your own: ``htspg reproduce NAME`` runs it, ``htspg list`` shows it."""
    if fig.name in figures() or fig.name == "all":
        raise HtspgError(f"a figure named {fig.name!r} exists already")
    REGISTERED[fig.name] = fig


def _declared() -> dict[str, Figure]:
    return {fig.name: fig for family in FAMILIES for fig in family()}


def figures() -> dict[str, Figure]:
    """Every figure by name, as declared (no budget or tuned value applied yet)."""
    return {**_declared(), **REGISTERED}


def declared(name: str) -> Figure:
    """Figure ``name`` as declared; an unknown name is an error listing the known ones."""
    known = figures()
    if name not in known:
        raise choice_error("figure", name, [*known, "all"])
    return known[name]


def figure(name: str, quick: bool = False, tuned: bool = True, tuning: bool = False) -> Figure:
    """Figure ``name`` with its budgets for its size (``tuning``: as its tuning runs it,
    else ``quick`` or full) and, with ``tuned``, the tuned values stored for it applied."""
    fig = declared(name)
    size: Size = "tuning" if tuning else "quick" if quick else "full"
    source = declared(fig.tuned_from) if fig.tuned_from else fig
    chosen = load_tuned(source.name).get("entries", {}) if tuned and source.tuning else {}
    entries = []
    for e in fig.entries:
        overrides = {**e.overrides, **fig.budget.overrides(e, size)}
        if source.tuning is not None:
            overrides.update(source.tuning.values_for(entry_key(e), chosen))
        entries.append(replace(e, overrides=overrides))
    return replace(fig, entries=tuple(entries), description=fig.description + _suffix(fig, quick))


def _suffix(fig: Figure, quick: bool) -> str:
    """`` (quick: a quarter of the step budget, 2 seeds by default)``, or nothing."""
    words = fig.budget.words(fig.entries[0].env, "quick") if quick else ""
    if not words:
        return ""
    seeds = f", {fig.quick_seeds} seeds by default" if fig.quick_seeds else ""
    return f" (quick: {words}{seeds})"


def reproduce_all() -> list[str]:
    """What ``htspg reproduce all`` runs."""
    return [name for name, fig in figures().items() if fig.in_all]


def tunable() -> list[str]:
    """The figures ``htspg tune`` takes: those with a tuning of their own."""
    return [
        name for name, fig in figures().items() if fig.tuning is not None and not fig.tuned_from
    ]


def figure_descriptions() -> dict[str, str]:
    """Name → one-line description, for ``htspg list``."""
    return {name: fig.description for name, fig in figures().items()}
