"""Plan tracking in real time (deviation D20, and D21 where it applies): the agent's step, ROS-free.

In lockstep an agent of an external plant with plan tracking flies its plan exactly as on the
ideal plant and commands its aircraft ``a_plan + sat(kp (p_plan - p) + kv (v_plan - v), limit)``
from the aircraft's measured state at the step's start (:class:`formation_core.tracking.PlanTracking`;
docs/algorithm.md, section 7b). The law is that of "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292), its plan integrated by RK4 of eqs. 16-18.

In real time nothing waits: the agent's timer ticks at about 1/dt and the aircraft's telemetry
(``vehicle_state``, 20 Hz from the bridge) arrives when it arrives. This module holds what the
agent node does on each tick, with no ROS in it:

* **the plan's start**: while the telemetry shows the vehicle held at its start point the plan
  starts over from it on every tick; on the first sample that shows it flying, from the held
  state at the time it left (:func:`release_time`), not at the tick that saw it move;
* **the plan's step** (:func:`plan_step`): the plan is held at its own time ``t_plan`` and, on a
  tick at scenario time ``t_now``, integrated by ``h = t_now + dt - t_plan`` (at most
  ``MAX_CATCH_UP`` dt; none when ``h`` is under ``MIN_STEP`` dt), so that after the tick it is one
  control step ahead of the wall clock: the command sent now covers [t_plan, t_plan + h], the
  interval the plan's step acceleration belongs to, as the lockstep command covers step k.
  A regular timer gives h = dt on every tick; a late tick a longer step, so the plan never
  falls behind the clock.
* **the measured state at the plan's time** (:func:`measured_at`): the newest ``vehicle_state``,
  received ``age`` seconds before the tick, extrapolated at its own constant acceleration
  (``p + v T + a T^2 / 2``, ``v + a T``, the dead reckoning the agents already apply to their
  neighbours' samples) by ``T = age + (t_plan - t_now)`` to the plan's time at the step's start.
  The bridge publishes each sample as its MAVLink telemetry arrives and the agent takes the DDS
  reception time (``formation_ros.reception``), so the age counts the time since reception; the
  telemetry's own transport delay before it (a UDP hop on one host) is not counted.
* **the command** (:func:`tracking_command`): ``PlanTracking.command`` with the plan's step
  acceleration ``(v_plan(t_plan + h) - v_plan(t_plan)) / h``, the plan's state at ``t_plan`` and
  the measured state at ``t_plan``, plus the separation from the neighbours' measured aircraft
  (D21) when it is on, each neighbour's newest sample extrapolated the same way.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from formation_core.agent import advance_point
from formation_core.measured_separation import MeasuredSeparation
from formation_core.obstacles import ObstacleField
from formation_core.tracking import PlanTracking

#: the longest plan step of one tick, in control steps (a tick this late re-syncs over several).
MAX_CATCH_UP = 3.0
#: a tick that would step the plan by less than this many control steps does not step it.
MIN_STEP = 0.2


def plan_step(t_plan: float, t_now: float, dt: float) -> float | None:
    """The plan's step of a tick at scenario time ``t_now``: from ``t_plan`` to ``t_now + dt``,
    bounded by ``MAX_CATCH_UP dt``; None when it would be shorter than ``MIN_STEP dt`` (the plan
    is already a step ahead)."""
    h = min(t_now + dt - t_plan, MAX_CATCH_UP * dt)
    return None if h < MIN_STEP * dt else h


def release_time(held_p: np.ndarray, held_v: np.ndarray, p: np.ndarray, t_sample: float, t_earliest: float) -> float:
    """When an aircraft held at ``held_p`` (its telemetry's velocity ``held_v``) left, from its
    first sample ``p`` that shows it moving, taken at scenario time ``t_sample``: the distance
    flown at the held speed back from that sample (a trimmed aircraft released into straight
    flight), within [``t_earliest`` (the clock's start: no release before it), ``t_sample``]."""
    speed = float(np.linalg.norm(held_v))
    flown = float(np.linalg.norm(np.asarray(p, dtype=float) - held_p))
    back = flown / speed if speed > 0.0 else 0.0
    return min(t_sample, max(t_earliest, t_sample - back))


def measured_at(
    p: np.ndarray, v: np.ndarray, a: np.ndarray, age: float, t_plan: float, t_now: float
) -> tuple[np.ndarray, np.ndarray]:
    """A measured state received ``age`` s before the tick at ``t_now``, extrapolated at its
    constant acceleration to the plan's time ``t_plan`` (by ``age + t_plan - t_now``)."""
    p, v, a = (np.asarray(x, dtype=float) for x in (p, v, a))
    return advance_point(p, v, a, age + (t_plan - t_now))


def tracking_command(
    tracking: PlanTracking,
    plan_before: tuple[np.ndarray, np.ndarray],
    v_plan_after: np.ndarray,
    h: float,
    measured: tuple[np.ndarray, np.ndarray],
    u_along: tuple[float, float] | None = None,
    separation: MeasuredSeparation | None = None,
    neighbours: Iterable[tuple[np.ndarray, np.ndarray]] = (),
    obstacles: ObstacleField | None = None,
    t: float = 0.0,
    u_max: float = 0.0,
) -> np.ndarray:
    """The command of one real-time tick: ``PlanTracking.command`` for the plan's step from
    ``plan_before`` = (p_plan, v_plan) at ``t`` by ``h`` to the velocity ``v_plan_after``, against
    the ``measured`` (p, v) at ``t`` (:func:`measured_at`). ``separation`` (D21, active): its push
    from the ``neighbours``' measured (p_j, v_j) at ``t`` with eq. 18's ``u_max``; ``u_along``:
    the along-track envelope (D19) when the command is clipped to it."""
    p_plan, v_plan = plan_before
    a_plan = (np.asarray(v_plan_after, dtype=float) - v_plan) / h
    u_sep = None
    if separation is not None and separation.active:
        u_sep = separation.command(*measured, list(neighbours), obstacles, t)
    return tracking.command(a_plan, p_plan, v_plan, *measured, u_along, u_sep, u_max)
