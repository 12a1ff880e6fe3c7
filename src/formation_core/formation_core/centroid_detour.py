"""Obstacle-aware centroid path of the virtual leader (deviation D23, docs/algorithm.md).

The virtual leader of the seed paper moves along the centroid of the planned configurations,
c(tau) = A(tau) r_bar + b(tau) (eq. 12, with the affine map of eq. 22), and the leaders track
p_i* = A r_i + b. When that path runs the formation through an obstacle (phase2's wall), every
agent has to leave its place, go round on its own (section 5's boundary following) and catch up
with a plan that has moved on at full speed: at 2 m/s^2 that costs 15-20 s of the 40 s flight.

This module re-plans b(tau) once, before the flight, round the obstacles known at the start:

1. Sample c(tau) and the formation's footprint A(tau) (r_i - r_bar) every ``step`` seconds.
2. A sample is *blocked* when an agent of the footprint at c(tau) would be closer than
   ``agent_radius + clearance`` to an obstacle active at the start (sudden obstacles are not
   known then and stay the reactive terms' job).
3. For each blocked sample and each side (left / right of the path's horizontal direction) the
   smallest lateral shift that clears it is searched on a 0.25 m grid; the side with the smaller
   largest shift is taken (the nearer end of a wall).
4. The shift profile is the upper envelope of downward parabolas of curvature
   ``lateral_accel`` through the required shifts, smoothed by a Gaussian of ``smooth_time`` and
   scaled up until it covers every required shift again: a smooth bump whose lateral
   acceleration stays near ``lateral_accel``.
5. The shifted path is flown with the original speed profile: the new centroid at tau is the point
   of the shifted path at the arc length the original path had reached at tau, so the plan's
   speed is unchanged and the formation falls behind the original plan by the detour's extra
   length.
6. The result is written as keyframes (every ``key_step`` seconds and at the original keyframe
   times, with the original A(tau) and b = c_new(tau) - A(tau) r_bar), interpolated by
   :class:`formation_core.maneuver.Maneuver` like any plan, and the interpolated plan is checked
   against the obstacles on the ``step`` grid; the margin grows until it clears, or the original
   keyframes are kept (``DetourPlan.applied`` False).

Because the result is a plain keyframe list, the batch simulator, the affine planner node and,
through the planner's latched ``ManeuverPlan``, the virtual-leader node all fly the same plan.
Only the proposed method with its virtual leader uses it (:func:`plan_keyframes`); the affine
baseline flies the scenario's own keyframes.

Equations are those of the seed paper, "Affine Formation Maneuver Control for Multi-Agent Based
on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from formation_core.errors import ScenarioError
from formation_core.maneuver import Keyframe, Maneuver

__all__ = ["DetourPlan", "detour_keyframes", "plan_detour", "plan_keyframes"]

#: Grid of the lateral shift search [m].
SHIFT_STEP = 0.25
#: Largest lateral shift searched [m]; an obstacle that needs more is not detoured.
SHIFT_MAX = 400.0
#: Share of u_max the detour's lateral acceleration is planned with (the rest is left to the
#: formation's own tracking and avoidance).
ACCEL_SHARE = 0.3
#: Standard deviation of the Gaussian that smooths the shift profile [s].
SMOOTH_TIME = 1.5
#: Spacing of the written keyframes [s].
KEY_STEP = 0.5
#: Margin increments tried when the interpolated plan does not clear the obstacles.
MAX_TRIES = 12


@dataclass(frozen=True)
class DetourPlan:
    """The re-planned keyframes and what was done.

    Attributes:
        keyframes: the keyframes to fly (the original ones when nothing was detoured).
        applied: whether the path was changed.
        side: +1 detour to the left of the path's direction, -1 to the right, 0 none.
        max_shift: largest lateral shift of the centroid path [m].
        min_clearance: least distance of an agent of the planned footprint to a known obstacle,
            minus the agent radius, over the sampled plan [m] (inf without obstacles).
        delay: how far behind the original plan the detoured one ends [s] (extra length / speed).
    """

    keyframes: list[Any]
    applied: bool
    side: int = 0
    max_shift: float = 0.0
    min_clearance: float = math.inf
    delay: float = 0.0


def _footprint_clearance(centres: np.ndarray, offsets: np.ndarray, obstacles: Sequence[Any]) -> np.ndarray:
    """Least signed distance of the agents of a footprint to the obstacles, one per sample (K,)."""
    points = (centres[:, None, :2] + offsets[:, :, :2]).reshape(-1, 2)
    dist = np.min([np.asarray(o.signed_distance(points), float) for o in obstacles], axis=0)
    return dist.reshape(centres.shape[0], offsets.shape[1]).min(axis=1)


def _required_shifts(
    centres: np.ndarray, offsets: np.ndarray, normals: np.ndarray, blocked: np.ndarray, obstacles, need: float
) -> np.ndarray:
    """Smallest lateral shift along ``normals`` that clears each blocked sample (0 elsewhere, inf: none)."""
    req = np.zeros(centres.shape[0])
    idx = np.flatnonzero(blocked)
    todo = idx.copy()
    found = np.full(idx.size, np.inf)
    for s in np.arange(SHIFT_STEP, SHIFT_MAX + SHIFT_STEP / 2, SHIFT_STEP):
        if todo.size == 0:
            break
        moved = centres[todo].copy()
        moved[:, :2] += s * normals[todo]
        ok = _footprint_clearance(moved, offsets[todo], obstacles) >= need
        where = np.searchsorted(idx, todo[ok])
        found[where] = s
        todo = todo[~ok]
    req[idx] = found
    return req


def _profile(req: np.ndarray, ts: np.ndarray, accel: float, smooth: float, margin: float) -> np.ndarray:
    """Smooth shift profile >= req (see the module docstring, step 4)."""
    active = np.flatnonzero(req > 0.0)
    env = np.zeros_like(ts)
    lifted = req[active] + margin
    # upper envelope of downward parabolas of curvature ``accel`` through the lifted requirements
    for start in range(0, active.size, 256):
        part = active[start : start + 256]
        bumps = lifted[start : start + 256, None] - 0.5 * accel * (ts[None, :] - ts[part, None]) ** 2
        env = np.maximum(env, bumps.max(axis=0))
    step = float(ts[1] - ts[0]) if ts.size > 1 else 1.0
    from scipy.ndimage import gaussian_filter1d  # here, not at import (formation_core.lazy_scipy)

    prof = gaussian_filter1d(env, smooth / step, mode="nearest") if smooth > 0.0 else env
    if active.size:  # the smoothing lowered a peak: scale the whole bump up (keeps it smooth)
        prof = prof * max(1.0, float(np.max(req[active] / np.maximum(prof[active], 1e-12))))
    return prof


def _arc_length(path: np.ndarray) -> np.ndarray:
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def detour_keyframes(
    keyframes: Sequence[Any],
    nominal: np.ndarray,
    obstacles: Sequence[Any],
    *,
    agent_radius: float,
    clearance: float,
    lateral_accel: float,
    horizon: float | None = None,
    step: float = 0.1,
    key_step: float = KEY_STEP,
    smooth_time: float = SMOOTH_TIME,
) -> DetourPlan:
    """Keyframes whose centroid path goes round the obstacles known at the start (D23).

    Args:
        keyframes: the planned maneuver (eq. 22), as :class:`Maneuver` accepts them.
        nominal: (N, d) nominal configuration r.
        obstacles: obstacle objects (``formation_core.obstacles``); those not active at the
            maneuver's start time are ignored (not known before the flight).
        agent_radius: collision radius of one agent [m].
        clearance: distance the planned footprint keeps from the obstacles beyond the radius [m], > 0.
        lateral_accel: curvature of the shift profile's parabolas [m/s^2], > 0.
        horizon: last time planned [s] (default: the last keyframe's time); the plan cruises on
            after its last keyframe (formation_core.maneuver).
        step: sampling step of the path [s]; key_step: spacing of the written keyframes [s].
        smooth_time: standard deviation of the Gaussian smoothing the shift profile [s].

    Raises:
        ScenarioError: a non-positive ``clearance``, ``lateral_accel``, ``step`` or ``key_step``.
    """
    for name, value in (("clearance", clearance), ("lateral_accel", lateral_accel), ("step", step)):
        if not value > 0.0:
            raise ScenarioError(f"detour.{name}", f"must be > 0, got {value!r}")
    if not key_step >= step:
        raise ScenarioError("detour.key_step", f"must be >= step = {step}, got {key_step!r}")
    maneuver = Maneuver(list(keyframes))
    t0 = maneuver.t_start
    t1 = max(maneuver.t_end, t0 if horizon is None else float(horizon))
    known = [o for o in obstacles if o.active(t0)]
    if not known or t1 <= t0:
        return DetourPlan(list(keyframes), applied=False)
    r = np.asarray(nominal, dtype=float)
    r_bar = r.mean(axis=0)
    ts = t0 + step * np.arange(math.floor((t1 - t0) / step + 1e-9) + 1)
    sample = maneuver.evaluate_many(ts)
    centres = np.einsum("kij,j->ki", sample.A, r_bar) + sample.b
    offsets = np.einsum("kij,nj->kni", sample.A, r - r_bar)
    need = agent_radius + clearance
    blocked = _footprint_clearance(centres, offsets, known) < need
    if not blocked.any():
        return DetourPlan(
            list(keyframes),
            applied=False,
            min_clearance=float(_footprint_clearance(centres, offsets, known).min() - agent_radius),
        )

    velocity = np.einsum("kij,j->ki", sample.dA, r_bar) + sample.db
    heading = velocity[:, :2]
    speed = np.linalg.norm(heading, axis=1)
    if not (speed > 1e-9).any():
        return DetourPlan(list(keyframes), applied=False)
    # a standing plan keeps the direction of the nearest moving sample
    moving = np.flatnonzero(speed > 1e-9)
    nearest = moving[np.clip(np.searchsorted(moving, np.arange(ts.size)), 0, moving.size - 1)]
    unit = heading[nearest] / speed[nearest, None]
    left = np.stack([-unit[:, 1], unit[:, 0]], axis=1)

    best: tuple[float, int, np.ndarray] | None = None
    for side in (1, -1):
        req = _required_shifts(centres, offsets, side * left, blocked, known, need)
        worst = float(req.max())
        if math.isfinite(worst) and (best is None or worst < best[0]):
            best = (worst, side, req)
    if best is None:
        return DetourPlan(list(keyframes), applied=False)
    _, side, req = best

    frame_times = np.unique(
        np.concatenate(
            [
                t0 + key_step * np.arange(int((t1 - t0) / key_step + 1e-9) + 1),
                [kf_t for kf_t in (float(k.t) for k in maneuver.keyframes) if t0 <= kf_t <= t1],
                [t1],
            ]
        )
    )
    length = _arc_length(centres)
    margin = 0.0
    for _ in range(MAX_TRIES):
        prof = _profile(req, ts, lateral_accel, smooth_time, margin)
        shifted = centres.copy()
        shifted[:, :2] += (side * prof)[:, None] * left
        shifted_length = _arc_length(shifted)
        # the original speed profile along the shifted path: the same arc length at each tau
        at = np.interp(length, shifted_length, ts)
        new_c = np.stack([np.interp(at, ts, shifted[:, k]) for k in range(shifted.shape[1])], axis=1)
        frames_c = np.stack([np.interp(frame_times, ts, new_c[:, k]) for k in range(new_c.shape[1])], axis=1)
        plan = maneuver.evaluate_many(frame_times)
        frames = [
            Keyframe(float(t), np.array(A), np.array(c - A @ r_bar))
            for t, A, c in zip(frame_times, plan.A, frames_c, strict=True)
        ]
        flown = Maneuver(frames).evaluate_many(ts)
        flown_c = np.einsum("kij,j->ki", flown.A, r_bar) + flown.b
        flown_off = np.einsum("kij,nj->kni", flown.A, r - r_bar)
        least = float(_footprint_clearance(flown_c, flown_off, known).min())
        if least >= need - 1e-6:
            extra = float(shifted_length[-1] - length[-1])
            cruise = float(speed[-1]) if speed[-1] > 1e-9 else float(speed[moving[-1]])
            return DetourPlan(
                frames,
                applied=True,
                side=side,
                max_shift=float(prof.max()),
                min_clearance=least - agent_radius,
                delay=extra / cruise,
            )
        margin += need - least + SHIFT_STEP
    return DetourPlan(list(keyframes), applied=False)


def plan_keyframes(scenario: Any, method: str) -> list[Any]:
    """The keyframes ``method`` flies in ``scenario``: detoured (D23) for the proposed method with
    its virtual leader when the gain ``vl_detour`` (the clearance [m]) is > 0, else the scenario's."""
    return plan_detour(scenario, method).keyframes


def plan_detour(scenario: Any, method: str) -> DetourPlan:
    """:func:`detour_keyframes` with the scenario's obstacles, radius, u_max and gains (see
    :func:`plan_keyframes`); computed on every call (about 0.1 s for phase2), the same
    result for the same scenario and method (deterministic arithmetic, no state)."""
    gains = scenario.gains
    clearance = float(getattr(gains, "vl_detour", 0.0))
    if method != "proposed" or not scenario.virtual_leader or clearance <= 0.0:
        return DetourPlan(list(scenario.keyframes), applied=False)
    return detour_keyframes(
        scenario.keyframes,
        scenario.nominal,
        scenario.obstacles,
        agent_radius=scenario.agent_radius,
        clearance=clearance,
        lateral_accel=ACCEL_SHARE * scenario.u_max,
        horizon=scenario.duration,
        step=scenario.dt,
    )
