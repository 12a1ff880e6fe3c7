"""The one ``main()`` every node of the stack shares: start, spin, stop cleanly.

A configuration error (bad parameter, malformed scenario, infeasible formation) ends the process
with exit status 2 and one line naming the node and the reason, never a traceback; SIGINT,
SIGTERM and an external shutdown end it with status 0. :func:`spin_nodes` does the same for
several nodes in one process (``agent_node.host``: K agents, one executor).

A stop delivers what was published: the signal only asks the spin loop to end, the context
stays up, and :func:`flush_publishers` stops the nodes' timers and lets every reliable writer
wait (at most ``FLUSH_TIMEOUT`` s in all) until its matched readers acknowledged its samples.
A process that exited right after its last sample took that sample away from a reader still
catching up (a lagging recorder lost a lockstep agent's last re-send; the view had it).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TypeVar

import rclpy
from formation_core.errors import FormationError, InfeasibleFormation
from rclpy.duration import Duration
from rclpy.exceptions import NotInitializedException, ParameterException
from rclpy.executors import Executor, ExternalShutdownException, ShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from formation_ros.executor import executor_kind, make_executor

#: Errors that mean "this node cannot start with this configuration".
CONFIG_ERRORS: tuple[type[BaseException], ...] = (FormationError, ValueError, OSError, ParameterException)

T = TypeVar("T")

#: After an RCL error, wait this long for a signal's shutdown to land before calling it a failure [s].
SHUTDOWN_SETTLE = 1.0
#: [s] a stopping process waits at most this long, over all its writers, for acknowledgements.
FLUSH_TIMEOUT = 0.5
#: [s] the spin loop looks at the stop request at least this often.
STOP_POLL = 0.1

#: Environment variable naming a directory: every spin loop runs under cProfile and writes its
#: statistics there (profiling only; unset in normal runs).
PROFILE_ENV = "FORMATION_PROFILE_DIR"

#: Set by SIGINT / SIGTERM: the spin loops end at their next turn (the context stays up).
STOP = threading.Event()


def init_ros(args: list[str] | None) -> None:
    """``rclpy.init`` without rclpy's signal handlers; SIGINT and SIGTERM set :data:`STOP`.

    rclpy's own handler shuts the context down from a helper thread at once, so nothing
    published can be delivered any more, and Python's default SIGINT handler raises
    KeyboardInterrupt at whatever bytecode the main thread is executing (e.g. half-way through
    the executor building a Task, whose ``__del__`` then prints "Exception ignored ..."). Here
    a signal raises nothing: the spin loop sees :data:`STOP` within ``STOP_POLL`` seconds and
    the process stops through :func:`flush_publishers`.

    A bad ``FORMATION_EXECUTOR`` (``formation_ros.executor``) ends the process here with status
    2 and one line naming it."""
    try:
        executor_kind()
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    STOP.clear()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _request_stop)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)


def _request_stop(signum: int, frame: object) -> None:
    """SIGINT / SIGTERM: ask the spin loop to end (nothing else is safe in a signal handler)."""
    STOP.set()


def flush_publishers(nodes: Sequence[Node], timeout: float = FLUSH_TIMEOUT) -> None:
    """A stopping process's last duty: no timer fires any more, and each reliable writer waits
    until every matched reader acknowledged its samples, ``timeout`` seconds in all (a reader
    that died keeps its match until its lease ends: it must not hold the stop up)."""
    deadline = time.monotonic() + timeout
    for node in nodes:
        for timer in list(node.timers):
            timer.cancel()
    for node in nodes:
        for pub in list(node.publishers):
            left = deadline - time.monotonic()
            if left <= 0.0:
                return
            with contextlib.suppress(RuntimeError, NotInitializedException):  # a context already gone
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))


def spin_until_stop(executor: Executor) -> None:
    """Spin ``executor`` until :data:`STOP` is set or the context shuts down.

    With :data:`PROFILE_ENV` naming a directory, the spin runs under ``cProfile`` and its
    statistics go to ``<dir>/<node names>-<pid>.prof`` when it ends (benchmarks/lockstep_budget.py)."""
    profile_dir = os.environ.get(PROFILE_ENV, "")
    if not profile_dir:
        _spin_loop(executor)
        return
    import cProfile

    profiler = cProfile.Profile(time.process_time)  # CPU, not wall: the machine is shared
    try:
        profiler.runcall(_spin_loop, executor)
    finally:
        names = "+".join(sorted(n.get_name() for n in executor.get_nodes())) or "process"
        path = Path(profile_dir) / f"{names[:80]}-{os.getpid()}.prof"
        with contextlib.suppress(OSError):
            path.parent.mkdir(parents=True, exist_ok=True)
            profiler.dump_stats(str(path))


def _spin_loop(executor: Executor) -> None:
    while not STOP.is_set() and executor.context.ok():
        executor.spin_once(timeout_sec=STOP_POLL)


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
        # The context shut down under the nodes being created (RCLError "context is invalid",
        # NotInitializedException): by another thread, since a signal only sets STOP now.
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
    executor = make_executor()
    executor.add_node(node)
    try:
        _spin_until_stopped(lambda: spin_until_stop(executor))
        flush_publishers([node])
    finally:
        executor.shutdown(timeout_sec=1.0)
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
    nodes are spun by one executor (``formation_ros.executor``) in this thread. With the
    SingleThreadedExecutor, those ``quiet`` selects (nodes whose only callbacks are parameter
    services, QoS events and the like) go to a second executor in a daemon thread, which sleeps
    in its wait until one of them is called: that executor rebuilds its wait set — every entity
    of every node — before each callback, so a busy one holding K nodes pays K nodes' worth of
    entities per message. The EventsExecutor builds no wait set, so it holds all of them.
    """
    init_ros(args)
    nodes = _build(factory, prog)
    if isinstance(nodes, int):
        return nodes
    busy, idle = make_executor(), SingleThreadedExecutor()
    split = quiet is not None and isinstance(busy, SingleThreadedExecutor)  # the EventsExecutor rebuilds no wait set
    for node in nodes:
        (idle if split and quiet(node) else busy).add_node(node)
    background = threading.Thread(target=_spin_in_background, args=(idle,), name="quiet-nodes", daemon=True)
    if idle.get_nodes():
        background.start()
    try:
        _spin_until_stopped(lambda: spin_until_stop(busy))
        flush_publishers(nodes)
    finally:
        busy.shutdown(timeout_sec=1.0)
        idle.shutdown(timeout_sec=1.0)
        if background.is_alive():
            background.join(timeout=2.0)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
