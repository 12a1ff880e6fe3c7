"""Parameter declaration with descriptors, shared by every node of the stack.

Each node declares its parameters through :func:`declare`, which attaches a description, the
allowed range or choices (checked at start-up and on every ``set_parameters``) and read-only
flags, as ``ros2 param describe`` shows them on a full ROS install.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter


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


def reject_changes(node: Node) -> None:
    """Refuse run-time changes of the (read-only) configuration with a clear reason."""

    def _callback(params: list[Parameter]) -> SetParametersResult:
        names = ", ".join(p.name for p in params if p.name != "use_sim_time")
        if not names:
            return SetParametersResult(successful=True)
        return SetParametersResult(successful=False, reason=f"{names}: fixed at start-up; restart the node to change")

    node.add_on_set_parameters_callback(_callback)
