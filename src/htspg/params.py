"""Parameters written once: a typed dataclass field with its docstring is the value, its help
text and its command-line flag; the class checks its own values.

A field's docstring is the string literal on the line under it (the convention CleanRL's
``Args`` dataclasses, tyro and Sphinx share)::

    @dataclass
    class RPG(Algorithm):
        lr: float = 1e-5
        \"\"\"step size η (eq. 10)\"\"\"

The check helpers raise :class:`~htspg.errors.HtspgError` with one line naming the value and
what is allowed, so every class words its errors the same way.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import math
import textwrap
import typing
from collections.abc import Callable
from typing import Any

from htspg.errors import HtspgError


def field_docs(cls: type) -> dict[str, str]:
    """The docstring of every field of ``cls`` and of its dataclass bases, by field name."""
    return dict(_field_docs(cls))


@functools.cache
def _field_docs(cls: type) -> dict[str, str]:
    # Read once per class: finding a class's source parses its whole module, and configs,
    # flags and run-folder checks ask for the same classes' fields again and again.
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        try:
            source = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        tree = ast.parse(source)
        node = next((n for n in tree.body if isinstance(n, ast.ClassDef)), None)
        if node is None:
            continue
        for item, after in zip(node.body, node.body[1:], strict=False):
            if (
                isinstance(item, ast.AnnAssign)
                and isinstance(item.target, ast.Name)
                and isinstance(after, ast.Expr)
                and isinstance(after.value, ast.Constant)
                and isinstance(after.value.value, str)
            ):
                docs[item.target.id] = " ".join(after.value.value.split())
    return docs


@dataclasses.dataclass(frozen=True)
class Param:
    """One parameter of a dataclass: its name, type, default and docstring."""

    name: str
    type: Any
    default: Any
    doc: str

    @property
    def flag(self) -> str:
        """The command-line flag, e.g. ``--batch-size``."""
        return "--" + self.name.replace("_", "-")


def params_of(cls: type) -> list[Param]:
    """The public init fields of a dataclass, in declaration order (private ``_x`` excluded)."""
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    out = []
    for f in dataclasses.fields(cls):
        if not f.init or f.name.startswith("_"):
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = None
        out.append(Param(f.name, hints[f.name], default, docs.get(f.name, "")))
    return out


def callable_params(func: Callable[..., Any]) -> list[Param]:
    """The keyword parameters of a function with their defaults and the text of its
    docstring's ``Args:`` entries (a family factory's shape parameters)."""
    docs: dict[str, str] = {}
    text = inspect.getdoc(func) or ""
    if "Args:" in text:
        current = ""
        for line in text.split("Args:", 1)[1].splitlines():
            stripped = line.strip()
            head, sep, rest = stripped.partition(":")
            if sep and head.isidentifier() and line.startswith("    ") and not line[4:5].isspace():
                current = head
                docs[current] = rest.strip()
            elif current and stripped:
                docs[current] += " " + stripped
    hints = typing.get_type_hints(func)
    return [
        Param(name, hints.get(name, float), p.default, docs.get(name, ""))
        for name, p in inspect.signature(func).parameters.items()
        if p.default is not inspect.Parameter.empty
    ]


def defaults_of(cls: type) -> dict[str, Any]:
    """Every parameter's default value, by name."""
    return {p.name: p.default for p in params_of(cls)}


def parse_text(param: Param, text: str) -> Any:
    """Turn a flag's text into the parameter's type (``ValueError`` with a short reason)."""
    kind = param.type
    if kind is bool:
        lowered = text.lower()
        if lowered in ("1", "true", "yes", "on"):
            return True
        if lowered in ("0", "false", "no", "off"):
            return False
        raise ValueError(f"{text!r} is not true or false")
    if kind is int:
        try:
            return int(text)
        except ValueError:
            raise ValueError(f"{text!r} is not an integer") from None
    if kind is float:
        try:
            return float(text)
        except ValueError:
            raise ValueError(f"{text!r} is not a number") from None
    if typing.get_origin(kind) is tuple:
        try:
            return tuple(int(x) for x in text.replace(",", " ").split())
        except ValueError:
            raise ValueError(f"{text!r} is not a list of integers like 64,64") from None
    return text


# The checks: each names the value and what is allowed, in one line.


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def check_positive(name: str, value: Any) -> None:
    """A finite number > 0."""
    if not (_number(value) and math.isfinite(value) and value > 0):
        raise HtspgError(f"{name}={value} must be a finite number > 0")


def check_nonnegative(name: str, value: Any, meaning_of_zero: str = "") -> None:
    """A finite number >= 0; ``meaning_of_zero`` says what 0 does, e.g. ``no clipping``."""
    if not (_number(value) and math.isfinite(value) and value >= 0):
        note = f" (0: {meaning_of_zero})" if meaning_of_zero else ""
        raise HtspgError(f"{name}={value} must be >= 0{note}")


def check_integer(name: str, value: Any, low: int) -> None:
    """An integer >= ``low``."""
    if isinstance(value, bool) or not (isinstance(value, int) and value >= low):
        raise HtspgError(f"{name}={value} must be an integer >= {low}")


def check_interval(name: str, value: Any, low: float, high: float, closed: str = "[]") -> None:
    """``low ≤ value ≤ high`` with the ends open or closed as ``closed`` draws them."""
    ok_low = value >= low if closed[0] == "[" else value > low
    ok_high = value <= high if closed[1] == "]" else value < high
    if not (_number(value) and math.isfinite(value) and ok_low and ok_high):
        where = "the open interval " if closed == "()" else ""
        raise HtspgError(
            f"{name}={value} must lie in {where}{closed[0]}{low:g}, {high:g}{closed[1]}"
        )


def check_layers(name: str, value: Any) -> None:
    """A non-empty tuple of positive layer sizes."""
    if not (value and all(isinstance(h, int) and h >= 1 for h in value)):
        raise HtspgError(f"{name}={list(value)} must be positive layer sizes")


def check_choice(name: str, value: Any, allowed: list[str] | tuple[str, ...]) -> None:
    """One of ``allowed``."""
    if value not in allowed:
        raise HtspgError(f"unknown {name} {value!r}; allowed: {', '.join(sorted(allowed))}")


def build(cls: Callable[..., Any], values: dict[str, Any], what: str) -> Any:
    """``cls(**values)``; an unknown name is an error listing the allowed ones."""
    allowed = [p.name for p in params_of(cls)]  # type: ignore[arg-type]
    unknown = sorted(set(values) - set(allowed))
    if unknown:
        listed = ", ".join(allowed) or "none"
        raise HtspgError(f"{what} takes no parameter {', '.join(unknown)}; allowed: {listed}")
    return cls(**values)


__all__ = [
    "Param",
    "build",
    "callable_params",
    "check_choice",
    "check_integer",
    "check_interval",
    "check_layers",
    "check_nonnegative",
    "check_positive",
    "defaults_of",
    "field_docs",
    "params_of",
    "parse_text",
]
