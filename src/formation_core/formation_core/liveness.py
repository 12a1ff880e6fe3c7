"""Who is lost and who is back: the real-time silence watch of the affine planner.

In real time the planner declares an agent lost once it has not heard the agent for
``timeout`` seconds (and the virtual leader does not list it either), and plans a lost agent
back in when it is heard again, unless it crashed (a crashed aircraft never rejoins). The
re-plan itself is `formation_core.replan`; this module only decides *when*.

One guard against false losses: the watch runs once per virtual-leader message. If the watch
itself did not run for more than half the timeout, the process hosting it was not scheduled
(a loaded machine), and the states that arrived meanwhile may still sit in its queue behind
this message: nobody's silence is judged on that round.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass, field

import numpy as np


@dataclass
class SilenceWatch:
    """Silence-based loss detection for ``n`` agents (indices 0..n-1).

    ``timeout``: seconds of silence after which an agent is lost. Times are any monotonic
    clock, in seconds.
    """

    n: int
    timeout: float
    started_at: float | None = None
    last_run: float | None = None
    crashed: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        if not self.timeout > 0:
            raise ValueError(f"timeout: must be > 0 s, got {self.timeout!r}")
        self.crashed = np.zeros(self.n, dtype=bool)

    def check(
        self, now: float, heard: Mapping[int, float], listed: Collection[int], alive: np.ndarray
    ) -> tuple[list[int], list[int]]:
        """(newly silent, back) at monotonic time ``now``.

        ``heard``: index -> last arrival of that agent's state; ``listed``: indices the virtual
        leader heard on this step; ``alive``: the planner's current alive mask. Silent agents
        are those alive, unlisted and unheard for more than ``timeout`` (an agent never heard
        counts from the watch's first run); back are those not alive, listed and not crashed.
        """
        if self.started_at is None:
            self.started_at = now
        previous, self.last_run = self.last_run, now
        if previous is not None and now - previous > 0.5 * self.timeout:
            return [], []
        silent = [
            i
            for i in range(self.n)
            if alive[i] and i not in listed and now - heard.get(i, self.started_at) > self.timeout
        ]
        back = sorted(i for i in listed if 0 <= i < self.n and not alive[i] and not self.crashed[i])
        return silent, back
