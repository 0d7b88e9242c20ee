"""Figures and tables: legends that fit, PNGs that are written atomically, table rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from htspg.figures.curves import SeedCurves
from htspg.figures.plots import (
    Panel,
    legend_columns,
    plot_learning_curves,
    plot_metric_curves,
    results_table,
)


def _curves(label: str, success: float, seeds: int = 3) -> SeedCurves:
    steps = np.linspace(0, 1000, 11)
    ramp = np.clip(steps / 1000 * success, 0, 1)
    values = np.tile(ramp, (seeds, 1))
    summaries = [
        {"final_success_rate": success, "final_mean_return": success, "env_steps": 1000.0,
         "wall_s": 1.0}
        for _ in range(seeds)
    ]  # fmt: skip
    return SeedCurves(label, steps, values, values, summaries, [(steps, ramp)] * seeds)


def test_legend_columns_fit_the_figure_width() -> None:
    short = ["A", "B", "C", "D", "E"]
    assert legend_columns(short, 9.2, most=4) == 4  # capped at most
    assert legend_columns(short[:2], 9.2, most=4) == 2  # never more than the labels
    long = ["HT-SPG (Cauchy), BC warm start + guidance (n=5)"] * 4
    assert legend_columns(long, 4.6, most=4) == 1  # one panel: one long label a row
    assert legend_columns(long, 13.8, most=4) == 3
    # the chosen columns fit: characters × 5 pt + 40 pt each, within the width in points
    for width in (4.6, 9.2, 13.8):
        n = legend_columns(long, width, most=4)
        assert n == 1 or n * (5 * len(long[0]) + 40) <= width * 72
    assert legend_columns([], 4.6, most=4) == 1


def test_learning_curves_png_has_one_column_per_panel(tmp_path: Path) -> None:
    panels = [
        Panel("1D Mario", [_curves("HT-SPG (Cauchy)", 1.0), _curves("RPG (Gaussian)", 0.2)]),
        Panel("Pathological Mountain Car", [_curves("HT-SPG (Cauchy)", 0.9)], "far goal"),
    ]
    one, two = tmp_path / "one.png", tmp_path / "two.png"
    plot_learning_curves(panels[:1], one)
    plot_learning_curves(panels, two)
    w1, h1 = Image.open(one).size
    w2, h2 = Image.open(two).size
    assert h1 == h2 and abs(w2 - 2 * w1) <= 2
    assert not list(tmp_path.glob("*.tmp*"))  # written atomically: no temporary left behind


def test_a_long_legend_makes_the_figure_taller_not_the_panels_shorter(tmp_path: Path) -> None:
    """Twelve configurations in one panel (as in `hopper`): one legend row each, and the
    figure grows by them, so the panels keep the height they have with a one-row legend."""
    from htspg.figures.plots import LEGEND_ROW_IN, PANELS_HEIGHT_IN

    few = [_curves("HT-SPG (Cauchy)", 1.0), _curves("RPG (Gaussian)", 0.2)]
    many = [_curves(f"HT-SPG (Cauchy) + variant number {i}", 0.5) for i in range(12)]
    short, tall = tmp_path / "short.png", tmp_path / "tall.png"
    plot_learning_curves([Panel("Sparse Hopper", few)], short)
    plot_learning_curves([Panel("Sparse Hopper", many)], tall)
    dpi = 110
    assert Image.open(short).size[1] == round((PANELS_HEIGHT_IN + LEGEND_ROW_IN) * dpi)
    assert Image.open(tall).size[1] == round((PANELS_HEIGHT_IN + 12 * LEGEND_ROW_IN) * dpi)


def test_metric_curves_png_and_table_rows(tmp_path: Path) -> None:
    steps = np.linspace(0, 1000, 11)
    values = {"m1": np.ones((2, 11)), "m2": np.zeros((2, 11)), "m3": np.ones((2, 11))}
    path = tmp_path / "metrics.png"
    plot_metric_curves({"a": (steps, values)}, path, {"m1": "one", "m2": "two", "m3": "three"}, "t")
    assert Image.open(path).size[0] > Image.open(path).size[1] / 2
    table = results_table([Panel("1D Mario", [_curves("X", 1.0), _curves("Y", 0.0)])])
    rows = [line for line in table.splitlines() if line.startswith("| 1D Mario")]
    assert len(rows) == 2 and "| X | 3 | 1.00 [1.00, 1.00]" in rows[0]
    assert "never" in rows[1] and "| 1/3" not in rows[1]


def test_results_table_has_a_column_per_trap_that_some_curve_has() -> None:
    """A trap column appears where some curve's summaries have its key; "–" where they lack it."""
    trapped = _curves("T", 0.5)
    for s in trapped.summaries:
        s["final_near_goal_rate"] = 0.25
    panels = [Panel("A", [_curves("X", 1.0)]), Panel("B", [trapped])]
    traps = {"final_near_goal_rate": "final trapped rate", "final_other_rate": "final other"}
    header, rule, x_row, t_row = results_table(panels, traps=traps).splitlines()
    assert "| final trapped rate [95% CI] |" in header and "other" not in header
    assert header.count("|") == rule.count("|") == x_row.count("|") == t_row.count("|")
    assert "| 1.00 [1.00, 1.00] | – |" in x_row
    assert "| 0.50 [0.50, 0.50] | 0.25 [0.25, 0.25] |" in t_row
    assert "trapped" not in results_table(panels)  # no traps given: no column


def test_deterministic_curves_are_dashed_and_tabled(tmp_path: Path) -> None:
    """Curves with deterministic evaluations get a dashed line of the same colour, and the
    table gets the deterministic columns; curves without them get neither."""
    import matplotlib.pyplot as plt

    plain = _curves("plain", 0.5)
    det = {"final_det_success_rate": 1.0, "final_det_mean_return": 2.0}
    with_det = SeedCurves(
        "both", plain.steps, plain.success, plain.returns,
        [{**s, **det} for s in plain.summaries],
        plain.raw, det_success=plain.success / 2, det_returns=plain.returns / 2,
    )  # fmt: skip
    drawn: list = []
    original = plt.Axes.plot

    def spy(self, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        drawn.append(kwargs.get("ls", "-"))
        return original(self, *args, **kwargs)

    plt.Axes.plot = spy  # type: ignore[method-assign]
    try:
        plot_learning_curves([Panel("p", [plain, with_det])], tmp_path / "f.png")
    finally:
        plt.Axes.plot = original  # type: ignore[method-assign]
    assert drawn.count("--") == 2 and drawn.count("-") == 4  # success and return rows
    table = results_table([Panel("p", [plain, with_det])])
    assert "final success rate, deterministic [95% CI]" in table
    assert "| 1.00 [1.00, 1.00] | 2.0 [2.0, 2.0] |" in table
    assert table.count("| – ") == 2  # the plain curve lacks both deterministic cells


def test_a_configuration_keeps_its_colour_across_panels_and_the_legend_lists_all(
    tmp_path: Path,
) -> None:
    """Panels with different configurations: each label one colour everywhere; the legend
    holds the union of the labels, each once."""
    import matplotlib.pyplot as plt

    seen: dict[str, set] = {}
    texts: list[str] = []
    original_plot, original_legend = plt.Axes.plot, plt.Figure.legend

    def spy_plot(self, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        if "label" in kwargs:
            seen.setdefault(kwargs["label"], set()).add(kwargs["color"])
        return original_plot(self, *args, **kwargs)

    def spy_legend(self, handles, labels, **kwargs):  # noqa: ANN001, ANN003, ANN202
        texts.extend(labels)
        return original_legend(self, handles, labels, **kwargs)

    plt.Axes.plot, plt.Figure.legend = spy_plot, spy_legend  # type: ignore[method-assign]
    try:
        panels = [
            Panel("a", [_curves("x", 0.5), _curves("y", 0.2), _curves("z", 0.1)]),
            Panel("b", [_curves("w", 0.3), _curves("y", 0.4)]),
        ]
        plot_learning_curves(panels, tmp_path / "f.png")
    finally:
        plt.Axes.plot, plt.Figure.legend = original_plot, original_legend  # type: ignore[method-assign]
    assert all(len(colours) == 1 for colours in seen.values())
    assert len({next(iter(c)) for c in seen.values()}) == 4  # four labels, four colours
    assert texts == ["x (n=3)", "y (n=3)", "z (n=3)", "w (n=3)"]


def test_each_configuration_has_its_own_colour_even_beyond_ten() -> None:
    """Up to ten labels keep matplotlib's default cycle (so the figures made so far keep
    their colours); more, as in `hopper`'s twelve, get tab20's, all different; a repeated
    label keeps its first colour."""
    from htspg.figures.plots import label_colours

    few = label_colours(["a", "b", "a", "c"])
    assert few == {"a": "C0", "b": "C1", "c": "C2"}
    many = label_colours([f"config {i}" for i in range(12)])
    assert len(many) == 12 and len(set(many.values())) == 12
