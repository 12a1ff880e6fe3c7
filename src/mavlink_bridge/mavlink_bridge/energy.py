"""The bridge's vertical channel for a real aircraft: altitude by pitch on a demanded path angle, climb by thrust.

ROS-free. Eq. 4 of "Affine Formation Maneuver Control for Multi-Agent Based on Optimal Flight
System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292) inverts the point-mass model at
the *measured* path angle: pitch ``gamma + alpha(n)`` and thrust ``m (u . e_V + g sin gamma) + D``.
For a point-mass vehicle that is exact; for a real aircraft it makes the path angle neutrally
stable. The nose follows the measured flight path (a sink lowers the pitch setpoint with it),
the only restoring term is ``alpha(n) - alpha(1)``, about 0.6 deg for the whole 2 m/s^2 of the
altitude hold on a c172x at 45 m/s (less at speed: 0.3 deg at 60 m/s), smaller than the
elevator's 1.4 deg hysteresis, a gust's angle of attack or the lift model's error, and the
thrust term ``g sin gamma`` closes the throttle in every sink (the dive is "paid" by gravity).
In moderate turbulence a c172x so flown sinks at idle into a -15 to -18 deg dive at 55-74 m/s and hits
the ground (docs/jsbsim.md, "Weather over 20 seeds").

:class:`EnergySplit` is the split a total-energy controller makes (TECS: ArduPlane's AP_TECS,
PX4's TECS) with the speed weight 0, "pitch controls height only": the pitch holds a
*demanded* path angle ``gamma_d`` (from the altitude error, rate-limited to a climb and a sink
rate), with an integrator on ``gamma_d - gamma`` for the aircraft's lift and pitch-loop biases;
the thrust pays for the demanded climb, ``m g sin gamma_d``, not for the measured one, so a sink
opens the throttle instead of closing it, and the along-track command (the agents' speed) keeps
the thrust. The eq. 4 load factor of the pull towards the demanded climb rate goes on top
(``alpha(n)``), so turns and pull-ups keep their feed-forward.

Used by :class:`mavlink_bridge.bridge.SetpointSolver` in its ``vertical`` "hold" mode (planar
scenarios) when given; deviation D25 of docs/algorithm.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: The path-angle integrator is frozen when the sample gap exceeds this (a lost link) [s].
MAX_DT = 0.5


@dataclass(frozen=True)
class EnergyGains:
    """Gains of :class:`EnergySplit` (SI units, radians).

    Attributes:
        k_h: altitude error -> demanded climb rate [1/s] (the altitude loop's bandwidth).
        climb_max, sink_max: the demanded climb / sink rate limits [m/s] (TECS_CLMB_MAX,
            TECS_SINK_MAX: what the engine sustains at cruise, what the airframe may sink).
        k_vz: climb-rate error -> vertical acceleration of the pull [1/s] (eq. 4's load factor).
        a_max: bound of that acceleration [m/s^2].
        ki: integrator on the path-angle error ``gamma_d - gamma`` [1/s] (pitch trim).
        i_max: its bound [rad].
    """

    k_h: float = 0.2
    climb_max: float = 2.5
    sink_max: float = 4.0
    k_vz: float = 0.5
    a_max: float = 2.0
    ki: float = 0.3
    i_max: float = math.radians(5.0)

    def validate(self) -> None:
        """Raise ValueError naming the first gain that is not finite and positive (``ki``, ``i_max`` >= 0)."""
        for name in ("k_h", "climb_max", "sink_max", "k_vz", "a_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"energy split: {name} must be finite and > 0, got {value!r}")
        for name in ("ki", "i_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"energy split: {name} must be finite and >= 0, got {value!r}")


@dataclass(frozen=True)
class VerticalDemand:
    """One tick of :class:`EnergySplit`: what eq. 4 is solved with and what the pitch and thrust use."""

    u_h: float  # vertical acceleration for eq. 4's load factor [m/s^2]
    gamma_d: float  # demanded path angle [rad]: the pitch's reference and the thrust's climb
    pitch_trim: float  # integrator on gamma_d - gamma [rad], added to the pitch setpoint


class EnergySplit:
    """Altitude by pitch on a demanded path angle, the climb paid by thrust (see the module docstring).

    Per telemetry sample at time ``t_ms``, altitude ``h``, climb rate ``vz``, air-relative speed
    ``V`` and path angle ``gamma``, for the reference altitude ``h_ref``:

        vz_d    = clip(k_h (h_ref - h), -sink_max, climb_max)
        gamma_d = asin(vz_d / V)
        u_h     = clip(k_vz (vz_d - vz), -a_max, a_max)
        I      += ki (gamma_d - gamma) dt,  |I| <= i_max
        pitch   = gamma_d + alpha(n(u_h)) + I,   thrust = m (u . e_V + g sin gamma_d) + D(n)

    (the last line is :func:`mavlink_bridge.bridge.compute_setpoint` with ``path=``).
    """

    def __init__(self, gains: EnergyGains | None = None) -> None:
        self.gains = gains or EnergyGains()
        self.gains.validate()
        self.integrator = 0.0
        self._last_ms: int | None = None

    def demand(self, t_ms: int, h: float, vz: float, V: float, gamma: float, h_ref: float) -> VerticalDemand:
        """The vertical demand at one sample (``V`` > 0, the air-relative speed)."""
        g = self.gains
        vz_d = min(g.climb_max, max(-g.sink_max, g.k_h * (h_ref - h)))
        gamma_d = math.asin(max(-1.0, min(1.0, vz_d / V)))
        u_h = min(g.a_max, max(-g.a_max, g.k_vz * (vz_d - vz)))
        last, self._last_ms = self._last_ms, int(t_ms)
        if last is not None and 0 < t_ms - last <= MAX_DT * 1000.0:
            dt = (t_ms - last) / 1000.0
            self.integrator = min(g.i_max, max(-g.i_max, self.integrator + g.ki * (gamma_d - gamma) * dt))
        return VerticalDemand(u_h=u_h, gamma_d=gamma_d, pitch_trim=self.integrator)
