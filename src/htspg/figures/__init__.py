"""The paper's figures: each a :class:`~htspg.figures.figure.Figure` value in the catalog, run
through the engine, tuned on seeds of their own, and drawn as curves, tables and comparisons."""
