"""The catalog in words: every list of figures that ``htspg reproduce --help``, ``htspg tune
--help`` and docs/design.md's table of figures show is made here, from the figures."""

from __future__ import annotations

from collections import Counter

from htspg.figures import catalog
from htspg.figures.figure import Figure
from htspg.runs.learners import PEERS

#: what a ``--quick`` share is said as in a list, after the default
STEP_BUDGET = " of the step budget"


def _names(names: list[str]) -> str:
    """``a``, ``a and b``, ``a, b and c``."""
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def needs(fig: Figure) -> str:
    """The optional extras a figure needs, in words (empty: none)."""
    extras = sorted({PEERS[e.algo].extra for e in fig.entries if e.algo in PEERS})
    if not extras:
        return ""
    zoo = any(e.overrides.get("zoo") for e in fig.entries)
    listed = _names([f"htspg[{extra}]" for extra in extras])
    return f"needs {listed}" + (" and, for its rl-zoo3 rows, htspg[zoo]" if zoo else "")


def figure_choices() -> str:
    """The figures ``htspg reproduce`` takes, with what they need, and ``all``."""
    names = [f"{n} ({needs(f)})" if needs(f) else n for n, f in catalog.figures().items()]
    return ", ".join(names) + f" or all ({_names(catalog.reproduce_all())})"


def quick_words(fig: Figure) -> str:
    """What ``--quick`` runs of a figure: ``a quarter of the step budget``, ..."""
    return fig.budget.words(fig.entries[0].env, "quick") or "the full defaults, unchanged"


def quick_help() -> str:
    """The most common ``--quick`` size, then the figures that take another."""
    sizes = {name: quick_words(fig) for name, fig in catalog.figures().items()}
    default = Counter(sizes.values()).most_common(1)[0][0]
    others: dict[str, list[str]] = {}
    for name, words in sizes.items():
        if words != default:
            others.setdefault(words.removesuffix(STEP_BUDGET), []).append(name)
    rest = "; ".join(f"{_names(names)}: {words}" for words, names in others.items())
    return default + (f" ({rest})" if rest else "")


def quick_seeds_help() -> str:
    """The seeds ``--quick`` runs by default, where a figure takes fewer than 10."""
    fewer: dict[int, list[str]] = {}
    for name, fig in catalog.figures().items():
        if fig.quick_seeds:
            fewer.setdefault(fig.quick_seeds, []).append(name)
    rest = "; ".join(f"{_names(names)}: {n}" for n, names in fewer.items())
    return "default 10" + (f"; with --quick, {rest}" if rest else "")


def tune_choices() -> str:
    """The figures ``htspg tune`` takes."""
    return _names(catalog.tunable())


def tuning_words(fig: Figure) -> str:
    """How a figure is tuned, in words."""
    if fig.tuned_from:
        return f"runs {fig.tuned_from}'s tuned values"
    if fig.tuning is None:
        return "not tuned"
    return fig.budget.words(fig.entries[0].env, "tuning")


def figure_table() -> str:
    """docs/design.md's table of the figures: name, ``--quick``, seeds, tuning, extras."""
    rows = [
        "| figure | `--quick` | seeds (`--quick`) | tuning budget | in `all` | needs |",
        "|---|---|---|---|---|---|",
    ]
    for name, fig in catalog.figures().items():
        seeds = f"{len(fig.seeds)} ({fig.quick_seeds or len(fig.seeds)})"
        rows.append(
            f"| `{name}` | {quick_words(fig)} | {seeds} | {tuning_words(fig)} | "
            f"{'yes' if fig.in_all else 'no'} | {needs(fig).removeprefix('needs ') or '—'} |"
        )
    return "\n".join(rows) + "\n"
