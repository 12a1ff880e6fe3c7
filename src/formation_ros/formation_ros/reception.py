"""When a message really arrived: the middleware's reception time, not the callback's.

rclpy stamps nothing: a callback that reads ``time.monotonic()`` learns when the executor got
round to it, which behind a busy executor (a loaded machine, a burst of callbacks) is tens to
hundreds of milliseconds after the message arrived. A real-time agent dead-reckons its
aircraft's measured state and its neighbours' states from their arrival (eqs. 16-17's initial
values), so that delay becomes position error. A subscription callback with two parameters
gets rclpy's message info, whose ``received_timestamp`` (ns, system clock) is the DDS
reception time; :func:`received_monotonic` turns it into this process's monotonic clock.

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

#: A reception older than this (or in the future) means a stepped clock or a bogus stamp [s].
MAX_AGE = 10.0


def received_monotonic(info: Mapping[str, Any] | None, now: float | None = None) -> float:
    """Monotonic time at which the middleware received the message of ``info``; ``now`` (the
    callback's time, default ``time.monotonic()``) when the info has no usable reception time."""
    now = time.monotonic() if now is None else now
    stamp = (info or {}).get("received_timestamp") or 0
    if stamp <= 0:
        return now
    age = (time.time_ns() - int(stamp)) * 1e-9
    return now - age if 0.0 <= age <= MAX_AGE else now


def with_reception(callback: Callable[[Any, float], None]) -> Callable[[Any, Mapping[str, Any]], None]:
    """A two-argument subscription callback (rclpy then passes the message info) that calls
    ``callback(msg, arrival)`` with the message's reception time on the monotonic clock."""

    def on_message(msg: Any, info: Mapping[str, Any]) -> None:
        callback(msg, received_monotonic(info))

    return on_message
