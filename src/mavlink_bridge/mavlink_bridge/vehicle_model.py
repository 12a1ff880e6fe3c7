"""The simulated fixed-wing behind ``formation vehicle``: point-mass model (eqs. 1-2) plus a tiny autopilot.

ROS-free and MAVLink-free (:mod:`mavlink_bridge.vehicle` puts it on the wire).  The state is
the model's ``[x, y, h, V, gamma, chi]`` (:mod:`formation_core.flight`), integrated with RK4
(eqs. 1-2 in float arithmetic, :func:`formation_core.flight.point_mass_rates`; the checked
:func:`~formation_core.flight.point_mass_derivatives` names the field when a state leaves the
envelope); drag from the drag polar and the ISA density. The autopilot's controls are computed
at the start of every physics step and held over it: its inner loop runs at the physics rate
(``--physics-rate``, 50-100 Hz), as an autopilot's attitude loop runs at its loop rate.

Autopilot, in the spirit of ArduPilot Plane:

* **GUIDED with a fresh attitude setpoint** (younger than ``setpoint_timeout``): bank
  ``phi = -roll``, load factor from the pitch attitude through the lift curve
  (``alpha = pitch - gamma``, re-evaluated at every physics step: a pitch-attitude hold) and
  thrust ``= throttle * T_max``, see :func:`mavlink_bridge.frames.decode_attitude`; clipped to
  the airframe's bank, structural, stall and thrust limits.
* **hold** (any other mode, GUIDED before its first setpoint, and the **failsafe** when
  setpoints stop for longer than the timeout): wings level (heading held), the altitude and
  speed captured when the hold began, through a flight-path-angle loop on the load factor and
  a speed loop on the thrust.  When the thrust cannot hold the speed (disarmed: no thrust)
  the climb command is capped by the steepest sustainable flight-path angle, so the aircraft
  trades height for speed instead of stalling (a minimal TECS).
* disarmed: no thrust.  Hitting the ground (``h < ground_alt``) or leaving the model's
  envelope (V <= 0, |gamma| >= 90 deg, ISA range) ends the flight: the state freezes.

Equation numbers are those of "Affine Formation Maneuver Control for Multi-Agent Based on
Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from formation_core.errors import FormationError
from formation_core.flight import (
    ICHI,
    IGAMMA,
    IH,
    IV,
    Airframe,
    Controls,
    G,
    angle_of_attack,
    drag,
    in_flight_envelope,
    point_mass_derivatives,
    point_mass_rates,
    saturate_controls,
    stall_speed,
)

from mavlink_bridge import frames

# ArduPilot Plane custom modes (PLANE_MODE_* in the ardupilotmega dialect) this vehicle knows.
MODES: dict[int, str] = {
    0: "MANUAL",
    1: "CIRCLE",
    2: "STABILIZE",
    5: "FBWA",
    6: "FBWB",
    7: "CRUISE",
    10: "AUTO",
    11: "RTL",
    12: "LOITER",
    15: "GUIDED",
}
GUIDED = 15
CRUISE = 7

# hold-law gains
K_ALT = 0.2  # altitude error -> flight-path angle [1/s] (hdot = K_ALT * dh)
K_GAMMA = 1.0  # flight-path angle loop [1/s]
K_SPEED = 0.5  # speed loop [1/s]
GAMMA_HOLD_MAX = math.radians(10.0)  # climb / descent angle limit of the hold [rad]


@dataclass
class Setpoint:
    """The last accepted attitude setpoint (SET_ATTITUDE_TARGET)."""

    q: tuple[float, float, float, float]
    throttle: float | None  # None: the sender ignored thrust (type_mask), keep the hold's
    received: float  # monotonic time of arrival [s]


@dataclass
class HoldTarget:
    """What the hold law keeps: altitude [m], speed [m/s]; the heading is kept by flying wings level."""

    h: float
    V: float
    chi: float


class GuidedVehicle(ABC):
    """The GUIDED attitude interface a simulated aircraft offers its MAVLink front end
    (:class:`mavlink_bridge.vehicle.VehicleServer`): modes, arming, the attitude setpoint and its
    freshness, the event log. :class:`VehicleModel` (point mass) and
    :class:`mavlink_bridge.jsbsim_vehicle.JsbsimVehicleModel` (JSBSim) share it; each sets the
    attributes below in its constructor and provides ``_capture_hold``.

    Attributes:
        mode, armed, setpoint, failsafe, crashed, setpoint_timeout, hold, events.
    """

    mode: int
    armed: bool
    setpoint: Setpoint | None
    failsafe: bool
    crashed: str | None
    setpoint_timeout: float
    hold: HoldTarget
    events: list[str]

    @abstractmethod
    def _capture_hold(self) -> HoldTarget:
        """The hold target (altitude, speed, heading) of the aircraft as it is now."""

    def _check_throttle(self, throttle: float) -> None:
        """ValueError naming ``thrust`` for a throttle this aircraft refuses (here: not finite)."""
        if not math.isfinite(throttle):
            raise ValueError(f"thrust: must be finite, got {throttle!r}")

    # ---------------------------------------------------------------- inputs
    def set_mode(self, mode: int) -> bool:
        """Switch custom mode; False for a mode this vehicle does not know."""
        if mode not in MODES:
            return False
        if mode != self.mode:
            self.mode = mode
            self.setpoint = None
            self.failsafe = False
            self.hold = self._capture_hold()
            self.events.append(f"mode {MODES[mode]}")
        return True

    def set_armed(self, armed: bool) -> None:
        if armed != self.armed:
            self.armed = armed
            self.events.append("armed" if armed else "disarmed")

    def set_setpoint(self, q: tuple[float, float, float, float], throttle: float | None, now: float) -> bool:
        """Accept an attitude setpoint (GUIDED only); False if ignored (other mode) or invalid."""
        if self.mode != GUIDED:
            return False
        frames.quaternion_to_euler(q)  # raises ValueError on a bad quaternion
        if throttle is not None:
            self._check_throttle(throttle)
        self.setpoint = Setpoint(q=tuple(float(c) for c in q), throttle=throttle, received=now)
        if self.failsafe:
            self.failsafe = False
            self.events.append("setpoints resumed: failsafe cleared")
        return True

    # ---------------------------------------------------------------- status
    @property
    def mode_name(self) -> str:
        return MODES.get(self.mode, str(self.mode))

    def setpoint_fresh(self, now: float) -> bool:
        return self.setpoint is not None and now - self.setpoint.received <= self.setpoint_timeout

    def guided_active(self, now: float) -> bool:
        """Flying the GUIDED attitude setpoint (not the hold)."""
        return self.mode == GUIDED and self.setpoint_fresh(now) and self.crashed is None

    def _check_setpoint_timeout(self, now: float) -> None:
        """GUIDED without a fresh setpoint at ``now``: engage the failsafe hold (once) and say so."""
        if self.mode == GUIDED and self.setpoint is not None and not self.setpoint_fresh(now) and not self.failsafe:
            self.failsafe = True
            self.hold = self._capture_hold()
            age = now - self.setpoint.received
            self.events.append(
                f"FAILSAFE: setpoint timeout, holding alt {self.hold.h:.0f} m (no setpoint for {age:.2f} s > "
                f"{self.setpoint_timeout:.2f} s; heading chi {math.degrees(self.hold.chi):.1f} deg, "
                f"speed {self.hold.V:.1f} m/s, wings level)"
            )

    def _take_events(self) -> list[str]:
        events, self.events = self.events, []
        return events


class VehicleModel(GuidedVehicle):
    """Point-mass fixed-wing with a GUIDED attitude interface and a heading/altitude hold.

    Args:
        airframe: aircraft data (:class:`formation_core.flight.Airframe`).
        state: initial ``[x, y, h, V, gamma, chi]`` (world frame, radians).
        setpoint_timeout: GUIDED setpoints older than this engage the failsafe hold [s].
        ground_alt: altitude of the ground [m]; below it the flight ends.
        armed: start armed.
        mode: initial custom mode (:data:`MODES`).
    """

    def __init__(
        self,
        airframe: Airframe,
        state: np.ndarray,
        *,
        setpoint_timeout: float = 0.5,
        ground_alt: float = 0.0,
        armed: bool = False,
        mode: int = CRUISE,
    ) -> None:
        self.af = airframe
        self.state = np.asarray(state, dtype=float).copy()
        if self.state.shape != (6,):
            raise ValueError(f"state: must be [x, y, h, V, gamma, chi], got shape {self.state.shape}")
        self.setpoint_timeout = float(setpoint_timeout)
        self.ground_alt = float(ground_alt)
        self.armed = bool(armed)
        self.mode = int(mode)
        self.t = 0.0
        self.setpoint: Setpoint | None = None
        self.failsafe = False
        self.crashed: str | None = None
        self.hold = self._capture_hold()
        self.controls = Controls(phi=0.0, n=1.0, thrust=0.0)
        self.saturated = False
        self.rates = np.zeros(6)
        self._held: tuple[tuple, Controls] | None = None  # (what they depend on, controls) of the last step's end
        self.v_min = 1.3 * float(stall_speed(airframe, self.state[IH]))
        self.events: list[str] = []

    def attitude(self) -> tuple[float, float, float, float, float, float]:
        """(roll, pitch, yaw, rollspeed, pitchspeed, yawspeed) as MAVLink ATTITUDE reports them (NED/FRD)."""
        _, _, h, V, gamma, chi = (float(s) for s in self.state)
        phi, n = float(self.controls.phi), float(self.controls.n)
        alpha = float(angle_of_attack(V, h, n, self.af)) if V > 0 else 0.0
        roll = frames.bank_to_roll(phi)
        pitch = gamma + alpha
        yaw = frames.heading_to_yaw(chi)
        # Attitude follows the controls instantly in a point-mass model: rates from the path rates.
        return roll, pitch, yaw, 0.0, float(self.rates[IGAMMA]), -float(self.rates[ICHI])

    def velocity_world(self) -> np.ndarray:
        _, _, _, V, gamma, chi = self.state
        return np.array((V * math.cos(gamma) * math.cos(chi), V * math.cos(gamma) * math.sin(chi), V * math.sin(gamma)))

    def position_world(self) -> np.ndarray:
        """(x east, y north, h) [m]."""
        return np.array(self.state[:3], dtype=float)

    def airspeed(self) -> float:
        """Airspeed [m/s] (still air: the model's V)."""
        return float(self.state[IV])

    def throttle_pct(self) -> int:
        """Throttle as VFR_HUD reports it [%] (uint16: a reversed propeller reads 0)."""
        return max(0, round(100.0 * float(self.controls.thrust) / self.af.thrust_max))

    def imu(self) -> tuple[np.ndarray, np.ndarray]:
        """(specific force body FRD [m/s^2], body rates [rad/s]) of the point mass: lift n g along
        -z (the body tilted by the bank), thrust minus drag along x; rates from the path rates."""
        h, V = float(self.state[IH]), float(self.state[IV])
        c = self.controls
        ax = (float(c.thrust) - float(drag(V, h, float(c.n), self.af))) / self.af.mass if V > 0 else 0.0
        _roll, _, _, p, q, r = self.attitude()
        return np.array((ax, 0.0, -float(c.n) * G)), np.array((p, q, r))

    # ---------------------------------------------------------------- control laws
    def _capture_hold(self) -> HoldTarget:
        return HoldTarget(h=float(self.state[IH]), V=float(self.state[IV]), chi=float(self.state[ICHI]))

    def hold_controls(self, x: np.ndarray) -> Controls:
        """Wings level, altitude and speed of :attr:`hold` (see the module docstring); saturated."""
        h, V, gamma = float(x[IH]), float(x[IV]), float(x[IGAMMA])
        af = self.af
        t_avail = af.thrust_max if self.armed else 0.0
        v_target = max(self.hold.V, self.v_min)
        gamma_alt = max(-GAMMA_HOLD_MAX, min(GAMMA_HOLD_MAX, K_ALT * (self.hold.h - h) / max(V, 1.0)))
        # steepest flight path that the available thrust sustains at this speed, less what it takes to regain speed
        sustain = (t_avail - float(drag(V, h, 1.0, af))) / af.weight + K_SPEED * (V - v_target) / G
        gamma_cmd = min(gamma_alt, math.asin(max(-0.5, min(0.5, sustain))))
        n = math.cos(gamma) + V / G * K_GAMMA * (gamma_cmd - gamma)
        thrust = af.weight * math.sin(gamma) + float(drag(V, h, n, af)) + af.mass * K_SPEED * (v_target - V)
        t_floor = af.thrust_min if self.armed else 0.0  # a reversible propeller brakes too
        controls, _ = saturate_controls(Controls(0.0, n, min(max(thrust, t_floor), t_avail)), af, V=V, h=h)
        return Controls(float(controls.phi), float(controls.n), float(controls.thrust))

    def guided_controls(self, x: np.ndarray) -> Controls:
        """The setpoint decoded at state ``x`` (pitch-attitude hold), clipped to the airframe; no thrust if disarmed."""
        sp = self.setpoint
        assert sp is not None
        h, V, gamma = float(x[IH]), float(x[IV]), float(x[IGAMMA])
        throttle = sp.throttle
        if throttle is None:  # thrust ignored by the sender: the hold's thrust
            throttle = self.hold_controls(x).thrust / self.af.thrust_max
        c = frames.decode_attitude(sp.q, throttle, V, gamma, h, self.af)
        if not self.armed:
            c = Controls(c.phi, c.n, 0.0)
        clipped, report = saturate_controls(c, self.af, V=V, h=h)
        self.saturated = report.any
        return Controls(float(clipped.phi), float(clipped.n), float(clipped.thrust))

    # ---------------------------------------------------------------- integration
    def step(self, dt: float, now: float) -> list[str]:
        """Advance the model by ``dt`` s (RK4) at wall-clock ``now``; returns the events to report."""
        if self.crashed is not None:
            return self._take_events()
        self._check_setpoint_timeout(now)
        law = self.guided_controls if self.guided_active(now) else self.hold_controls
        if law is self.hold_controls:
            self.saturated = False
        try:
            # The controls of the step: those computed at the end of the last step when nothing
            # they depend on changed since (same state, law, setpoint, hold target and arming).
            held = self._held[1] if self._held is not None and self._held[0] == self._controls_key(law) else None
            if held is None:
                held = law(self.state)
            new = self._rk4(self.state, held, dt)
            new[ICHI] = frames.wrap_pi(new[ICHI])
            # what the aircraft is doing at the new state (reported attitude and rates)
            controls = law(new)
            rates = np.array(self._rates(new.tolist(), controls))
        except (FormationError, ValueError) as exc:
            self.crashed = f"left the flight envelope ({exc})"
            self.events.append(f"CRASH: {self.crashed}")
            return self._take_events()
        self.state, self.controls, self.rates = new, controls, rates
        self._held = (self._controls_key(law), controls)
        self.t += dt
        if new[IH] < self.ground_alt:
            self.crashed = f"hit the ground (x={new[0]:.1f} y={new[1]:.1f} m, V={new[IV]:.1f} m/s)"
            self.events.append(f"CRASH: {self.crashed}")
        return self._take_events()

    def _controls_key(self, law) -> tuple:
        """What the controls of ``law`` at the current state depend on, by value.

        Values, not object identities: CPython reuses the id of a freed object, so when two
        setpoints arrive between two steps (a lockstep SET_ATTITUDE_TARGET re-sent after a late
        answer, then the next substep's), the second one can get the id of the setpoint the last
        step flew, and an ``id()`` key would reuse that step's controls for a different setpoint.
        The setpoint's arrival time is left out: it picks the law (fresh or failsafe), not its output.
        """
        sp = self.setpoint
        setpoint = None if sp is None else (sp.q, sp.throttle)
        hold = (self.hold.h, self.hold.V, self.hold.chi)
        return (self.state.tobytes(), law.__name__, setpoint, hold, self.armed)

    def _rates(self, xs: list[float], c: Controls) -> tuple[float, ...]:
        """Eqs. 1-2 at state ``xs`` under controls ``c``; outside the envelope the checked model
        raises FormationError naming the field (the flight ends)."""
        phi, n, thrust = float(c.phi), float(c.n), float(c.thrust)
        if in_flight_envelope(xs) and math.isfinite(phi) and math.isfinite(n) and math.isfinite(thrust):
            return point_mass_rates(xs, phi, n, thrust, self.af)
        return tuple(point_mass_derivatives(np.asarray(xs), c, self.af))

    def _rk4(self, x0: np.ndarray, c: Controls, dt: float) -> np.ndarray:
        """One classical RK4 step of eqs. 1-2 with the controls ``c`` held over it."""
        x = x0.tolist()
        k1 = self._rates(x, c)
        k2 = self._rates([xi + 0.5 * dt * ki for xi, ki in zip(x, k1, strict=True)], c)
        k3 = self._rates([xi + 0.5 * dt * ki for xi, ki in zip(x, k2, strict=True)], c)
        k4 = self._rates([xi + dt * ki for xi, ki in zip(x, k3, strict=True)], c)
        return np.array(
            [xi + dt / 6.0 * (a + 2.0 * b + 2.0 * e + d) for xi, a, b, e, d in zip(x, k1, k2, k3, k4, strict=True)]
        )
