"""Field validation shared by every YAML input: scenarios, airframes, gains, vehicle settings.

Each check takes the value and ``where``, the dotted path of the field in its file
(``"initial.positions.random_box.min"``, ``"airframe.mass"``), and returns the value converted
(a float, an int, a numpy vector) or raises :class:`~formation_core.errors.ScenarioError` naming
that path and the reason, with a "did you mean" suggestion for a mistyped key. The messages are
the ones ``docs/scenarios.md`` documents.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Mapping, Sequence
from difflib import get_close_matches
from typing import Any

import numpy as np
import yaml

from formation_core.errors import ScenarioError

__all__ = [
    "StrictLoader",
    "boolean",
    "check_keys",
    "choice",
    "describe",
    "in_source",
    "integer",
    "mapping",
    "number",
    "read_yaml",
    "reject_huge_integers",
    "rows",
    "sequence",
    "string",
    "suggest",
    "unknown_key",
    "vector",
]

FLOAT_MAX = sys.float_info.max  # a Python float: int > float compares exactly, never overflows


class StrictLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys and reads ``1e-3`` as a float (YAML 1.2 style)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:  # unhashable key: let the base class complain
                break
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping", node.start_mark, f"duplicate key {key!r}", key_node.start_mark
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def read_yaml(path: str, what: str = "scenario file") -> Any:
    """The YAML document of ``path`` read with :class:`StrictLoader`; every failure is a
    :class:`ScenarioError` whose field is the path (``what`` names the file in the message)."""
    try:
        with open(path, encoding="utf-8") as handle:
            text = handle.read()
    except OSError as exc:
        raise ScenarioError(path, f"cannot read {what}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(path, f"not UTF-8 text: {exc.reason} at byte {exc.start}") from None
    try:
        return yaml.load(text, Loader=StrictLoader)  # StrictLoader derives from SafeLoader
    except RecursionError:
        raise ScenarioError(path, "YAML nested too deeply") from None
    except ValueError as exc:  # e.g. an integer literal beyond Python's int_max_str_digits
        raise ScenarioError(path, f"unreadable value: {exc}") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else "?"
        column = f" (column {mark.column + 1})" if mark is not None else ""
        problem = exc.problem or exc.context or "malformed YAML"
        raise ScenarioError(path, f"YAML syntax error at line {line}: {problem}{column}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(path, f"YAML syntax error at line ?: {exc}") from None


def suggest(key: Any, allowed: Sequence[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest allowed name (case-insensitive), or ``""``."""
    by_lower = {name.lower(): name for name in allowed}
    hint = get_close_matches(str(key).lower(), list(by_lower), n=1, cutoff=0.6)
    return f"; did you mean {by_lower[hint[0]]!r}?" if hint else ""


def in_source(exc: ScenarioError, suffix: str) -> ScenarioError:
    """``exc`` with ``suffix`` (e.g. ``" (in path/to/file.yaml)"``) after its reason."""
    return ScenarioError(exc.field, f"{exc.reason}{suffix}")


def unknown_key(key: Any, allowed: Sequence[str], where: str) -> ScenarioError:
    """The error of a key not in ``allowed`` at ``where`` (field ``<where>.<key>``)."""
    path = f"{where}.{key}" if where else str(key)
    return ScenarioError(path, f"unknown key{suggest(key, allowed)} (allowed: {', '.join(allowed)})")


def mapping(value: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ScenarioError(where, f"must be a mapping, got {describe(value)}")
    return value


def check_keys(m: Mapping[str, Any], where: str, allowed: Sequence[str], required: Sequence[str] = ()) -> None:
    """Every key of ``m`` in ``allowed``, every ``required`` one present."""
    for key in m:
        if not isinstance(key, str) or key not in allowed:
            raise unknown_key(key, allowed, where)
    for key in required:
        if key not in m:
            raise ScenarioError(f"{where}.{key}" if where else key, "is required")


def reject_huge_integers(value: Any, where: str, seen: set[int] | None = None) -> None:
    """An integer beyond the float range (a 400-digit literal) would overflow ``float()``: name it.

    Containers are visited once each (YAML aliases share them), so the walk is linear in the file.
    """
    seen = set() if seen is None else seen
    if isinstance(value, (Mapping, list, tuple)):
        if id(value) in seen:
            return
        seen.add(id(value))
        if isinstance(value, Mapping):
            items = [(f"{where}.{key}" if where else str(key), item) for key, item in value.items()]
        else:
            items = [(f"{where}[{k}]", item) for k, item in enumerate(value)]
        for path, item in items:
            reject_huge_integers(item, path, seen)
    elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > FLOAT_MAX:
        raise ScenarioError(where, f"must be finite, got an integer of {value.bit_length()} bits (beyond float range)")


def describe(value: Any) -> str:
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{type(value).__name__} {text}"


def number(value: Any, where: str, *, gt: float | None = None, ge: float | None = None) -> float:
    """A finite float, optionally > gt or >= ge."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ScenarioError(where, f"must be a number, got {describe(value)}")
    out = float(value)
    if math.isnan(out):
        raise ScenarioError(where, "must be a number, got NaN")
    if not math.isfinite(out):
        raise ScenarioError(where, f"must be finite, got {out}")
    if gt is not None and not out > gt:
        raise ScenarioError(where, f"must be > {gt:g}, got {out:g}")
    if ge is not None and not out >= ge:
        raise ScenarioError(where, f"must be >= {ge:g}, got {out:g}")
    return out


def integer(value: Any, where: str, *, ge: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ScenarioError(where, f"must be an integer, got {describe(value)}")
    out = int(value)
    if ge is not None and out < ge:
        raise ScenarioError(where, f"must be >= {ge}, got {out}")
    return out


def string(value: Any, where: str, *, nonempty: bool = True) -> str:
    if not isinstance(value, str):
        raise ScenarioError(where, f"must be a string, got {describe(value)}")
    if nonempty and not value.strip():
        raise ScenarioError(where, "must not be empty")
    return value


def boolean(value: Any, where: str) -> bool:
    if not isinstance(value, bool):
        raise ScenarioError(where, f"must be true or false, got {describe(value)}")
    return value


def sequence(value: Any, where: str, *, nonempty: bool = False) -> Sequence[Any]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ScenarioError(where, f"must be a list, got {describe(value)}")
    if nonempty and len(value) == 0:
        raise ScenarioError(where, "must not be empty")
    return value


def vector(value: Any, where: str, length: int | None = None) -> np.ndarray:
    items = sequence(value, where)
    if length is not None and len(items) != length:
        raise ScenarioError(where, f"must have {length} components, got {len(items)}")
    return np.array([number(x, f"{where}[{k}]") for k, x in enumerate(items)], dtype=float)


def rows(value: Any, where: str, *, count: int | None = None, dim: int | None = None, what: str = "rows") -> np.ndarray:
    items = sequence(value, where, nonempty=True)
    if count is not None and len(items) != count:
        raise ScenarioError(where, f"expected {count} {what} (one per agent in formation.nominal), got {len(items)}")
    first = dim
    out = []
    for k, row in enumerate(items):
        vec = vector(row, f"{where}[{k}]")
        if first is None:
            if len(vec) not in (2, 3):
                raise ScenarioError(f"{where}[{k}]", f"must be [x, y] or [x, y, z], got {len(vec)} components")
            first = len(vec)
        elif len(vec) != first:
            why = f"d = {dim} as in formation.nominal" if dim is not None else "like the rows before it"
            raise ScenarioError(f"{where}[{k}]", f"must have {first} components ({why}), got {len(vec)}")
        out.append(vec)
    return np.array(out, dtype=float)


def choice(value: Any, where: str, allowed: Sequence[str]) -> str:
    text = string(value, where)
    if text not in allowed:
        raise ScenarioError(where, f"must be one of {', '.join(allowed)}{suggest(text, allowed)}, got {text!r}")
    return text
