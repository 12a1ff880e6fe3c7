"""Frames and the attitude encoding shared by the bridge and the vehicle (paper eqs. 1-4). ROS-free.

World frame of the stack: ``x`` east, ``y`` north, ``z`` = ``h`` up (ENU-like); the model's
heading ``chi`` is measured from +x towards +y (eq. 1: ``xdot = V cos(gamma) cos(chi)``).
MAVLink uses NED (x north, y east, z down) for positions and velocities and the body frame FRD
(forward, right, down) for attitude, with Euler angles roll, pitch, yaw (ZYX, yaw from north
towards east).  Hence:

* vectors: ``(n, e, d) = (y, x, -z)`` and back (the map is its own inverse);
* yaw: ``psi = pi/2 - chi``;
* bank: eq. 2 gives ``chidot = g n sin(phi) / (V cos(gamma))``, so ``phi > 0`` turns from +x
  towards +y, i.e. *left* (counter-clockwise seen from above).  A MAVLink roll > 0 is right
  wing down (a right turn, yaw increasing).  So ``roll = -phi``.  Getting this sign wrong makes
  every turn go the other way on a real autopilot; :func:`bank_to_roll` is the one place
  that knows it.
* pitch: the aircraft flies at angle of attack ``alpha`` above its velocity, so the pitch
  attitude that realises load factor ``n`` is ``theta = gamma + alpha`` with ``alpha`` from the
  linear lift curve at ``CL = n m g / (q S)`` (:func:`formation_core.flight.angle_of_attack`).
  This is the usual zero-sideslip approximation (Euler roll = bank about the velocity, exact
  when wings are level); the vehicle decodes with the same relation, so the pair is an exact
  inverse (test_roundtrip.py).
* thrust: ``T / T_max`` clipped to [0, 1] (SET_ATTITUDE_TARGET.thrust).

Equation numbers are those of "Affine Formation Maneuver Control for Multi-Agent Based on
Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from formation_core.atmosphere import density
from formation_core.flight import Airframe, Controls, angle_of_attack
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: WGS-84 equatorial radius, used for the flat-earth local <-> geodetic map [m].
EARTH_RADIUS = 6378137.0


# --------------------------------------------------------------------------- vectors


def enu_to_ned(v: ArrayLike) -> FloatArray:
    """World (x east, y north, z up) -> NED (north, east, down); last axis of length 3."""
    a = np.asarray(v, dtype=float)
    return np.stack((a[..., 1], a[..., 0], -a[..., 2]), axis=-1)


def ned_to_enu(v: ArrayLike) -> FloatArray:
    """NED (north, east, down) -> world (x east, y north, z up); last axis of length 3."""
    a = np.asarray(v, dtype=float)
    return np.stack((a[..., 1], a[..., 0], -a[..., 2]), axis=-1)


def wrap_pi(angle: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    a = math.remainder(float(angle), 2.0 * math.pi)
    return math.pi if a == -math.pi else a


def heading_to_yaw(chi: float) -> float:
    """Model heading chi (from +x = east towards +y = north) -> NED yaw psi = pi/2 - chi, in (-pi, pi]."""
    return wrap_pi(math.pi / 2.0 - chi)


def yaw_to_heading(psi: float) -> float:
    """NED yaw psi (from north towards east) -> model heading chi = pi/2 - psi, in (-pi, pi]."""
    return wrap_pi(math.pi / 2.0 - psi)


def bank_to_roll(phi: float) -> float:
    """Model bank phi of eq. 2 (> 0 turns left in this frame) -> MAVLink roll (> 0 right wing down)."""
    return -float(phi)


def roll_to_bank(roll: float) -> float:
    """MAVLink roll (> 0 right wing down) -> model bank phi of eq. 2."""
    return -float(roll)


# --------------------------------------------------------------------------- quaternion


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Quaternion ``(w, x, y, z)`` rotating NED into body FRD for ZYX Euler angles (MAVLink convention)."""
    cr, sr = math.cos(roll / 2.0), math.sin(roll / 2.0)
    cp, sp = math.cos(pitch / 2.0), math.sin(pitch / 2.0)
    cy, sy = math.cos(yaw / 2.0), math.sin(yaw / 2.0)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quaternion_to_euler(q: ArrayLike) -> tuple[float, float, float]:
    """ZYX Euler angles ``(roll, pitch, yaw)`` [rad] of quaternion ``(w, x, y, z)`` (normalised first).

    Raises:
        ValueError: ``q`` is not 4 finite numbers or has (near) zero norm.
    """
    a = np.asarray(q, dtype=float).ravel()
    if a.shape != (4,) or not np.all(np.isfinite(a)):
        raise ValueError(f"q: must be 4 finite numbers, got {a.tolist()}")
    norm = float(np.linalg.norm(a))
    if norm < 1e-6:
        raise ValueError(f"q: zero quaternion (norm {norm:g})")
    w, x, y, z = (float(c) for c in a / norm)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


# --------------------------------------------------------------------------- lift model


def pitch_for_load_factor(n: float, V: float, gamma: float, h: float, airframe: Airframe) -> float:
    """Pitch attitude ``theta = gamma + alpha`` realising load factor ``n`` (``alpha`` at CL = n m g / (q S))."""
    return float(gamma + angle_of_attack(V, h, n, airframe))


def load_factor_for_pitch(theta: float, V: float, gamma: float, h: float, airframe: Airframe) -> float:
    """Load factor of pitch attitude ``theta`` at path angle ``gamma`` (inverse of :func:`pitch_for_load_factor`).

    ``alpha = theta - gamma``, ``CL = cl0 + cl_alpha alpha``, ``n = CL q S / (m g)``.  No stall
    limit is applied here (:func:`formation_core.flight.saturate_controls` does that).
    """
    alpha = theta - gamma
    cl = airframe.cl0 + airframe.cl_alpha * alpha
    qS = 0.5 * float(density(h)) * V * V * airframe.wing_area
    return float(cl * qS / airframe.weight)


def throttle_floor(airframe: Airframe) -> float:
    """Lowest normalised thrust: 0, or ``thrust_min / thrust_max`` < 0 for a reversible propeller."""
    return float(airframe.thrust_min / airframe.thrust_max)


def normalize_thrust(thrust: float, airframe: Airframe) -> float:
    """``T / T_max`` clipped to [throttle_floor, 1] (SET_ATTITUDE_TARGET.thrust: 0..1, or -1..1
    "for vehicles capable of reverse thrust")."""
    return float(min(1.0, max(throttle_floor(airframe), thrust / airframe.thrust_max)))


def denormalize_thrust(throttle: float, airframe: Airframe) -> float:
    """Thrust [N] of a normalised throttle (clipped to [throttle_floor, 1] first)."""
    return float(min(1.0, max(throttle_floor(airframe), throttle)) * airframe.thrust_max)


# --------------------------------------------------------------------------- the wire encoding


class AttitudeCommand(NamedTuple):
    """What SET_ATTITUDE_TARGET carries: quaternion NED -> FRD ``(w, x, y, z)`` and normalised thrust."""

    q: tuple[float, float, float, float]
    roll: float
    pitch: float
    yaw: float
    thrust: float


def encode_controls(
    controls: Controls, V: float, gamma: float, chi: float, h: float, airframe: Airframe
) -> AttitudeCommand:
    """Controls (phi, n, T) of eq. 4 at the state (V, gamma, chi, h) -> attitude setpoint.

    ``roll = -phi``, ``pitch = gamma + alpha(n)``, ``yaw = pi/2 - chi`` (the current heading:
    a fixed-wing turns through bank, the yaw is informative), ``thrust = T / T_max``.
    """
    roll = bank_to_roll(float(controls.phi))
    pitch = pitch_for_load_factor(float(controls.n), V, gamma, h, airframe)
    yaw = heading_to_yaw(chi)
    return AttitudeCommand(
        q=euler_to_quaternion(roll, pitch, yaw),
        roll=roll,
        pitch=pitch,
        yaw=yaw,
        thrust=normalize_thrust(float(controls.thrust), airframe),
    )


def decode_attitude(q: ArrayLike, throttle: float, V: float, gamma: float, h: float, airframe: Airframe) -> Controls:
    """Attitude setpoint -> controls (phi, n, T) of eq. 2 at the vehicle's state, as the vehicle applies them.

    ``phi = -roll``, ``n`` from ``alpha = pitch - gamma`` through the lift curve, ``T = throttle T_max``.
    No limits are applied (the vehicle clips with :func:`formation_core.flight.saturate_controls`).
    """
    roll, pitch, _ = quaternion_to_euler(q)
    return Controls(
        phi=roll_to_bank(roll),
        n=load_factor_for_pitch(pitch, V, gamma, h, airframe),
        thrust=denormalize_thrust(throttle, airframe),
    )


# --------------------------------------------------------------------------- geodetic


def local_to_geodetic(north: float, east: float, lat0_deg: float, lon0_deg: float) -> tuple[float, float]:
    """Flat-earth map of a local NED offset from home to latitude / longitude [deg] (good to ~1e-6 within 10 km)."""
    lat = lat0_deg + math.degrees(north / EARTH_RADIUS)
    lon = lon0_deg + math.degrees(east / (EARTH_RADIUS * math.cos(math.radians(lat0_deg))))
    return lat, lon


def geodetic_to_local(lat_deg: float, lon_deg: float, lat0_deg: float, lon0_deg: float) -> tuple[float, float]:
    """Inverse of :func:`local_to_geodetic`: (north, east) [m] of a latitude / longitude relative to home."""
    north = math.radians(lat_deg - lat0_deg) * EARTH_RADIUS
    east = math.radians(lon_deg - lon0_deg) * EARTH_RADIUS * math.cos(math.radians(lat0_deg))
    return north, east
