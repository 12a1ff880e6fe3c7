"""The JSBSim aircraft behind ``formation vehicle --fdm jsbsim``: 6-DOF flight dynamics plus ArduPlane-style autopilot.

ROS-free and MAVLink-free, with the interface of :class:`mavlink_bridge.vehicle_model.VehicleModel`
(the point-mass model of eqs. 1-2), so :class:`mavlink_bridge.vehicle.VehicleServer` puts either
on the wire and the batch simulator (:mod:`mavlink_bridge.batch`) flies the very same object.

* **GUIDED with a fresh attitude setpoint**: the setpoint's roll and pitch go to the attitude
  controllers of :mod:`mavlink_bridge.autopilot`, its thrust to the throttle (0..1; a fixed-pitch
  propeller: no reverse). The bridge's model of the aircraft (eq. 4 with the identified
  airframe) is *not* used here: the airplane is JSBSim's.
* **hold** (other modes, GUIDED before the first setpoint, the setpoint failsafe): wings level,
  pitch for the altitude captured when the hold began (``pitch = pitch_trim + K_ALT_PITCH dh``),
  throttle for the captured speed (PI).
* **disarmed**: throttle closed (the engine idles).
* **crash**: ground contact (height above terrain below ``ground_clearance``), a stall held for
  ``STALL_TIME`` (angle of attack above the aircraft's ``alpha_stall``), an upset (|roll| > 100 deg
  or |pitch| > 60 deg), a non-finite state or JSBSim stopping: reported once as an event, the
  aircraft then freezes (the stack's convention for a lost aircraft), never a traceback.

The world state ``[x, y, h, V, gamma, chi]`` (the point-mass model's, for the telemetry) is
derived from the ground velocity: ``V`` its magnitude, ``gamma`` its climb angle, ``chi`` its track.
The airspeed goes out separately (VFR_HUD).

Equations are those of "Affine Formation Maneuver Control for Multi-Agent Based on Optimal
Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

import math

import numpy as np

from mavlink_bridge import frames
from mavlink_bridge.autopilot import Autopilot, AutopilotGains
from mavlink_bridge.jsbsim_fdm import FdmState, JsbsimAircraft
from mavlink_bridge.vehicle_model import CRUISE, GuidedVehicle, HoldTarget, Setpoint

#: Hold law: pitch per metre of altitude error [rad/m], limit [rad]; speed PI [1/(m/s)], [1/(m/s s)].
K_ALT_PITCH = math.radians(0.5)
PITCH_HOLD_MAX = math.radians(10.0)
K_SPEED_P, K_SPEED_I = 0.08, 0.02
#: A stall held this long is a crash [s]; upset limits [rad].
STALL_TIME = 1.0
ROLL_UPSET, PITCH_UPSET = math.radians(100.0), math.radians(60.0)


class JsbsimAirframeInfo:
    """What the vehicle server reads of an airframe: its name, and a unit thrust scale (the
    throttle is reported as it is, 0..1)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.thrust_max = 1.0


class JsbsimVehicleModel(GuidedVehicle):
    """A JSBSim aircraft with a GUIDED attitude interface and a heading/altitude hold.

    Args:
        aircraft: JSBSim aircraft name (:func:`mavlink_bridge.jsbsim_fdm.available_aircraft`).
        gains: autopilot gains of that aircraft.
        state: initial ``[x, y, h, V, gamma, chi]`` (world frame; ``V`` the airspeed).
        rate_hz: JSBSim's integration rate [Hz]; :meth:`step` may be called with any multiple of ``1 / rate_hz``.
        origin: geodetic position of the world origin (lat, lon [deg], alt [m]).
        setpoint_timeout, ground_alt, armed, mode: as :class:`~mavlink_bridge.vehicle_model.VehicleModel`.
        alpha_stall: stall angle of attack of the aircraft [rad] (for the crash test).
        wind: steady wind (east, north, up) [m/s]; ``properties``: further JSBSim properties
            set after the trim (e.g. turbulence, :func:`formation_core.environment.jsbsim_properties`).
        seed: JSBSim's random seed (turbulence): the same seed gives the same gusts.

    Raises:
        UnknownAircraft, TrimError, ValueError: from :class:`~mavlink_bridge.jsbsim_fdm.JsbsimAircraft`.
    """

    def __init__(
        self,
        aircraft: str,
        gains: AutopilotGains,
        state: np.ndarray,
        *,
        rate_hz: float = 200.0,
        origin: tuple[float, float, float] = (-35.363262, 149.165237, 0.0),
        setpoint_timeout: float = 0.5,
        ground_alt: float = 0.0,
        ground_clearance: float = 2.0,
        armed: bool = False,
        mode: int = CRUISE,
        alpha_stall: float = math.radians(18.0),
        wind: tuple[float, float, float] = (0.0, 0.0, 0.0),
        properties: dict[str, float] | None = None,
        seed: int = 1,
        environment=None,
        sensors=None,
        agent_id: int = 1,
    ) -> None:
        state = np.asarray(state, dtype=float)
        if state.shape != (6,):
            raise ValueError(f"state: must be [x, y, h, V, gamma, chi], got shape {state.shape}")
        self.fdm = JsbsimAircraft(aircraft, rate_hz=rate_hz, origin=origin, terrain_alt=ground_alt)
        self.fdm.fdm["simulation/randomseed"] = int(seed)
        x, y, h, V, gamma, chi = (float(c) for c in state)
        self.fdm.initialise(x, y, h, V, chi, gamma=gamma)
        self.fdm.set_wind(*wind)
        self.environment = environment
        if environment is not None:  # formation_core.environment: wind, gusts, JSBSim turbulence
            from formation_core.environment import jsbsim_properties

            properties = {**jsbsim_properties(environment, agent_id), **(properties or {})}
        for key, value in (properties or {}).items():
            self.fdm.fdm[key] = value
        self._gusty = environment is not None and bool(getattr(environment, "gusts", ()))
        self.af = JsbsimAirframeInfo(aircraft)
        self.gains = gains
        self.trim_throttle = float(self.fdm.fdm["fcs/throttle-cmd-norm"])
        self.trim_pitch = self.fdm.state().pitch
        self.autopilot = Autopilot(gains, elevator_trim=float(self.fdm.fdm["fcs/elevator-cmd-norm"]))
        self.autopilot.throttle = self.trim_throttle
        self.setpoint_timeout = float(setpoint_timeout)
        self.ground_clearance = float(ground_clearance)
        self.alpha_stall = float(alpha_stall)
        self.armed = bool(armed)
        self.mode = int(mode)
        self.t = 0.0
        self.setpoint: Setpoint | None = None
        self.failsafe = False
        self.crashed: str | None = None
        self.events: list[str] = []
        self.saturated = False
        self._stalled_for = 0.0
        self._speed_i = 0.0
        self.truth: FdmState = self.fdm.state()
        self.state = self._world_state(self.truth)
        self.hold = self._capture_hold()
        self.throttle_cmd = self.trim_throttle
        #: Attitude setpoint flown at the last step (roll, pitch) [rad], for the tracking error.
        self.attitude_target: tuple[float, float] | None = None
        #: The navigation estimate the telemetry reports (formation_core.sensors): None = the truth.
        self.nav = None
        self.sensors = sensors
        self._nav_pv = (self.truth.p.copy(), self.truth.v.copy())
        self._nav_agent = int(agent_id)

    def _check_throttle(self, throttle: float) -> None:
        """A fixed-pitch propeller: the throttle must be finite and in [-1, 1] (0..1 flown)."""
        if not (math.isfinite(throttle) and -1.0 <= throttle <= 1.0):
            raise ValueError(f"thrust: must be finite and in [-1, 1], got {throttle!r}")

    def attitude(self) -> tuple[float, float, float, float, float, float]:
        """(roll, pitch, yaw, rollspeed, pitchspeed, yawspeed) as MAVLink ATTITUDE reports them."""
        s = self.truth
        return s.roll, s.pitch, s.yaw, float(s.rates[0]), float(s.rates[1]), float(s.rates[2])

    def velocity_world(self) -> np.ndarray:
        """Ground velocity (east, north, up) as the telemetry reports it: the navigation estimate
        when the scenario has ``sensors``, else JSBSim's truth."""
        return self._nav_pv[1].copy()

    def position_world(self) -> np.ndarray:
        """Position (x, y, h) as the telemetry reports it (see :meth:`velocity_world`)."""
        return self._nav_pv[0].copy()

    def airspeed(self) -> float:
        return self.truth.airspeed

    def throttle_pct(self) -> int:
        return max(0, round(100.0 * self.throttle_cmd))

    def imu(self) -> tuple[np.ndarray, np.ndarray]:
        """(specific force body FRD [m/s^2], body rates [rad/s]) as an IMU measures them."""
        return self.truth.accel.copy(), self.truth.rates.copy()

    # ---------------------------------------------------------------- laws
    def _capture_hold(self) -> HoldTarget:
        return HoldTarget(h=float(self.state[2]), V=float(self.truth.airspeed), chi=float(self.state[5]))

    def _hold_targets(self, dt: float) -> tuple[float, float, float]:
        s = self.truth
        pitch = self.trim_pitch + K_ALT_PITCH * (self.hold.h - float(s.p[2]))
        pitch = min(PITCH_HOLD_MAX, max(-PITCH_HOLD_MAX, pitch))
        err = self.hold.V - s.airspeed
        self._speed_i = min(0.5, max(-0.5, self._speed_i + K_SPEED_I * err * dt))
        throttle = self.trim_throttle + K_SPEED_P * err + self._speed_i if self.armed else 0.0
        return 0.0, pitch, min(1.0, max(0.0, throttle))

    def _guided_targets(self) -> tuple[float, float, float]:
        sp = self.setpoint
        assert sp is not None
        roll, pitch, _ = frames.quaternion_to_euler(sp.q)
        throttle = self.trim_throttle if sp.throttle is None else min(1.0, max(0.0, sp.throttle))
        return roll, pitch, throttle if self.armed else 0.0

    # ---------------------------------------------------------------- integration
    def step(self, dt: float, now: float) -> list[str]:
        """Advance by ``dt`` s (a whole number of JSBSim steps) at time ``now``; returns the events."""
        if self.crashed is not None:
            return self._take_events()
        self._check_setpoint_timeout(now)
        guided = self.guided_active(now)
        h = self.fdm.dt
        n = max(1, round(dt / h))
        v_before = self.truth.v.copy()
        for i in range(n):
            if self._gusty:
                from formation_core.environment import jsbsim_wind_properties

                for key, value in jsbsim_wind_properties(self.environment, self.t + i * h).items():
                    self.fdm.fdm[key] = value
            roll_sp, pitch_sp, throttle = self._guided_targets() if guided else self._hold_targets(h)
            self.attitude_target = (roll_sp, pitch_sp) if guided else None
            surfaces = self.autopilot.update(h, roll_sp, pitch_sp, throttle, self.truth)
            self.throttle_cmd = surfaces.throttle
            self.fdm.set_controls(surfaces.aileron, surfaces.elevator, surfaces.rudder, surfaces.throttle)
            running = self.fdm.step()
            self.truth = self.fdm.state()
            reason = self._crash_reason(running, h)
            if reason is not None:
                self.crashed = reason
                self.events.append(f"CRASH: {reason}")
                break
        self.state = self._world_state(self.truth)
        self.t += dt
        self._navigate(dt, (self.truth.v - v_before) / dt)
        return self._take_events()

    def _navigate(self, dt: float, a_mean: np.ndarray) -> None:
        """The telemetry's position and velocity after a step of ``dt``: the sensor model's
        estimate (position fixes at their rate, late and noisy, fused with the IMU), or the truth."""
        if self.sensors is None:
            self._nav_pv = (self.truth.p.copy(), self.truth.v.copy())
            return
        if self.nav is None:
            from formation_core.sensors import NavigationFilter

            self.nav = NavigationFilter(self.sensors, self._nav_agent, 3, dt)
            self.nav.reset(self.t - dt, *self._nav_pv)
        p, v = self.nav.update(self.t, self.truth.p, self.truth.v, a_mean)
        self._nav_pv = (np.asarray(p, dtype=float), np.asarray(v, dtype=float))

    def _crash_reason(self, running: bool, dt: float) -> str | None:
        s = self.truth
        values = (*s.p, *s.v, s.roll, s.pitch, s.airspeed, s.alpha)
        if not running or not all(math.isfinite(float(c)) for c in values):
            return "left the flight envelope (JSBSim stopped or returned a non-finite state)"
        x, y, _h = (float(c) for c in s.p)
        if s.h_agl < self.ground_clearance:
            return f"hit the ground (x={x:.1f} y={y:.1f} m, airspeed {s.airspeed:.1f} m/s)"
        if abs(s.roll) > ROLL_UPSET or abs(s.pitch) > PITCH_UPSET:
            roll, pitch = math.degrees(s.roll), math.degrees(s.pitch)
            return f"upset (roll {roll:.0f} deg, pitch {pitch:.0f} deg at x={x:.1f} y={y:.1f} m)"
        self._stalled_for = self._stalled_for + dt if s.alpha > self.alpha_stall else 0.0
        if self._stalled_for >= STALL_TIME:
            return (
                f"stalled (angle of attack {math.degrees(s.alpha):.1f} deg > {math.degrees(self.alpha_stall):.1f} deg "
                f"for {STALL_TIME:g} s, airspeed {s.airspeed:.1f} m/s at x={x:.1f} y={y:.1f} m)"
            )
        return None

    @staticmethod
    def _world_state(s: FdmState) -> np.ndarray:
        vx, vy, vz = (float(c) for c in s.v)
        ground = math.hypot(vx, vy)
        V = math.sqrt(ground * ground + vz * vz)
        return np.array((float(s.p[0]), float(s.p[1]), float(s.p[2]), V, math.atan2(vz, ground), math.atan2(vy, vx)))
