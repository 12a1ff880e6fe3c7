"""Parameter declaration with descriptors, shared by every node of the stack.

A node describes its parameters once, as a frozen dataclass whose fields are made by
:func:`param` (default, description, choices or range, read-only flag) and decorated with
:func:`node_parameters`; its ``__init__`` then calls :func:`declare_all`, which declares every
field with its descriptor and returns the validated values as an instance of that dataclass::

    @node_parameters
    class ProbeParameters:
        mode: str = param("lockstep", "time mode", choices=("lockstep", "realtime"))
        period: float = param(0.25, "resend period [s]", min_value=0.01)

    values = declare_all(node, ProbeParameters)  # values.mode, values.period

The field name is the parameter name, the field's annotation (``bool``, ``int``, ``float`` or
``str``) its type. The allowed range or choices are checked at start-up and on every
``set_parameters``, and show in ``ros2 param describe``. The tables import without rclpy being
initialised, so ``benchmarks/param_tables.py`` renders them (:func:`markdown_table`) into
docs/architecture.md. A default or bound known only at start-up (the bridge's airframe limits)
is a :class:`Derived`, resolved from the ``context`` given to :func:`declare_all`.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

#: A parameter value this stack uses (no arrays).
Value = bool | int | float | str
T = TypeVar("T")

#: The ROS parameter type of each field annotation (as ``ros2 param describe`` names it).
ROS_TYPES: dict[type, str] = {bool: "bool", int: "integer", float: "double", str: "string"}
_METADATA_KEY = "formation_ros.param"


class ParameterError(ValueError):
    """A parameter has a value outside its declared range or choices."""


def declare(
    node: Node,
    name: str,
    default: Any,
    description: str,
    *,
    choices: Sequence[str] | None = None,
    min_value: float | None = None,
    max_value: float | None = None,
    read_only: bool = True,
) -> Any:
    """Declare ``name`` with a descriptor and return its (validated) value."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if choices is not None:
        descriptor.additional_constraints = "one of: " + ", ".join(choices)
    if isinstance(default, bool):
        pass
    elif isinstance(default, int) and (min_value is not None or max_value is not None):
        descriptor.integer_range = [
            IntegerRange(
                from_value=int(min_value if min_value is not None else -(2**31)),
                to_value=int(max_value if max_value is not None else 2**31 - 1),
                step=1,
            )
        ]
    elif isinstance(default, float) and (min_value is not None or max_value is not None):
        descriptor.floating_point_range = [
            FloatingPointRange(
                from_value=float(min_value if min_value is not None else -1e300),
                to_value=float(max_value if max_value is not None else 1e300),
                step=0.0,
            )
        ]
    value = node.declare_parameter(name, default, descriptor).value
    if choices is not None and value not in choices:
        raise ParameterError(f"parameter {name}: must be one of {list(choices)}, got {value!r}")
    if min_value is not None and value < min_value:
        raise ParameterError(f"parameter {name}: must be >= {min_value}, got {value!r}")
    if max_value is not None and value > max_value:
        raise ParameterError(f"parameter {name}: must be <= {max_value}, got {value!r}")
    return value


# ------------------------------------------------------------------------------- tables
@dataclasses.dataclass(frozen=True)
class Derived:
    """A default or bound known only at start-up: ``of(context)``, ``context`` the object given
    to :func:`declare_all` (the bridge: its airframe). ``label`` says what it is in the docs."""

    label: str
    of: Callable[[Any], Value]


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """One parameter of a node: what :func:`declare` gets, with its ROS type."""

    name: str
    type: type
    default: Value | Derived
    description: str
    choices: tuple[str, ...] | None = None
    min_value: float | Derived | None = None
    max_value: float | Derived | None = None
    read_only: bool = True

    def __post_init__(self) -> None:
        where = f"parameter {self.name}"
        if self.type not in ROS_TYPES:
            raise TypeError(f"{where}: type must be one of bool, int, float, str, got {self.type!r}")
        if not self.description:
            raise TypeError(f"{where}: a description is required")
        if self.choices is not None and (self.type is not str or not self.choices):
            raise TypeError(f"{where}: choices need a str parameter and at least one choice")
        bounded = self.min_value is not None or self.max_value is not None
        if bounded and self.type not in (int, float):
            raise TypeError(f"{where}: a range needs an int or float parameter")
        if not self.is_derived():
            self._check(self.default, self.min_value, self.max_value)

    def is_derived(self) -> bool:
        """True if the default or a bound is a :class:`Derived` (it needs a context)."""
        return any(isinstance(v, Derived) for v in (self.default, self.min_value, self.max_value))

    def resolve(self, context: Any = None) -> ParamSpec:
        """This spec with every :class:`Derived` replaced by its value for ``context``."""
        if not self.is_derived():
            return self
        if context is None:
            raise TypeError(f"parameter {self.name}: its default or range depends on a context; none given")

        def value(v: Any, number: bool) -> Any:
            v = v.of(context) if isinstance(v, Derived) else v
            return float(v) if number and self.type is float and v is not None else v

        default = value(self.default, True)
        if self.type is int and isinstance(default, float) and default.is_integer():
            default = int(default)
        lo, hi = value(self.min_value, True), value(self.max_value, True)
        self._check(default, lo, hi, ParameterError)  # the context's fault, not the table's
        return dataclasses.replace(self, default=default, min_value=lo, max_value=hi)

    def _check(self, default: Any, lo: Any, hi: Any, error: type[Exception] = TypeError) -> None:
        """Raise ``error`` (TypeError: a wrong table) unless ``default`` fits the type, choices, [lo, hi]."""
        where = f"parameter {self.name}"
        expected = (int, float) if self.type is float else self.type
        if isinstance(default, bool) is not (self.type is bool) or not isinstance(default, expected):
            raise error(f"{where}: default {default!r} is not of type {self.type.__name__}")
        if self.choices is not None and default not in self.choices:
            raise error(f"{where}: default {default!r} is not one of {list(self.choices)}")
        if (lo is not None and default < lo) or (hi is not None and default > hi):
            raise error(f"{where}: default {default!r} is outside [{lo}, {hi}]")

    def declare(self, node: Node, context: Any = None) -> Value:
        """Declare this parameter on ``node`` (:func:`declare`) and return its value."""
        spec = self.resolve(context)
        default = float(spec.default) if spec.type is float else spec.default
        return declare(
            node,
            spec.name,
            default,
            spec.description,
            choices=spec.choices,
            min_value=spec.min_value,
            max_value=spec.max_value,
            read_only=spec.read_only,
        )


def param(
    default: Value | Derived,
    description: str,
    *,
    choices: Sequence[str] | None = None,
    min_value: float | Derived | None = None,
    max_value: float | Derived | None = None,
    read_only: bool = True,
) -> Any:
    """A field of a :func:`node_parameters` class: one parameter, its default and descriptor."""
    spec = {
        "default": default,
        "description": description,
        "choices": tuple(choices) if choices is not None else None,
        "min_value": min_value,
        "max_value": max_value,
        "read_only": read_only,
    }
    return dataclasses.field(metadata={_METADATA_KEY: spec})


def node_parameters(cls: type[T]) -> type[T]:
    """Make ``cls`` a frozen, keyword-only dataclass of parameters and check its table now.

    Every field must come from :func:`param`; a wrong type, a default outside its range or
    choices, or a missing description raises TypeError when the module is imported.
    """
    data_cls = dataclasses.dataclass(frozen=True, kw_only=True)(cls)
    specs(data_cls)
    return data_cls


def specs(cls: type) -> tuple[ParamSpec, ...]:
    """The parameters of a :func:`node_parameters` class, in declaration order."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a node_parameters class")
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if _METADATA_KEY not in f.metadata:
            raise TypeError(f"{cls.__name__}.{f.name}: not a parameter (make the field with param(...))")
        out.append(ParamSpec(name=f.name, type=hints[f.name], **f.metadata[_METADATA_KEY]))
    return tuple(out)


def declare_all(node: Node, cls: type[T], context: Any = None) -> T:
    """Declare every parameter of ``cls`` on ``node`` and return their values as a ``cls``.

    ``context`` resolves the :class:`Derived` defaults and bounds. A value outside its range is
    refused by rclpy (ParameterException naming it), one outside its choices by
    :class:`ParameterError` naming it.
    """
    return cls(**{spec.name: spec.declare(node, context) for spec in specs(cls)})


# ------------------------------------------------------------------------------- docs
def _fmt(value: Any, context: Any, context_label: str) -> str:
    if isinstance(value, Derived):
        if context is None:
            return value.label
        return f"{value.label} ({_fmt(value.of(context), None, '')} for the {context_label})"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        text = f"{value:.6g}"
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(value, str):
        return f"`{value}`" if value else "`''`"
    return str(value)


def _cell(text: str) -> str:
    """``text`` safe in a markdown table cell (no column break, no HTML tag such as ``<id>``)."""
    return text.replace("|", "\\|").replace("<", "&lt;").replace("\n", " ")


def markdown_table(classes: type | Sequence[type], context: Any = None, context_label: str = "default") -> str:
    """One markdown table of the parameters of ``classes`` (one :func:`node_parameters` class or
    several, in order): name, ROS type, default, range or choices, description. ``context``
    shows each :class:`Derived` value for it too, called ``context_label``."""
    lines = ["| parameter | type | default | range / choices | description |", "|---|---|---|---|---|"]
    for s in (s for cls in ([classes] if isinstance(classes, type) else classes) for s in specs(cls)):
        if s.choices is not None:
            allowed = ", ".join(f"`{c}`" for c in s.choices)
        elif s.min_value is not None or s.max_value is not None:
            lo = _fmt(s.min_value, context, context_label) if s.min_value is not None else ""
            hi = _fmt(s.max_value, context, context_label) if s.max_value is not None else ""
            allowed = f">= {lo}" if not hi else f"<= {hi}" if not lo else f"{lo} .. {hi}"
        else:
            allowed = ""
        description = s.description + ("" if s.read_only else " (may change at run time)")
        cells = [f"`{s.name}`", ROS_TYPES[s.type], _fmt(s.default, context, context_label), allowed, description]
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(lines)


def reject_changes(node: Node) -> None:
    """Refuse run-time changes of the (read-only) configuration with a clear reason."""

    def _callback(params: list[Parameter]) -> SetParametersResult:
        names = ", ".join(p.name for p in params if p.name != "use_sim_time")
        if not names:
            return SetParametersResult(successful=True)
        return SetParametersResult(successful=False, reason=f"{names}: fixed at start-up; restart the node to change")

    node.add_on_set_parameters_callback(_callback)
