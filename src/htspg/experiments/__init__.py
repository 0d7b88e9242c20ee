"""The old home of htspg's run, engine and figure modules: each ``htspg.experiments.X`` is
now ``htspg.runs.*``, ``htspg.engine.*`` or ``htspg.figures.*`` (see :data:`htspg.moved.MOVED`);
the old paths still import, with a :class:`DeprecationWarning`, for one release."""
