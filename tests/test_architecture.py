"""The shape of the code: no import circle anywhere in src/, and no long functions.

Imports are read from the source (top-level and inside functions alike; those under
``if TYPE_CHECKING:`` are for type checkers only and do not count). Importing
``htspg.a.b`` is an edge to the module ``htspg.a.b``; the implicit import of the package
``htspg.a`` that Python makes on the way is not counted, as import checkers do.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

from htspg.moved import MOVED

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "htspg"
#: the three rooms above the core, lowest first: one run, many runs, the paper's figures
ROOMS = ("htspg.runs", "htspg.engine", "htspg.figures")
#: the longest function body allowed, in lines: a longer one is split into named steps
MAX_FUNCTION_LINES = 60


def _module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in PACKAGE.rglob("*.py")}


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.AST, modules: dict[str, Path], here: str) -> set[str]:
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name in modules)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                if sub in modules:
                    found.add(sub)
                elif node.module in modules:
                    found.add(node.module)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    found.discard(here)
    return found


def import_graph() -> dict[str, set[str]]:
    """Module → the htspg modules it imports."""
    modules = _modules()
    return {
        name: _imports(ast.parse(path.read_text()), modules, name) for name, path in modules.items()
    }


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def test_no_import_circle_in_src() -> None:
    """No set of modules imports itself round, directly or through others."""
    assert cycles(import_graph()) == []


def test_the_cycle_check_finds_a_circle() -> None:
    """The check itself: a → b → c → a is one circle, d alone is none."""
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]]


def test_core_does_not_import_the_rooms_above_it() -> None:
    """envs → distributions → policies → rollout → estimators → algorithms know nothing of
    run folders, figures, trainers or the command line."""
    core = ("htspg.envs", "htspg.distributions", "htspg.policies", "htspg.rollout")
    core += ("htspg.estimators", "htspg.algorithms", "htspg.guidance", "htspg.stats")
    graph = import_graph()
    for module, imported in graph.items():
        if module.startswith(core):
            upward = {m for m in imported if m.startswith(ROOMS + ("htspg.cli",))}
            assert not upward, (module, upward)


def test_no_module_takes_another_modules_private_names() -> None:
    """``from htspg.x import _name`` would tie two modules by what one of them hides."""
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("htspg"):
                offenders += [
                    (path.name, a.name)
                    for a in node.names
                    if a.name.startswith("_") and not a.name.endswith("__")
                ]
    assert offenders == []


def test_no_function_is_long() -> None:
    """Long functions are split into named steps: none over MAX_FUNCTION_LINES lines."""
    long = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                length = (node.end_lineno or node.lineno) - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    long.append((path.relative_to(SRC).as_posix(), node.name, length))
    assert long == []


def test_rooms_import_downward_only() -> None:
    """figures → engine → runs → the core: a run knows no engine nor figure, the engine no
    figure (imports inside functions count; so do those for type checkers only)."""
    rank = {room: i for i, room in enumerate(ROOMS)}
    upward = []
    for path in PACKAGE.rglob("*.py"):
        here = _module_name(path)
        mine = next((rank[r] for r in ROOMS if here == r or here.startswith(r + ".")), None)
        if mine is None:
            continue
        for name in _imported_names(ast.parse(path.read_text())):
            theirs = next((rank[r] for r in ROOMS if name == r or name.startswith(r + ".")), -1)
            if theirs > mine:
                upward.append((here, name))
    assert upward == []


def test_nothing_in_src_imports_an_old_path() -> None:
    """``htspg.experiments.*``, ``htspg.plots`` and ``htspg.render`` are shims for users: the
    package itself imports the modules' new homes."""
    old = tuple(MOVED) + ("htspg.experiments",)
    found = [
        (path.name, name)
        for path in PACKAGE.rglob("*.py")
        if path != PACKAGE / "moved.py"
        for name in _imported_names(ast.parse(path.read_text()))
        if name in old or name.startswith("htspg.experiments.")
    ]
    assert found == []


def _imported_names(tree: ast.AST) -> list[str]:
    names: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names += [node.module] + [f"{node.module}.{a.name}" for a in node.names]
    return names


#: the longest module allowed, in lines: a longer one holds more than one idea
MAX_MODULE_LINES = 600


def test_no_module_is_long() -> None:
    """Every module of src/ fits in MAX_MODULE_LINES lines."""
    long = {
        path.relative_to(SRC).as_posix()
        for path in PACKAGE.rglob("*.py")
        if len(path.read_text().splitlines()) > MAX_MODULE_LINES
    }
    assert long == set()


def test_no_comment_cites_a_tracker() -> None:
    """The code says what a thing is, not which ticket asked for it: no ``issue 11`` or
    ``#12`` in src/ (the tracker does not ship with the code)."""
    cited = [
        (path.relative_to(SRC).as_posix(), i)
        for path in PACKAGE.rglob("*.py")
        for i, line in enumerate(path.read_text().splitlines(), 1)
        if re.search(r"\bissues? \d|(?<![\w&])#\d+\b", line, re.I)
    ]
    assert cited == []


def test_the_learner_registry_reads_no_config() -> None:
    """Learners declare what they need as data; the config checks it, so the registry the
    config reads imports nothing back from it (not even for type checkers)."""
    tree = ast.parse((PACKAGE / "runs" / "learners.py").read_text())
    assert not [n for n in _imported_names(tree) if n.startswith("htspg.runs.config")]
