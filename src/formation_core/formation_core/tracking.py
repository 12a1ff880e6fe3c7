"""Plan tracking for an aircraft whose acceleration lags its command (deviation D20).

The control law of "Affine Formation Maneuver Control for Multi-Agent Based on Optimal Flight
System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292) is designed for the double
integrator of eq. 5: the commanded acceleration is realised at once. A real aircraft realises
it through its attitude (roll to the bank of eq. 4) and its engine (thrust), with lags: the
JSBSim c172x behind its autopilot and the bridge realises 10 % of a lateral step after 0.4 s and
63 % after 0.9 s, of an along-track step 10 % after 0.5-0.6 s and 63 % after 1.3-1.4 s
(docs/jsbsim.md, "Acceleration step responses"). Re-planning every
step from the *measured* state closes the formation's loop (eqs. 15-23: every agent reacts to
its neighbours' states) through those lags, at the law's gains: the followers' commands swing
between the along-track limits of D19 and the formation falls apart (c172x_contrast: 58.9 %
against 79.5 % on the ideal plant).

With plan tracking the agent keeps integrating its own plan, exactly as on the ideal plant
(RK4 of eqs. 16-18: position p_plan, velocity v_plan, the plan's step acceleration a_plan of
deviation D18), shares the plan with its neighbours, and the aircraft is commanded

    u = a_plan + sat(kp (p_plan - p) + kv (v_plan - v), limit)

with (p, v) its measured state: the plan's acceleration as feed-forward, plus a PD loop that
pulls the aircraft onto the plan, its correction bounded by ``limit`` (the aircraft's
acceleration budget is finite; an unbounded correction after a large error would bank to the
limit and overshoot). The formation's loop then runs on the plans, unaffected by the aircraft's
lag; only the tracking loop sees it. For the error e = p_plan - p with the aircraft's
acceleration a = u / (1 + tau s) (a first-order lag), the error obeys

    tau e''' + e'' + kv e' + kp e = tau a_plan'   (from tau a' + a = u, p'' = a, e'' = a_plan - a)

whose characteristic polynomial tau s^3 + s^2 + kv s + kp is stable (Routh) iff kv > tau kp:
with the c172x's along-track lag (dead time included) of 1.3-1.4 s, kp = 0.3 /s^2 and
kv = 1.0 /s leave a factor 2.4; behind a plan whose acceleration changes at the rate j the
tracking error settles at tau j / kp.

``kp = kv = 0`` is no tracking: the caller re-plans from the measured state as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from formation_core.measured_separation import prioritised


@dataclass(frozen=True)
class PlanTracking:
    """The tracking loop of deviation D20 (see the module docstring).

    Attributes:
        kp: position gain [1/s^2]; kv: velocity gain [1/s]; both >= 0, both 0: off.
        limit: bound on the norm of the correction ``kp e_p + kv e_v`` [m/s^2] (> 0).
    """

    kp: float = 0.0
    kv: float = 0.0
    limit: float = 3.0

    def __post_init__(self) -> None:
        for name in ("kp", "kv"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise ValueError(f"plan tracking: {name} must be a finite number >= 0, got {value!r}")
        if not (isinstance(self.limit, (int, float)) and math.isfinite(self.limit) and self.limit > 0.0):
            raise ValueError(f"plan tracking: limit must be a finite number > 0, got {self.limit!r}")

    @property
    def active(self) -> bool:
        """True when the aircraft tracks the plan (a gain is positive)."""
        return self.kp > 0.0 or self.kv > 0.0

    def correction(self, p_plan: np.ndarray, v_plan: np.ndarray, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``sat(kp (p_plan - p) + kv (v_plan - v), limit)``: the PD pull onto the plan [m/s^2]."""
        c = self.kp * (np.asarray(p_plan, dtype=float) - p) + self.kv * (np.asarray(v_plan, dtype=float) - v)
        norm = float(np.linalg.norm(c))
        return c * (self.limit / norm) if norm > self.limit else c

    def command(
        self,
        a_plan: np.ndarray,
        p_plan: np.ndarray,
        v_plan: np.ndarray,
        p: np.ndarray,
        v: np.ndarray,
        u_along: tuple[float, float] | None = None,
        u_sep: np.ndarray | None = None,
        u_max: float = 0.0,
    ) -> np.ndarray:
        """The acceleration to command: ``a_plan`` plus :meth:`correction` at the step's start.

        ``u_along``: the law's along-track envelope (brake, accelerate) of deviation D19: the
        command's component along the aircraft's velocity ``v`` is clipped to it, as the plan's
        is (an engine gives no more; asking more only keeps the throttle at a stop longer).
        ``u_sep``: the separation between the aircraft of deviation D21
        (:class:`formation_core.measured_separation.MeasuredSeparation`), given priority over
        the rest (:func:`~formation_core.measured_separation.prioritised`) within the bound
        ``u_max + limit`` the command has without it (eq. 18's ``u_max`` for the plan's part,
        ``limit`` for the pull); None or zero: the D20 command unchanged."""
        u = np.asarray(a_plan, dtype=float) + self.correction(p_plan, v_plan, p, v)
        if u_sep is not None:
            u = prioritised(np.asarray(u_sep, dtype=float), u, u_max + self.limit)
        speed = float(np.linalg.norm(v))
        if u_along is None or speed < 1e-9:
            return u
        e = np.asarray(v, dtype=float) / speed
        along = float(u @ e)
        return u + (min(max(along, u_along[0]), u_along[1]) - along) * e
