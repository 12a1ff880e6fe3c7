"""Drain a spectator's readers before it stops: what the swarm sent is recorded and served.

The launcher stops the spectators (recorder, view) after every publisher has exited
(``ProcessGroup.stop``), but a spectator behind the swarm (a loaded machine) may still hold
messages in its DDS readers when its SIGINT arrives. :func:`drain` spins the executor on until no
callback has taken a message for ``quiet`` seconds (or ``limit`` seconds have passed), so the
bag and the view end with the same messages: the last ones the swarm published.
"""

from __future__ import annotations

import time
from collections.abc import Callable

QUIET = 0.25  # [s] no message taken for this long: the readers are empty
LIMIT = 3.0  # [s] a spectator never hangs in its stop longer than this


def drain(executor, taken: Callable[[], int], quiet: float = QUIET, limit: float = LIMIT) -> int:
    """Spin ``executor`` until ``taken()`` (a running count of messages handled) stays unchanged
    for ``quiet`` seconds, at most ``limit`` seconds; returns the messages taken meanwhile."""
    start = time.monotonic()
    before = last = taken()
    changed = start
    while True:
        now = time.monotonic()
        if now - changed >= quiet or now - start >= limit:
            return last - before
        executor.spin_once(timeout_sec=min(0.05, quiet))
        count = taken()
        if count != last:
            last, changed = count, time.monotonic()
