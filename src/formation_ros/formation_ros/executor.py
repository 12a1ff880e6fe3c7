"""Which rclpy executor spins the stack's nodes, and what it needs from their callbacks.

rclpy's ``SingleThreadedExecutor`` rebuilds its wait set (every entity of every node it holds)
and builds a Task in Python before each callback: on this stack's nodes, hundreds of
microseconds per message. rclpy's ``EventsExecutor`` (``rclpy.experimental``, C++: middleware
listener callbacks queued on an asio event loop, no wait set) handles the same messages at a
fraction of that. In real time it flew worse on a loaded machine and better on a quiet one
(docs/architecture.md, "Executors").

``FORMATION_EXECUTOR`` chooses: ``single`` (the default of a node started by hand) or
``events`` (``formation launch``'s in both modes: in real time on a quiet machine it flew better
in 8 of 9 alternating pairs; in lockstep it flies the same track to the bit on about 30 % less
CPU; docs/architecture.md, "Executors").

Two limits of the Jazzy EventsExecutor are handled here:

* it cannot call a subscription callback that takes rclpy's message info (a ``SystemError``
  in its C++); :func:`registered` hands rclpy a one-argument callback instead, which passes
  ``None`` as the info. Callers that read the reception time (``formation_ros.reception``,
  the guards' freshness check) then use the callback's own time, which behind an executor
  without a wait-set rebuild is within the callback queue's delay of the reception;
* it installs its own SIGINT / SIGTERM handler (asio), which shuts the context down at the
  signal; :func:`make_executor` re-installs the handlers that were in place, so a signal only
  asks the spin loop to stop and the context stays up for the last flush (``formation_ros.run``).
"""

from __future__ import annotations

import inspect
import os
import signal
from collections.abc import Callable
from typing import Any

from rclpy.executors import Executor, SingleThreadedExecutor

#: Environment variable naming the executor: ``events`` or ``single``.
EXECUTOR_ENV = "FORMATION_EXECUTOR"
EXECUTORS = ("events", "single")


def _events_class() -> Callable[..., Executor] | None:
    try:
        from rclpy.experimental.events_executor import EventsExecutor
    except (ImportError, AttributeError):
        return None
    return EventsExecutor


def executor_kind() -> str:
    """The executor this process's nodes are spun by: ``events`` or ``single``.

    Raises ValueError naming the variable for any other value of :data:`EXECUTOR_ENV`."""
    kind = os.environ.get(EXECUTOR_ENV, "single").strip().lower() or "single"
    if kind not in EXECUTORS:
        raise ValueError(f"{EXECUTOR_ENV}={kind!r}: expected one of {', '.join(EXECUTORS)}")
    if kind == "events" and _events_class() is None:
        return "single"
    return kind


def make_executor(kind: str | None = None) -> Executor:
    """A new executor of ``kind`` (default :func:`executor_kind`; ``events`` without an
    EventsExecutor in rclpy gives the SingleThreadedExecutor), with the process's SIGINT and
    SIGTERM handlers as they were before it (the EventsExecutor replaces them with its own)."""
    kind = executor_kind() if kind is None else kind
    events = _events_class() if kind == "events" else None
    if events is None:
        return SingleThreadedExecutor()
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    executor = events()
    for sig, handler in handlers.items():
        if handler is not None:
            signal.signal(sig, handler)
    return executor


def takes_info(callback: Callable[..., Any]) -> bool:
    """Whether ``callback`` takes two positional arguments: rclpy then passes the message info."""
    try:
        params = [
            p
            for p in inspect.signature(callback).parameters.values()
            if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty
        ]
    except (TypeError, ValueError):
        return False
    return len(params) >= 2


def registered(callback: Callable[..., None]) -> Callable[..., None]:
    """The callback to give ``create_subscription`` for ``callback`` under this process's
    executor: itself, or (EventsExecutor, two-argument ``callback``) one that passes ``None``
    as the message info."""
    if executor_kind() != "events" or not takes_info(callback):
        return callback

    def message_only(msg: Any) -> None:
        callback(msg, None)

    return message_only
