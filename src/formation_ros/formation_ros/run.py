"""The one ``main()`` every node of the stack shares: start, spin, stop cleanly.

A configuration error (bad parameter, malformed scenario, infeasible formation) ends the process
with exit status 2 and one line naming the node and the reason, never a traceback; SIGINT and
an external shutdown end it with status 0.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

import rclpy
from formation_core.errors import FormationError, InfeasibleFormation
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

#: Errors that mean "this node cannot start with this configuration".
CONFIG_ERRORS: tuple[type[BaseException], ...] = (FormationError, ValueError, OSError, ParameterException)


def spin_node(factory: Callable[[], Node], prog: str, args: list[str] | None = None) -> int:
    """``rclpy.init``, build the node with ``factory``, spin it, and shut everything down."""
    rclpy.init(args=args)
    try:
        node = factory()
    except InfeasibleFormation as exc:
        print(f"{prog}: refusing to start: infeasible formation ({exc})", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    except CONFIG_ERRORS as exc:
        hint = " (write floating-point parameters with a decimal point, e.g. 5.0)" if "DOUBLE" in str(exc) else ""
        print(f"{prog}: error: {exc}{hint}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    except KeyboardInterrupt:
        rclpy.try_shutdown()
        return 0
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
