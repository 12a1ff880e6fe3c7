"""The inner loop of a JSBSim vehicle in GUIDED: attitude setpoints -> control surfaces, as ArduPlane flies them.

ROS-free and MAVLink-free. SET_ATTITUDE_TARGET carries roll, pitch and thrust; ArduPlane's
GUIDED attitude mode flies them through its attitude controllers (``AP_RollController``,
``AP_PitchController``, ``AP_YawController``), which this module follows in structure:

* **roll**: angle error -> rate demand ``p_d = (roll_sp - roll) / roll_tau``, limited to
  ``roll_rate_max``; rate loop ``aileron = s^2 (roll_ff p_d + roll_p (p_d - p)) + I``, the
  integrator ``I += s^2 roll_i (p_d - p) dt`` clamped to ``roll_imax``; ``s`` is the speed
  scaler ``scaling_speed / airspeed`` (clamped to [0.5, 2]): a surface's moment grows with the
  dynamic pressure, so the same rate needs less deflection at speed.
* **pitch**: ``q_d = (pitch_sp - pitch) / pitch_tau + q_turn``, limited to ``pitch_rate_max``,
  where ``q_turn = cos(pitch) g / V tan(roll) sin(roll)`` is the body pitch rate of a level
  coordinated turn (ArduPlane's roll feed-forward to the pitch loop, ``_get_coordination_rate_offset``),
  so a banked aircraft keeps its nose up without waiting for the integrator; the same PI+FF rate
  loop gives the elevator (JSBSim's elevator command is positive nose *down*: the sign flips).
* **yaw**: a yaw damper and turn coordinator, ``rudder_right = yaw_damp (r_turn - r) + yaw_beta beta + I``
  with ``r_turn = g / V sin(roll) cos(pitch)`` (the yaw rate of the coordinated turn) and an
  integrator on the sideslip ``beta`` (ArduPlane integrates the lateral acceleration; in a
  steady turn both vanish together).
* **throttle**: the setpoint's thrust, slew-limited to ``throttle_slew`` per second (a piston
  engine's throttle linkage; ArduPlane's THR_SLEWRATE).

All surface outputs are normalised to [-1, 1] (JSBSim's ``fcs/*-cmd-norm``); integrators stop
winding when their output saturates. Gains are per aircraft, in a YAML file next to the
airframes (``scenarios/airframes/<aircraft>_autopilot.yaml``), loaded by :meth:`AutopilotGains.from_yaml`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml
from formation_core.errors import ScenarioError

from formation_core import validation
from mavlink_bridge.jsbsim_fdm import FdmState

G = 9.80665


@dataclass(frozen=True)
class AutopilotGains:
    """Gains of :class:`Autopilot` (SI units, radians, seconds; outputs normalised surfaces)."""

    roll_tau: float = 0.5
    roll_rate_max: float = math.radians(45.0)
    roll_p: float = 0.4
    roll_i: float = 0.3
    roll_ff: float = 0.6
    roll_imax: float = 0.3
    pitch_tau: float = 0.5
    pitch_rate_max: float = math.radians(20.0)
    pitch_p: float = 1.0
    pitch_i: float = 1.0
    pitch_ff: float = 0.5
    pitch_imax: float = 0.6
    yaw_damp: float = 1.0
    yaw_beta: float = 1.0
    yaw_i: float = 0.5
    yaw_imax: float = 0.3
    throttle_slew: float = 2.0
    scaling_speed: float = 45.0
    name: str = "default"

    @classmethod
    def from_mapping(cls, data: Any, where: str = "autopilot", source: str = "") -> AutopilotGains:
        """Gains from a mapping (a parsed YAML file); unknown, non-numeric or non-positive values
        raise ValueError naming ``<where>.<key>`` and the file."""
        suffix = f" (in {source})" if source else ""
        known = sorted(f.name for f in fields(cls))
        values: dict[str, Any] = {}
        try:
            validation.mapping(data, where)
            for key, value in data.items():
                if key in ("description", "step_responses"):
                    continue
                if key not in known:
                    hint = validation.suggest(key, known)
                    raise ScenarioError(f"{where}.{key}", f"unknown autopilot gain{hint}; known: {', '.join(known)}")
                if key == "name":
                    values[key] = validation.string(value, f"{where}.{key}")
                elif key.endswith(("_tau", "_rate_max", "scaling_speed")):
                    values[key] = validation.number(value, f"{where}.{key}", gt=0.0)
                else:
                    values[key] = validation.number(value, f"{where}.{key}", ge=0.0)
        except ScenarioError as exc:
            raise validation.in_source(exc, suffix) from None
        return cls(**values)

    @classmethod
    def from_yaml(cls, path: str | Path) -> AutopilotGains:
        path = Path(path)
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise ValueError(f"autopilot: cannot read gains file {path}: {exc.strerror or exc}") from None
        except yaml.YAMLError as exc:
            raise ValueError(f"autopilot: invalid YAML in {path}: {exc}") from None
        return cls.from_mapping(data, source=str(path))


@dataclass
class Surfaces:
    """Normalised surface and throttle commands (JSBSim's signs: elevator > 0 nose down, rudder > 0 yaw left)."""

    aileron: float = 0.0
    elevator: float = 0.0
    rudder: float = 0.0
    throttle: float = 0.0


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class _RateLoop:
    """ArduPilot-style rate loop: out = s^2 (ff r_d + p (r_d - r)) + I (anti-windup at saturation)."""

    def __init__(self, p: float, i: float, ff: float, imax: float) -> None:
        self.p, self.i, self.ff, self.imax = p, i, ff, imax
        self.integrator = 0.0

    def update(self, desired: float, actual: float, scaler2: float, dt: float) -> float:
        error = desired - actual
        base = scaler2 * (self.ff * desired + self.p * error)
        out = base + self.integrator
        if -1.0 < out < 1.0 or (out >= 1.0 and error < 0.0) or (out <= -1.0 and error > 0.0):
            self.integrator = _clamp(self.integrator + scaler2 * self.i * error * dt, -self.imax, self.imax)
        return _clamp(base + self.integrator, -1.0, 1.0)


class Autopilot:
    """Roll, pitch and yaw controllers plus the throttle channel of one aircraft (see the module docstring).

    Args:
        gains: :class:`AutopilotGains`.
        elevator_trim: the elevator the trim found (its pitch integrator starts there, so the
            first setpoint does not start from a nose-down elevator).
    """

    def __init__(self, gains: AutopilotGains, elevator_trim: float = 0.0) -> None:
        self.gains = gains
        g = gains
        self.roll = _RateLoop(g.roll_p, g.roll_i, g.roll_ff, g.roll_imax)
        self.pitch = _RateLoop(g.pitch_p, g.pitch_i, g.pitch_ff, g.pitch_imax)
        self.pitch.integrator = _clamp(-elevator_trim, -g.pitch_imax, g.pitch_imax)
        self.yaw_integrator = 0.0
        self.throttle = 0.0

    def update(self, dt: float, roll_sp: float, pitch_sp: float, throttle_sp: float, st: FdmState) -> Surfaces:
        """Surfaces for one control step of ``dt`` s towards (roll, pitch) [rad] and throttle [0..1]."""
        g = self.gains
        V = max(st.airspeed, 1.0)
        s = _clamp(g.scaling_speed / V, 0.5, 2.0)
        s2 = s * s
        roll_err = math.remainder(roll_sp - st.roll, 2.0 * math.pi)
        p_d = _clamp(roll_err / g.roll_tau, -g.roll_rate_max, g.roll_rate_max)
        aileron = self.roll.update(p_d, float(st.rates[0]), s2, dt)
        bank = _clamp(st.roll, -math.radians(80.0), math.radians(80.0))
        q_turn = math.cos(st.pitch) * G / V * math.tan(bank) * math.sin(bank)
        q_d = _clamp((pitch_sp - st.pitch) / g.pitch_tau + q_turn, -g.pitch_rate_max, g.pitch_rate_max + abs(q_turn))
        nose_up = self.pitch.update(q_d, float(st.rates[1]), s2, dt)
        r_turn = G / V * math.sin(bank) * math.cos(st.pitch)
        yaw_err = r_turn - float(st.rates[2])
        base = s2 * (g.yaw_damp * yaw_err + g.yaw_beta * st.beta)
        yaw_right = base + self.yaw_integrator
        if -1.0 < yaw_right < 1.0:
            self.yaw_integrator = _clamp(self.yaw_integrator + s2 * g.yaw_i * st.beta * dt, -g.yaw_imax, g.yaw_imax)
        yaw_right = _clamp(base + self.yaw_integrator, -1.0, 1.0)
        step = g.throttle_slew * dt
        self.throttle = _clamp(_clamp(throttle_sp, 0.0, 1.0), self.throttle - step, self.throttle + step)
        return Surfaces(aileron=aileron, elevator=-nose_up, rudder=-yaw_right, throttle=self.throttle)
