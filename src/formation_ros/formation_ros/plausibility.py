"""Plausibility of validly signed messages: what a stolen key can still say is bounded by physics.

A signature proves who sent a message, not that it is true. These checks run after the
signature (``formation_ros.auth.subscription(..., check=...)``) and refuse, with an alarm
(reason "implausible"), a sample that the sender's previous accepted sample and the
scenario's flight limits cannot explain:

* :class:`StatePlausibility` (neighbour states): speed above ``v_max``, effective acceleration
  above ``u_max`` (the saturated control of the double integrator, eqs. 5 and 16-17), or a
  position farther from the previous accepted one than ``v_max`` times the time between their
  stamps allows (the same step re-sent must not move), each with a margin; in lockstep a step
  more than one ahead of the receiver's own (agent j can be at most one step ahead of agent i:
  its next step needs the virtual-leader sample that waits for i's state).
* :class:`ClockPlausibility` (virtual leader): the maneuver clock may not run faster than the
  sample time, since the speed scale dtau/dt is at most 1 (section 3.2).

The margins are generous (genuine samples must never be refused: lockstep must stay equal to
the batch simulator); the point is that a forged 30 m jump or a 5 s clock jump is refused.

Equations are those of "Affine Formation Maneuver Control for Multi-Agent Based on Optimal
Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

#: Speeds and accelerations may exceed the scenario limits by this factor ...
LIMIT_FACTOR = 1.5
#: ... plus this much [m/s, m/s^2]; positions may jump this much beyond v_max * dt [m].
SPEED_MARGIN = 5.0
ACCEL_MARGIN = 5.0
POSITION_MARGIN = 5.0


def _stamp(msg: Any) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


class StatePlausibility:
    """Check of AgentState samples against the previous accepted sample of the same agent."""

    def __init__(self, v_max: float, u_max: float, current_step: Callable[[], int | None] | None = None) -> None:
        """``current_step``: the receiver's lockstep step (None in real time)."""
        self.v_limit = LIMIT_FACTOR * v_max + SPEED_MARGIN
        self.a_limit = LIMIT_FACTOR * u_max + ACCEL_MARGIN
        self.v_max = v_max
        self.current_step = current_step
        self.last: dict[int, tuple[float, float, float, float]] = {}  # agent -> (t, x, y, z)

    def __call__(self, msg: Any, now_ns: int) -> str | None:
        v = msg.velocity
        speed = math.sqrt(v.x * v.x + v.y * v.y + v.z * v.z)
        if speed > self.v_limit:
            return f"speed {speed:.1f} m/s above the limit {self.v_limit:.1f}"
        a = msg.acceleration
        acc = math.sqrt(a.x * a.x + a.y * a.y + a.z * a.z)
        if acc > self.a_limit:
            return f"acceleration {acc:.1f} m/s^2 above the limit {self.a_limit:.1f}"
        if self.current_step is not None:
            own = self.current_step()
            if own is not None and int(msg.step) > own + 1:
                return f"step {msg.step} is more than one ahead of this receiver's step {own}"
        t = _stamp(msg)
        p = msg.position
        prev = self.last.get(int(msg.agent_id))
        if prev is not None and t >= prev[0]:
            jump = math.sqrt((p.x - prev[1]) ** 2 + (p.y - prev[2]) ** 2 + (p.z - prev[3]) ** 2)
            allowed = LIMIT_FACTOR * self.v_max * (t - prev[0]) + POSITION_MARGIN
            if jump > allowed:
                return f"moved {jump:.1f} m in {t - prev[0]:.2f} s (at most {allowed:.1f} m)"
        if prev is None or t >= prev[0]:
            self.last[int(msg.agent_id)] = (t, p.x, p.y, p.z)
        return None


class ClockPlausibility:
    """Check of VirtualLeaderState samples: the maneuver time advances at most as fast as time."""

    def __init__(self, tolerance: float = 1e-6) -> None:
        self.tolerance = tolerance
        self.last: tuple[float, float] | None = None  # (t, tau)

    def __call__(self, msg: Any, now_ns: int) -> str | None:
        t, tau = _stamp(msg), float(msg.maneuver_time)
        if self.last is not None and t >= self.last[0]:
            ahead = (tau - self.last[1]) - (t - self.last[0])
            if ahead > self.tolerance + 1e-9 * abs(tau):
                return f"maneuver time ran {ahead:.3f} s ahead of the sample time (speed scale is at most 1)"
        if self.last is None or t >= self.last[0]:
            self.last = (t, tau)
        return None


def plausible_states(scenario: Any, agents: list[Any], realtime: bool) -> StatePlausibility:
    """The state check of an agent process: the scenario's limits and, in lockstep, the latest
    step its agents know of (their own, or the latest virtual-leader sample: an agent the
    virtual leader dropped and that lags must still hear the others)."""

    def known_step() -> int | None:
        steps = [a.step_k for a in agents]
        for a in agents:
            steps.extend(s for s, _, _ in a.vl_inbox.latest.values())
        return max(steps) if steps else None

    return StatePlausibility(float(scenario.v_max), float(scenario.u_max), None if realtime else known_step)
