"""The bridge's logic without ROS: commanded acceleration -> attitude setpoint, telemetry -> state, start-up.

Per control tick (:func:`compute_setpoint`), at the vehicle's current ``(V, gamma, chi, h)``
from telemetry:

1. feedback linearisation (corrected eq. 4): ``(phi, n, T) = accel_to_controls(u, ...)``, so
   that the point-mass model (eqs. 1-2) accelerates at ``u`` (eq. 3 / eq. 5);
2. the airframe's limits (:func:`formation_core.flight.saturate_controls`: bank, structural
   and stall load factor, thrust), then the bridge's own (bank, load factor, pitch, throttle);
   the thrust is re-solved for the drag at the final load factor;
3. the wire encoding of :mod:`mavlink_bridge.frames`: roll ``-phi``, pitch ``gamma + alpha(n)``,
   yaw ``pi/2 - chi``, thrust ``T / T_max``.

:class:`StateEstimator` turns LOCAL_POSITION_NED / GLOBAL_POSITION_INT into world-frame
position, velocity and acceleration (finite difference of successive velocity samples).
:class:`Startup` runs the GUIDED request and the arming, each waiting for its COMMAND_ACK
with a timeout and retrying, without ever blocking its caller.

Equation numbers are those of "Affine Formation Maneuver Control for Multi-Agent Based on
Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from formation_core.errors import FormationError
from formation_core.flight import (
    Airframe,
    Controls,
    G,
    accel_to_controls,
    drag,
    path_frame,
    saturate_controls,
    velocity_to_path,
)
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_bridge import frames
from mavlink_bridge.energy import EnergySplit, VerticalDemand
from mavlink_bridge.link import GUIDED, MavlinkLink, Message

LogFn = Callable[[str], None]

#: ArduPlane's default pitch limits LIM_PITCH_MAX = 20 deg, LIM_PITCH_MIN = -25 deg [rad].
PITCH_MAX_DEFAULT = math.radians(20.0)
PITCH_MIN_DEFAULT = math.radians(-25.0)
#: Below this airspeed the path frame of eq. 4 is ill-conditioned: no setpoint is computed [m/s].
V_MIN_CONTROL = 1.0


@dataclass(frozen=True)
class Limits:
    """The bridge's control limits (on top of the airframe's), SI units and radians."""

    bank_max: float
    n_min: float
    n_max: float
    pitch_min: float
    pitch_max: float
    throttle_min: float = 0.0
    throttle_max: float = 1.0

    @classmethod
    def from_airframe(cls, af: Airframe) -> Limits:
        return cls(af.bank_max, af.n_min, af.n_max, PITCH_MIN_DEFAULT, PITCH_MAX_DEFAULT, frames.throttle_floor(af))

    def validate(self) -> None:
        """Raise ValueError naming the first inconsistent limit."""
        if not 0.0 < self.bank_max < math.pi / 2:
            raise ValueError(f"bank_max: must be in (0, pi/2) rad, got {self.bank_max}")
        if not self.n_min < self.n_max:
            raise ValueError(f"load_factor_min ({self.n_min}) must be < load_factor_max ({self.n_max})")
        if not -math.pi / 2 < self.pitch_min < self.pitch_max < math.pi / 2:
            raise ValueError(
                f"pitch limits must satisfy -pi/2 < min < max < pi/2, got {self.pitch_min}, {self.pitch_max}"
            )
        if not -1.0 <= self.throttle_min < self.throttle_max <= 1.0:
            raise ValueError(
                f"throttle limits must satisfy -1 <= min < max <= 1 (min < 0: reverse thrust), "
                f"got {self.throttle_min}, {self.throttle_max}"
            )


@dataclass(frozen=True)
class SetpointResult:
    """One control tick: the controls that will be flown, their wire encoding and what was clipped."""

    u: np.ndarray  # commanded acceleration (x, y, h) [m/s^2]
    V: float
    gamma: float
    chi: float
    h: float
    controls: Controls  # final (phi of eq. 2, n, T [N]) after every limit
    command: frames.AttitudeCommand
    saturated: bool
    clipped: tuple[str, ...]  # names of the limits that were active


ThrottleMap = Callable[[float, float], float]


def compute_setpoint(
    u: np.ndarray,
    V: float,
    gamma: float,
    chi: float,
    h: float,
    airframe: Airframe,
    limits: Limits,
    throttle_map: ThrottleMap | None = None,
    vertical: VerticalDemand | None = None,
) -> SetpointResult:
    """Commanded acceleration ``u`` at state (V, gamma, chi, h) -> limited controls and SET_ATTITUDE_TARGET fields.

    ``throttle_map(V, T)``: the throttle that gives thrust ``T`` at airspeed ``V`` (an identified
    engine, e.g. ``identified.thrust_map`` of ``formation airframe identify``); None: the
    point-mass model's ``T / thrust_max``. ``vertical`` (:class:`mavlink_bridge.energy.EnergySplit`'s
    demand, deviation D25): the pitch is ``gamma_d + alpha(n) + pitch_trim`` and the thrust pays
    for ``g sin gamma_d`` instead of eq. 4's measured ``gamma`` in both."""
    af = airframe
    gamma_ref, pitch_trim = (gamma, 0.0) if vertical is None else (vertical.gamma_d, vertical.pitch_trim)
    u = np.asarray(u, dtype=float).reshape(3)
    raw = accel_to_controls(u, V, gamma, chi, af, h)
    sat, report = saturate_controls(raw, af, V=V, h=h)
    clipped = [name for name in ("bank", "load", "stall", "thrust") if bool(np.any(getattr(report, name)))]
    phi = float(sat.phi)
    if abs(phi) > limits.bank_max:
        phi = math.copysign(limits.bank_max, phi)
        clipped.append("bridge_bank")
    n = float(sat.n)
    if not limits.n_min <= n <= limits.n_max:
        n = min(limits.n_max, max(limits.n_min, n))
        clipped.append("bridge_load")
    pitch = frames.pitch_for_load_factor(n, V, gamma_ref, h, af) + pitch_trim
    if not limits.pitch_min <= pitch <= limits.pitch_max:
        pitch = min(limits.pitch_max, max(limits.pitch_min, pitch))
        n = frames.load_factor_for_pitch(pitch - pitch_trim, V, gamma_ref, h, af)
        clipped.append("pitch")
    # thrust for the along-track acceleration with the drag at the load factor actually flown
    e_v = path_frame(gamma, chi)[0]
    thrust = af.mass * (float(u @ e_v) + G * math.sin(gamma_ref)) + float(drag(V, h, n, af))
    throttle_raw = thrust / af.thrust_max if throttle_map is None else throttle_map(V, thrust)
    throttle = min(limits.throttle_max, max(limits.throttle_min, throttle_raw))
    if throttle != throttle_raw and "thrust" not in clipped:
        clipped.append("throttle")
    controls = Controls(phi=phi, n=n, thrust=throttle * af.thrust_max if throttle_map is None else thrust)
    roll = frames.bank_to_roll(phi)
    yaw = frames.heading_to_yaw(chi)
    command = frames.AttitudeCommand(
        q=frames.euler_to_quaternion(roll, pitch, yaw), roll=roll, pitch=pitch, yaw=yaw, thrust=throttle
    )
    return SetpointResult(
        u=u,
        V=V,
        gamma=gamma,
        chi=chi,
        h=h,
        controls=controls,
        command=command,
        saturated=bool(clipped),
        clipped=tuple(clipped),
    )


def altitude_hold_accel(
    h: float, vh: float, h_ref: float, kp: float = 0.04, kd: float = 0.4, u_max: float = 2.0
) -> float:
    """Vertical acceleration of a PD altitude hold (for 2-D scenarios, which command u_h = 0) [m/s^2]."""
    return float(min(u_max, max(-u_max, kp * (h_ref - h) - kd * vh)))


class MismatchCorrector:
    """Closes the loop on what the aircraft realises (the bridge's model never equals the aircraft).

    Eq. 4 inverts the point-mass model with the bridge's airframe; a real aircraft (JSBSim) differs
    in lift, drag, thrust and attitude dynamics, and flies in wind. Two corrections, both from
    telemetry alone:

    * **wind-aware path angles** (``estimate_wind``): eq. 4 holds for the *air-relative* velocity
      (in a steady wind the inertial acceleration equals the air-relative one). The wind is
      estimated as the ground velocity minus the airspeed (VFR_HUD) along the reported yaw
      (ATTITUDE; zero sideslip), low-passed with ``wind_tau``; ``(V, gamma, chi)`` are taken
      from the air-relative velocity. Without airspeed telemetry the wind stays 0.
    * **acceleration integrators** in the path frame (e_V along the velocity; across it):
      ``c += k (u_cmd - a_realised) dt``, the realised acceleration being the finite
      difference of successive velocity samples, clamped to ``limit``; the setpoint is solved
      for ``u + c``. Along track (gain ``ki_along``, default ``ki``) this integrates on the
      thrust; across track (``ki``) on the load factor and bank. Across track the aircraft's
      attitude lag makes (u_cmd - a_realised) mostly a phase error, which a fast integrator
      turns into an oscillation: keep ``ki`` small there. ``ki_vertical`` (default ``ki``) is the
      gain of the across-track error's vertical (world up) part alone: the load factor's bias,
      e.g. the JSBSim c172x's lift at idle, which no feedback but the altitude hold's sees.
      ``ki = ki_along = ki_vertical = 0`` switches it off.
    """

    def __init__(
        self,
        ki: float = 0.0,
        limit: float = 3.0,
        wind_tau: float = 2.0,
        estimate_wind: bool = False,
        ki_along: float | None = None,
        ki_vertical: float | None = None,
    ) -> None:
        ki_along = ki if ki_along is None else ki_along
        ki_vertical = ki if ki_vertical is None else ki_vertical
        gains_ok = all(math.isfinite(g) and g >= 0.0 for g in (ki, ki_along, ki_vertical))
        if not (gains_ok and math.isfinite(limit) and limit >= 0.0 and wind_tau > 0.0):
            raise ValueError(
                f"mismatch correction: needs ki, ki_along, ki_vertical >= 0, limit >= 0, wind_tau > 0; "
                f"got {ki}, {ki_along}, {ki_vertical}, {limit}, {wind_tau}"
            )
        self.ki, self.ki_along, self.ki_vertical, self.limit = ki, ki_along, ki_vertical, limit
        self.wind_tau, self.estimate_wind = wind_tau, bool(estimate_wind)
        self.c = np.zeros(3)
        self.wind = np.zeros(3)
        self._last_u: np.ndarray | None = None

    def observe(self, sample: VehicleSample, airspeed: float | None, roll_pitch_yaw: tuple[float, float, float] | None,
                dt: float) -> None:  # fmt: skip
        """Update the wind estimate and the integrators with one telemetry sample ``dt`` s after the last."""
        ok = airspeed is not None and roll_pitch_yaw is not None and airspeed > V_MIN_CONTROL and dt > 0.0
        if self.estimate_wind and ok:
            vz = float(sample.v[2])  # vertical wind is not observable this way: assumed none
            horizontal = math.sqrt(max(0.0, airspeed * airspeed - vz * vz))
            chi_h = frames.yaw_to_heading(roll_pitch_yaw[2])  # zero sideslip: the nose points into the air flow
            v_air = np.array((horizontal * math.cos(chi_h), horizontal * math.sin(chi_h), vz))
            w = min(1.0, dt / self.wind_tau)
            self.wind += w * ((sample.v - v_air) - self.wind)
        gains = (self.ki, self.ki_along, self.ki_vertical)
        if any(g > 0.0 for g in gains) and self._last_u is not None and dt > 0.0:
            speed = float(np.linalg.norm(sample.v))
            e = sample.v / speed if speed > V_MIN_CONTROL else np.zeros(3)
            err = self._last_u - sample.a
            along = float(err @ e)
            step = self.ki * (err - along * e) + self.ki_along * along * e
            if self.ki_vertical != self.ki:  # the across-track error's vertical part at its own gain
                step[2] += (self.ki_vertical - self.ki) * (err[2] - along * e[2])
            self.c = np.clip(self.c + step * dt, -self.limit, self.limit)

    def corrected(self, u: np.ndarray) -> np.ndarray:
        """The acceleration to solve eq. 4 for, given the commanded ``u`` (remembered for :meth:`observe`)."""
        self._last_u = np.asarray(u, dtype=float).copy()
        return self._last_u + self.c

    def air_path(self, sample: VehicleSample) -> tuple[float, float, float] | None:
        """(V, gamma, chi) of the air-relative velocity (None: too slow for eq. 4)."""
        v = sample.v - self.wind
        if float(np.linalg.norm(v)) < V_MIN_CONTROL or math.hypot(v[0], v[1]) < 1e-3:
            return None
        V, gamma, chi = velocity_to_path(v)
        return float(V), float(gamma), float(chi)


class SetpointSolver:
    """Commanded acceleration at one telemetry sample -> limited setpoint (eq. 4), as a bridge computes it.

    The one place that knows the bridge's conversion, used by the bridge node and by the batch
    simulator's MAVLink chain (:mod:`mavlink_bridge.batch`), so both fly the same setpoints:
    ``vertical`` "hold" replaces ``u_h`` by :func:`altitude_hold_accel` around the first sample's
    altitude (planar scenarios), and the :class:`MismatchCorrector` (wind, integrators) applies.
    With ``energy`` (an :class:`mavlink_bridge.energy.EnergySplit`, deviation D25) the "hold"
    flies that altitude by pitch on a demanded path angle, the climb paid by thrust, instead of
    :func:`altitude_hold_accel` through eq. 4's measured path angle ("command" is unaffected).
    Warnings go to ``log`` (None: the reason is in :attr:`last_error`).
    """

    def __init__(
        self,
        airframe: Airframe,
        limits: Limits,
        vertical: str = "command",
        corrector: MismatchCorrector | None = None,
        log: LogFn | None = None,
        throttle_map: ThrottleMap | None = None,
        energy: EnergySplit | None = None,
    ) -> None:
        if vertical not in ("command", "hold"):
            raise ValueError(f"vertical: must be command or hold, got {vertical!r}")
        self.airframe, self.limits, self.vertical = airframe, limits, vertical
        self.throttle_map = throttle_map
        self.energy = energy
        self.corrector = corrector or MismatchCorrector()
        self.log = log
        self.h_ref: float | None = None
        self.last_error = ""

    def solve(self, sample: VehicleSample, u_cmd: np.ndarray) -> SetpointResult | None:
        """The setpoint for ``u_cmd`` at ``sample`` (None: no setpoint, e.g. too slow for eq. 4)."""
        path = self.corrector.air_path(sample)
        if path is None:
            return self._fail("vehicle too slow for eq. 4: no setpoint")
        u = np.array(u_cmd, dtype=float)
        demand = None
        if self.vertical == "hold":
            if self.h_ref is None:
                self.h_ref = sample.h
            if self.energy is not None:
                V, gamma = path[0], path[1]
                demand = self.energy.demand(sample.time_boot_ms, sample.h, float(sample.v[2]), V, gamma, self.h_ref)
                u[2] = demand.u_h
            else:
                u[2] = altitude_hold_accel(sample.h, float(sample.v[2]), self.h_ref)
        u = self.corrector.corrected(u)
        try:
            return compute_setpoint(u, *path, sample.h, self.airframe, self.limits, self.throttle_map, demand)
        except (FormationError, ValueError) as exc:
            return self._fail(f"no setpoint: {exc}")

    def _fail(self, text: str) -> None:
        self.last_error = text
        if self.log is not None:
            self.log(text)
        return None


# --------------------------------------------------------------------------- telemetry -> state


@dataclass(frozen=True)
class VehicleSample:
    """One telemetry sample in the world frame (x east, y north, z up)."""

    seq: int  # count of samples so far
    time_boot_ms: int
    received: float  # monotonic arrival time [s]
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray  # finite difference of the last two velocity samples (0 for the first)

    @property
    def h(self) -> float:
        return float(self.p[2])

    def path(self) -> tuple[float, float, float] | None:
        """(V, gamma, chi) of the velocity (eq. 1 inverted), or None when too slow / vertical."""
        if float(np.linalg.norm(self.v)) < V_MIN_CONTROL or math.hypot(self.v[0], self.v[1]) < 1e-3:
            return None
        V, gamma, chi = velocity_to_path(self.v)
        return float(V), float(gamma), float(chi)


class StateEstimator:
    """LOCAL_POSITION_NED (+ GLOBAL_POSITION_INT altitude) -> :class:`VehicleSample`; SYSTEM_TIME
    -> the vehicle's clock on the Unix time line (:meth:`unix_time`)."""

    def __init__(self) -> None:
        self.alt: float | None = None
        self.last: VehicleSample | None = None
        #: Unix time minus time_boot_ms of the vehicle's latest SYSTEM_TIME [s] (None: none yet)
        self.unix_minus_boot: float | None = None

    def unix_time(self, time_boot_ms: int) -> float | None:
        """The Unix time of the vehicle's instant ``time_boot_ms`` (when a sample stamped with it
        was measured), from the vehicle's SYSTEM_TIME; None before one with a Unix time."""
        return None if self.unix_minus_boot is None else self.unix_minus_boot + time_boot_ms / 1000.0

    def update(self, msg: Message, now: float) -> VehicleSample | None:
        """Feed one accepted message; returns a new sample for each LOCAL_POSITION_NED."""
        mtype = msg.get_type()
        if mtype == "GLOBAL_POSITION_INT":
            self.alt = float(msg.alt) / 1000.0
            return None
        if mtype == "SYSTEM_TIME":
            if msg.time_unix_usec > 0:  # 0: the sender's Unix time is not set
                self.unix_minus_boot = msg.time_unix_usec / 1e6 - msg.time_boot_ms / 1000.0
            return None
        if mtype != "LOCAL_POSITION_NED":
            return None
        ned_p = np.array((msg.x, msg.y, msg.z), dtype=float)
        ned_v = np.array((msg.vx, msg.vy, msg.vz), dtype=float)
        if not (np.all(np.isfinite(ned_p)) and np.all(np.isfinite(ned_v))):
            return None
        p = frames.ned_to_enu(ned_p)
        if self.alt is not None:
            p[2] = self.alt  # AMSL: the world z and the ISA altitude
        v = frames.ned_to_enu(ned_v)
        a = np.zeros(3)
        t_ms = int(msg.time_boot_ms)
        last = self.last
        if last is not None:
            dt = (t_ms - last.time_boot_ms) / 1000.0
            if dt <= 0.0:
                return None  # duplicate (e.g. answered to a request) or out of order
            a = (v - last.v) / dt if dt < 1.0 else np.zeros(3)
        sample = VehicleSample(seq=0 if last is None else last.seq + 1, time_boot_ms=t_ms, received=now, p=p, v=v, a=a)
        self.last = sample
        return sample


# --------------------------------------------------------------------------- lockstep


class LockstepStepper:
    """The bridge's side of a lockstep flight: one agent step of ``period_ms`` in ``substeps``.

    The agent commands step k (its ``cmd_accel`` stamped k * period) once it holds its aircraft's
    state at k. The bridge flies it in substeps: at each substep boundary it sends the setpoint
    re-linearised (eq. 4) at the telemetry of that instant and a SYSTEM_TIME one substep later;
    the vehicle (``--lockstep``) integrates up to it and answers with its telemetry, which starts
    the next substep. Once the telemetry reaches (k + 1) * period the step is flown and the
    bridge publishes that state as step k + 1. The exchange is idempotent: a SYSTEM_TIME whose
    answer was lost is re-sent after ``resend`` s, and a command for a step already flown only
    asks the bridge to publish its end state again (the agent re-sends while it waits).

    Time is counted in whole milliseconds, as MAVLink's ``time_boot_ms``.
    """

    def __init__(self, period_ms: int, substeps: int, resend: float = 0.2) -> None:
        if period_ms < 1 or substeps < 1 or period_ms % substeps:
            raise ValueError(
                f"lockstep: a period of {period_ms} ms does not split into {substeps} whole-millisecond substeps"
            )
        self.period_ms = period_ms
        self.sub_ms = period_ms // substeps
        self.resend = resend
        self.job: tuple[int, np.ndarray] | None = None  # (step k, commanded acceleration)
        self.inflight: tuple[int, float] | None = None  # (SYSTEM_TIME target [ms], monotonic time sent)

    def step_of(self, stamp: float) -> int:
        """The step k of a command stamped ``stamp`` s; ValueError when it is not k * period."""
        k = round(stamp * 1000.0 / self.period_ms)
        if k < 0 or abs(stamp * 1000.0 - k * self.period_ms) > 0.5:
            raise ValueError(f"stamp {stamp:.4f} s is not a whole step of the lockstep period {self.period_ms} ms")
        return k

    def request(self, k: int, u: np.ndarray, sample_ms: int | None) -> str:
        """A command for step ``k`` while the vehicle's latest telemetry is at ``sample_ms``.

        Returns ``"queued"`` (to be flown), ``"flown"`` (its end state exists: publish it again)
        or ``"ahead"`` (the vehicle has not reached step k: the command is refused)."""
        if sample_ms is not None and sample_ms >= (k + 1) * self.period_ms:
            return "flown"
        if sample_ms is not None and sample_ms < k * self.period_ms:
            return "ahead"
        if self.job is None or self.job[0] != k:
            self.inflight = None
        self.job = (k, np.asarray(u, dtype=float).copy())
        return "queued"

    def advance(self, sample_ms: int | None, now: float) -> tuple[int | None, int | None]:
        """What to do at telemetry ``sample_ms`` and monotonic ``now``: ``(target_ms, finished)``.

        ``target_ms``: send the setpoint at this sample and SYSTEM_TIME(target_ms) now (None:
        nothing to send). ``finished``: the step k + 1 whose state this sample is (None: none)."""
        if self.job is None or sample_ms is None:
            return None, None
        k = self.job[0]
        end = (k + 1) * self.period_ms
        if sample_ms >= end:
            self.job, self.inflight = None, None
            return None, k + 1
        target = min(end, (sample_ms // self.sub_ms + 1) * self.sub_ms)
        if self.inflight is not None and self.inflight[0] == target and now - self.inflight[1] < self.resend:
            return None, None  # asked already: wait for the answer
        self.inflight = (target, now)
        return target, None


# --------------------------------------------------------------------------- start-up


def guided_and_armed(hb: Message | None) -> tuple[bool, bool]:
    """(in GUIDED, armed) as a vehicle's HEARTBEAT reports them; (False, False) without one."""
    if hb is None:
        return False, False
    return hb.custom_mode == GUIDED, bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


class Startup:
    """GUIDED, then arm, each confirmed by COMMAND_ACK within ``ack_timeout`` s; re-sent until it is.

    Call :meth:`tick` often (from the I/O loop); it never blocks.  States: ``wait_heartbeat``,
    ``set_mode``, ``arm``, ``active``.  A lost link (no HEARTBEAT for ``link_timeout`` s) starts
    over; a vehicle that leaves GUIDED later (a pilot took over) is reported, not overridden.
    """

    def __init__(self, link: MavlinkLink, *, ack_timeout: float = 2.0, link_timeout: float = 3.0, log: LogFn) -> None:
        self.link = link
        self.ack_timeout = ack_timeout
        self.link_timeout = link_timeout
        self.log = log
        self.state = "wait_heartbeat"
        self.deadline = 0.0
        self.attempts = 0
        self.active_since = math.inf
        self._warned_mode = False

    @property
    def active(self) -> bool:
        return self.state == "active"

    def _send(self, now: float) -> None:
        self.attempts += 1
        self.deadline = now + self.ack_timeout
        if self.state == "set_mode":
            self.link.request_mode(GUIDED)
            self.log(f"requesting GUIDED (attempt {self.attempts})")
        else:
            self.link.request_arm(True)
            self.log(f"arming (attempt {self.attempts})")

    def _enter(self, state: str, now: float) -> None:
        self.state = state
        self.attempts = 0
        if state in ("set_mode", "arm"):
            self._send(now)
        elif state == "active":
            self.active_since = now
            self.log("vehicle acknowledged GUIDED and arming: streaming attitude setpoints")

    def tick(self, now: float) -> None:
        hb = self.link.get("HEARTBEAT")
        if not self.link.connected(self.link_timeout):
            if self.state != "wait_heartbeat":
                self.log(f"vehicle heartbeat lost for {self.link_timeout:g} s: waiting for it")
                self.state = "wait_heartbeat"
            return
        guided, armed = guided_and_armed(hb)
        if self.state == "wait_heartbeat":
            self.log(f"vehicle heartbeat: system {self.link.vehicle_sysid}, mode {hb.custom_mode}, armed {armed}")
            self._enter("set_mode", now)
            return
        if self.state in ("set_mode", "arm"):
            command = mavlink.MAV_CMD_DO_SET_MODE if self.state == "set_mode" else mavlink.MAV_CMD_COMPONENT_ARM_DISARM
            result = self.link.take_ack(command)
            if result == mavlink.MAV_RESULT_ACCEPTED:
                self.log(f"{'GUIDED' if self.state == 'set_mode' else 'arming'} acknowledged")
                self._enter("arm" if self.state == "set_mode" else "active", now)
                return
            if result is not None:
                self.log(f"{self.state}: vehicle answered MAV_RESULT {result}; retrying in {self.ack_timeout:g} s")
            elif now >= self.deadline:
                self.log(f"{self.state}: no COMMAND_ACK within {self.ack_timeout:g} s; retrying")
            else:
                return
            self._send(now)
            return
        if self.state == "active":
            if self.link.latest["HEARTBEAT"][1] < self.active_since:
                return  # the heartbeat predates the ACKs: judge the next one
            if not (guided and armed):
                if not self._warned_mode:
                    self._warned_mode = True
                    self.log(f"vehicle left GUIDED/armed (mode {hb.custom_mode}, armed {armed}): not overriding")
            else:
                self._warned_mode = False
