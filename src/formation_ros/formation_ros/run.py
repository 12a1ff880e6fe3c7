"""The one ``main()`` every node of the stack shares: start, spin, stop cleanly.

A configuration error (bad parameter, malformed scenario, infeasible formation) ends the process
with exit status 2 and one line naming the node and the reason, never a traceback; SIGINT and
an external shutdown end it with status 0. :func:`spin_nodes` does the same for several nodes
in one process (``agent_node.host``: K agents, one executor).
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import TypeVar

import rclpy
from formation_core.errors import FormationError, InfeasibleFormation
from rclpy.exceptions import NotInitializedException, ParameterException
from rclpy.executors import Executor, ExternalShutdownException, ShutdownException, SingleThreadedExecutor
from rclpy.node import Node

#: Errors that mean "this node cannot start with this configuration".
CONFIG_ERRORS: tuple[type[BaseException], ...] = (FormationError, ValueError, OSError, ParameterException)

T = TypeVar("T")

#: After an RCL error, wait this long for a signal's shutdown to land before calling it a failure [s].
SHUTDOWN_SETTLE = 1.0


def init_ros(args: list[str] | None) -> None:
    """``rclpy.init`` behind quiet Python handlers for SIGINT and SIGTERM.

    rclpy's own handler shuts the context down from a helper thread and then chains to the
    Python-level handler it found. Python's default SIGINT handler raises KeyboardInterrupt at
    whatever bytecode the main thread is executing, e.g. half-way through the executor building
    a Task; the half-built Task then prints "Exception ignored ... AttributeError" from its
    ``__del__`` on the way out. With a handler that raises nothing, spin ends through the
    context's shutdown (ExternalShutdownException) wherever the signal lands."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _quiet_signal)
    rclpy.init(args=args)


def _quiet_signal(signum: int, frame: object) -> None:
    """The Python-level half of a SIGINT / SIGTERM: rclpy's handler has shut the context down."""


def shutting_down(settle: float = SHUTDOWN_SETTLE) -> bool:
    """Whether the context is going down: rclpy's signal handler shuts it down from another
    thread, so an RCL error raised by that very shutdown can reach this thread a moment before
    ``rclpy.ok()`` turns False. Waits up to ``settle`` s for it."""
    deadline = time.monotonic() + settle
    while rclpy.ok():
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.01)
    return True


def _build(factory: Callable[[], T], prog: str) -> T | int:
    """Run ``factory`` after ``rclpy.init``; on a configuration error print one line, shut down
    and return the exit status (2; 0 for Ctrl-C) instead."""
    try:
        return factory()
    except InfeasibleFormation as exc:
        print(f"{prog}: refusing to start: infeasible formation ({exc})", file=sys.stderr)
        status = 2
    except CONFIG_ERRORS as exc:
        hint = " (write floating-point parameters with a decimal point, e.g. 5.0)" if "DOUBLE" in str(exc) else ""
        print(f"{prog}: error: {exc}{hint}", file=sys.stderr)
        status = 2
    except KeyboardInterrupt:
        status = 0
    except (RuntimeError, NotInitializedException):
        # Interrupted while building: rclpy's SIGINT handler shut the context down under the
        # nodes being created (RCLError "context is invalid", NotInitializedException).
        if not shutting_down():
            raise
        status = 0
    rclpy.try_shutdown()
    return status


def _spin_until_stopped(spin: Callable[[], None]) -> None:
    """Run ``spin`` until Ctrl-C or shutdown. SIGINT shuts the context down from rclpy's signal
    handler; an executor caught between its ok() check and its next wait set then raises a
    RuntimeError (RCLError, or pybind's "Unable to convert call argument"): a clean stop, not a
    failure, unless the context stays up (:func:`shutting_down`)."""
    try:
        spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if not shutting_down():
            raise


def spin_node(factory: Callable[[], Node], prog: str, args: list[str] | None = None) -> int:
    """``rclpy.init``, build the node with ``factory``, spin it, and shut everything down."""
    init_ros(args)
    node = _build(factory, prog)
    if isinstance(node, int):
        return node
    try:
        _spin_until_stopped(lambda: rclpy.spin(node))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _spin_in_background(executor: Executor) -> None:
    """Thread body of :func:`spin_nodes`' quiet executor; it ends when the context shuts down."""
    with contextlib.suppress(ExternalShutdownException, ShutdownException, RuntimeError):
        executor.spin()


def spin_nodes(
    factory: Callable[[], Sequence[Node]],
    prog: str,
    args: list[str] | None = None,
    quiet: Callable[[Node], bool] | None = None,
) -> int:
    """:func:`spin_node` for several nodes of one process.

    ``factory`` builds every node (after ``rclpy.init``); a configuration error while building
    any of them ends the process with status 2 and one line, as :func:`spin_node` does. The
    nodes are spun by one SingleThreadedExecutor in this thread, except those ``quiet`` selects:
    nodes whose only callbacks are parameter services, QoS events and the like go to a second
    executor in a daemon thread, which sleeps in its wait until one of them is called. rclpy
    rebuilds an executor's wait set — every entity of every node — before each callback, so a
    busy executor holding K nodes pays K nodes' worth of entities per message; this keeps it small.
    """
    init_ros(args)
    nodes = _build(factory, prog)
    if isinstance(nodes, int):
        return nodes
    busy, idle = SingleThreadedExecutor(), SingleThreadedExecutor()
    for node in nodes:
        (idle if quiet is not None and quiet(node) else busy).add_node(node)
    background = threading.Thread(target=_spin_in_background, args=(idle,), name="quiet-nodes", daemon=True)
    if idle.get_nodes():
        background.start()
    try:
        _spin_until_stopped(busy.spin)
    finally:
        busy.shutdown(timeout_sec=1.0)
        idle.shutdown(timeout_sec=1.0)
        if background.is_alive():
            background.join(timeout=2.0)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
