"""Old import paths that lead to a module's new home, kept for one release.

``htspg.experiments.*``, ``htspg.plots`` and ``htspg.render`` were split by role into
``htspg.runs`` (one configuration → its seed folders), ``htspg.engine`` (many runs) and
``htspg.figures`` (the paper's figures). Importing an old path warns once with a
:class:`DeprecationWarning` naming the new one, and hands back the new module itself, so
``htspg.experiments.config.make_config is htspg.runs.config.make_config``.
"""

from __future__ import annotations

import importlib
import sys
import warnings
from importlib.abc import Loader, MetaPathFinder
from importlib.machinery import ModuleSpec
from types import ModuleType

#: each old module path → the module that now holds its names
MOVED: dict[str, str] = {
    "htspg.experiments.config": "htspg.runs.config",
    "htspg.experiments.learners": "htspg.runs.learners",
    "htspg.experiments.tuned_values": "htspg.runs.defaults",
    "htspg.experiments.runfolder": "htspg.runs.folder",
    "htspg.experiments.store": "htspg.runs.files",
    "htspg.experiments.training": "htspg.runs.train",
    "htspg.experiments.runner": "htspg.runs.native",
    "htspg.experiments.peers": "htspg.runs.sb3_trainer",
    "htspg.experiments.zoo": "htspg.runs.zoo",
    "htspg.experiments.evaluation": "htspg.runs.evaluation",
    "htspg.experiments.tensorboard": "htspg.runs.tensorboard",
    "htspg.experiments.stopping": "htspg.runs.stopping",
    "htspg.experiments.clone_cache": "htspg.runs.bc_cache",
    "htspg.experiments.grid": "htspg.engine.grid",
    "htspg.experiments.executors": "htspg.engine.executors",
    "htspg.experiments.sweep": "htspg.engine.sweep",
    "htspg.experiments.figures": "htspg.figures.figure",
    "htspg.experiments.catalog": "htspg.figures.catalog",
    "htspg.experiments.tuning": "htspg.figures.tuning",
    "htspg.experiments.curves": "htspg.figures.curves",
    "htspg.experiments.comparisons": "htspg.figures.comparisons",
    "htspg.experiments.hopper_report": "htspg.figures.hopper_report",
    "htspg.experiments.hopper_finals": "htspg.figures.hopper_finals",
    "htspg.experiments.finished_runs": "htspg.figures.finished_runs",
    "htspg.plots": "htspg.figures.plots",
    "htspg.render": "htspg.figures.render",
}


def moved_module(old: str) -> ModuleType:
    """The module ``old`` now names, after a DeprecationWarning that says where it went."""
    new = MOVED[old]
    warnings.warn(
        f"{old} has moved to {new}; the old path goes in the next release",
        DeprecationWarning,
        stacklevel=3,
    )
    return importlib.import_module(new)


class _MovedLoader(Loader):
    def exec_module(self, module: ModuleType) -> None:
        # the import system returns whatever sys.modules holds under the name once this
        # returns, so the old name becomes the new module itself, not a copy of its names
        sys.modules[module.__name__] = moved_module(module.__name__)


class MovedFinder(MetaPathFinder):
    """Finds the old paths of :data:`MOVED`, which have no files of their own."""

    def find_spec(
        self, fullname: str, path: object = None, target: object = None
    ) -> ModuleSpec | None:
        """A spec for an old path of :data:`MOVED`; None for every other name."""
        if fullname in MOVED:
            return ModuleSpec(fullname, _MovedLoader())
        return None


def install() -> None:
    """Let the old paths of :data:`MOVED` import (once, however often called)."""
    if not any(isinstance(finder, MovedFinder) for finder in sys.meta_path):
        sys.meta_path.append(MovedFinder())
