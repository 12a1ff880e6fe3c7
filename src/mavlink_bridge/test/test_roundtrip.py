"""Bridge encoding -> vehicle decoding realises the commanded acceleration (eqs. 1-4). No sockets.

The bridge computes the controls of the corrected eq. 4 at a state and encodes them as
SET_ATTITUDE_TARGET (roll = -phi, pitch = gamma + alpha(n), thrust = T / T_max); the vehicle
decodes them at the same state (phi, n from the lift curve, T) and flies eq. 2.  The inertial
acceleration of the model must then equal the command (eq. 3 / eq. 5).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from formation_core.flight import Controls, default_airframe, path_frame, point_mass_derivatives
from mavlink_bridge.bridge import Limits, StateEstimator, altitude_hold_accel, compute_setpoint
from mavlink_bridge.link import ATTITUDE_THRUST_MASK, MavCodec
from mavlink_bridge.vehicle_model import GUIDED, VehicleModel

from mavlink_bridge import frames

AF = default_airframe()
#: Bridge limits wider than the airframe's pitch range, so that only the airframe limits apply.
LOOSE = Limits(bank_max=AF.bank_max, n_min=AF.n_min, n_max=AF.n_max, pitch_min=-1.4, pitch_max=1.4)


def inertial_accel(state: np.ndarray, controls: Controls) -> np.ndarray:
    """d(V e_V)/dt of the point-mass model (eqs. 1-2) under ``controls``."""
    d = point_mass_derivatives(state, controls, AF)
    V, gamma, chi = state[3], state[4], state[5]
    e_v, e_g, e_c = path_frame(gamma, chi)
    return d[3] * e_v + V * d[4] * e_g + V * math.cos(gamma) * d[5] * e_c


def feasible_cases(seed: int, count: int):
    """Random states (|gamma| <= 20 deg) and commands the airframe can fly without any limit."""
    rng = np.random.default_rng(seed)
    found = 0
    while found < count:
        V = rng.uniform(22.0, 60.0)
        gamma = math.radians(rng.uniform(-20.0, 20.0))
        chi = rng.uniform(-math.pi, math.pi)
        h = rng.uniform(0.0, 3000.0)
        u = rng.normal(0.0, 2.5, 3)
        result = compute_setpoint(u, V, gamma, chi, h, AF, LOOSE)
        if result.saturated:
            continue
        found += 1
        yield np.array((rng.uniform(-1e3, 1e3), rng.uniform(-1e3, 1e3), h, V, gamma, chi)), u, result


def vehicle_at(state: np.ndarray) -> VehicleModel:
    return VehicleModel(AF, state, armed=True, mode=GUIDED)


def test_roundtrip_realises_commanded_acceleration():
    worst = 0.0
    for state, u, result in feasible_cases(seed=5, count=300):
        vehicle = vehicle_at(state)
        assert vehicle.set_setpoint(result.command.q, result.command.thrust, now=0.0)
        flown = vehicle.guided_controls(state)
        error = float(np.max(np.abs(inertial_accel(state, flown) - u)))
        worst = max(worst, error)
    assert worst < 1e-6, f"worst acceleration error {worst:g} m/s^2"


def test_roundtrip_through_mavlink_frames_float32():
    """The same through real SET_ATTITUDE_TARGET frames: float32 quaternion / thrust bound the error."""
    bridge = MavCodec(1, 191)
    vehicle_codec = MavCodec(1, 1)
    worst = 0.0
    for state, u, result in feasible_cases(seed=6, count=100):
        msg = bridge.mav.set_attitude_target_encode(
            0, 1, 1, ATTITUDE_THRUST_MASK, list(result.command.q), 0.0, 0.0, 0.0, result.command.thrust
        )
        (decoded,) = vehicle_codec.decode_datagram(bridge.encode(msg))
        vehicle = vehicle_at(state)
        vehicle.set_setpoint(tuple(decoded.q), decoded.thrust, now=0.0)
        worst = max(worst, float(np.max(np.abs(inertial_accel(state, vehicle.guided_controls(state)) - u))))
    # float32 angles carry ~6e-8 rad; through dn/dalpha = cl_alpha q S / (m g) (up to ~70 here) that is
    # a few 1e-5 m/s^2 of acceleration.
    assert worst < 1e-4, f"worst acceleration error {worst:g} m/s^2"


def test_encoding_conventions():
    # heading east (chi = 0) is NED yaw 90 deg; north (chi = 90 deg) is yaw 0
    assert frames.heading_to_yaw(0.0) == pytest.approx(math.pi / 2)
    assert frames.heading_to_yaw(math.pi / 2) == pytest.approx(0.0)
    assert frames.yaw_to_heading(frames.heading_to_yaw(2.5)) == pytest.approx(2.5)
    # world (east, north, up) <-> NED (north, east, down)
    np.testing.assert_allclose(frames.enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_allclose(frames.ned_to_enu(frames.enu_to_ned([1.0, 2.0, 3.0])), [1.0, 2.0, 3.0])
    # quaternion <-> Euler
    for angles in [(0.3, -0.2, 2.0), (-0.7, 0.4, -3.0), (0.0, 0.0, 0.0)]:
        np.testing.assert_allclose(frames.quaternion_to_euler(frames.euler_to_quaternion(*angles)), angles, atol=1e-12)
    # pitch <-> load factor through the lift curve
    theta = frames.pitch_for_load_factor(1.7, 35.0, 0.1, 500.0, AF)
    assert frames.load_factor_for_pitch(theta, 35.0, 0.1, 500.0, AF) == pytest.approx(1.7, rel=1e-12)
    assert frames.normalize_thrust(250.0, AF) == 1.0 and frames.normalize_thrust(-5.0, AF) == 0.0


def test_positive_roll_turns_right():
    """MAVLink roll > 0 (right wing down) must make the NED yaw grow: chi of eq. 2 decreases."""
    state = np.array((0.0, 0.0, 500.0, 40.0, 0.0, 0.3))
    vehicle = vehicle_at(state)
    theta = frames.pitch_for_load_factor(1.2, 40.0, 0.0, 500.0, AF)
    vehicle.set_setpoint(frames.euler_to_quaternion(0.5, theta, 0.0), 0.7, now=0.0)
    c = vehicle.guided_controls(state)
    assert c.phi == pytest.approx(-0.5)
    chi_dot = point_mass_derivatives(state, c, AF)[5]
    assert chi_dot < 0.0  # heading from +x towards +y decreases = yaw from north towards east grows
    # and the bridge asks for negative roll to turn left (towards +y from +x)
    left = compute_setpoint(np.array((0.0, 3.0, 0.0)), 40.0, 0.0, 0.0, 500.0, AF, LOOSE)
    assert left.command.roll < 0.0 and left.controls.phi > 0.0


def test_closed_loop_integration_tracks_constant_command():
    """Bridge re-solving eq. 4 at every 100 Hz step: the RK4-integrated velocity follows v0 + u t."""
    state = np.array((0.0, 0.0, 800.0, 40.0, math.radians(5.0), 1.0))
    vehicle = vehicle_at(state)
    u = np.array((0.4, -0.6, 0.3))
    v0 = vehicle.velocity_world()
    dt, steps = 0.01, 100
    for k in range(steps):
        x = vehicle.state
        r = compute_setpoint(u, x[3], x[4], x[5], x[2], AF, LOOSE)
        assert not r.saturated
        vehicle.set_setpoint(r.command.q, r.command.thrust, now=k * dt)
        vehicle.step(dt, now=k * dt)
    drift = vehicle.velocity_world() - (v0 + u * dt * steps)
    # the pitch-attitude hold lets n follow gamma within a step: O(dt) drift per second
    assert float(np.max(np.abs(drift))) < 0.02, f"velocity drift {drift}"


def test_limits_clip_and_report():
    hard_turn = compute_setpoint(np.array((0.0, 30.0, 0.0)), 40.0, 0.0, 0.0, 500.0, AF, Limits.from_airframe(AF))
    assert hard_turn.saturated
    assert abs(hard_turn.controls.phi) == pytest.approx(AF.bank_max)
    assert 0.0 <= hard_turn.command.thrust <= 1.0
    tight = Limits(bank_max=0.2, n_min=0.5, n_max=1.5, pitch_min=-0.1, pitch_max=0.1, throttle_max=0.5)
    r = compute_setpoint(np.array((5.0, 10.0, 8.0)), 40.0, 0.0, 0.0, 500.0, AF, tight)
    assert abs(r.controls.phi) <= 0.2 + 1e-12 and 0.5 - 1e-9 <= r.controls.n <= 1.5 + 1e-9
    assert -0.1 - 1e-12 <= r.command.pitch <= 0.1 + 1e-12 and r.command.thrust <= 0.5
    assert r.saturated and r.clipped


def test_state_estimator_world_frame_and_acceleration():
    """LOCAL_POSITION_NED -> world (x east, y north, z up); acceleration from successive velocity samples."""
    codec = MavCodec(1, 1)
    est = StateEstimator()
    est.update(codec.mav.global_position_int_encode(0, 0, 0, 812_500, 812_500, 0, 0, 0, 0), 0.0)
    first = est.update(codec.mav.local_position_ned_encode(1000, 30.0, 20.0, -812.0, 10.0, 5.0, -1.0), 0.0)
    assert first is not None and first.seq == 0
    np.testing.assert_allclose(first.p, (20.0, 30.0, 812.5))  # z from GLOBAL_POSITION_INT.alt (AMSL)
    np.testing.assert_allclose(first.v, (5.0, 10.0, 1.0))
    np.testing.assert_allclose(first.a, 0.0)
    assert est.update(codec.mav.local_position_ned_encode(1000, 30.0, 20.0, -812.0, 10.0, 5.0, -1.0), 0.0) is None
    second = est.update(codec.mav.local_position_ned_encode(1020, 30.2, 20.1, -812.0, 10.02, 5.04, -1.0), 0.02)
    np.testing.assert_allclose(second.a, (2.0, 1.0, 0.0), atol=1e-4)
    V, gamma, chi = second.path()
    assert math.isclose(V, float(np.linalg.norm(second.v)))
    assert chi == pytest.approx(math.atan2(10.02, 5.04)) and gamma > 0.0


def test_state_estimator_dates_samples_by_the_vehicles_system_time():
    """SYSTEM_TIME pairs the vehicle's time_boot_ms with a Unix time: a sample's time_boot_ms then
    dates it on the Unix time line; a SYSTEM_TIME without a Unix time (0) is no clock."""
    codec = MavCodec(1, 1)
    est = StateEstimator()
    assert est.unix_time(2500) is None
    est.update(codec.mav.system_time_encode(0, 2000), 0.0)
    assert est.unix_time(2500) is None
    est.update(codec.mav.system_time_encode(1_700_000_000_500_000, 2000), 0.0)
    assert est.unix_time(2500) == pytest.approx(1_700_000_001.0, abs=1e-6)
    est.update(codec.mav.system_time_encode(1_700_000_001_600_000, 3000), 0.0)  # the clocks parted by 0.1 s
    assert est.unix_time(3500) == pytest.approx(1_700_000_002.1, abs=1e-6)


def test_altitude_hold_for_planar_scenarios():
    assert altitude_hold_accel(100.0, 0.0, 100.0) == 0.0
    assert altitude_hold_accel(90.0, 0.0, 100.0) > 0.0 > altitude_hold_accel(110.0, 0.0, 100.0)
    assert altitude_hold_accel(0.0, 0.0, 1000.0) == 2.0  # clipped
    assert altitude_hold_accel(100.0, 3.0, 100.0) < 0.0  # damps the climb


def test_reverse_thrust_realises_braking_beyond_drag_and_a_fixed_propeller_does_not():
    """A reversible propeller (airframe thrust_min < 0, negative normalised thrust on the wire)
    realises an along-track deceleration drag alone cannot; a fixed propeller coasts at -D/m."""
    import dataclasses

    reversible = dataclasses.replace(AF, thrust_min=-0.5 * AF.thrust_max)
    state = np.array((0.0, 0.0, 300.0, 45.0, 0.0, 0.4))
    e_v = path_frame(0.0, 0.4)[0]
    u = -4.0 * e_v  # brake at 4 m/s^2, level
    for airframe, realised in ((reversible, True), (AF, False)):
        limits = Limits.from_airframe(airframe)
        result = compute_setpoint(u, 45.0, 0.0, 0.4, 300.0, airframe, limits)
        msg_thrust = result.command.thrust
        vehicle = VehicleModel(airframe, state, armed=True, mode=GUIDED)
        assert vehicle.set_setpoint(result.command.q, msg_thrust, now=0.0)
        flown = vehicle.guided_controls(state)
        d = point_mass_derivatives(state, flown, airframe)
        if realised:
            assert msg_thrust < 0.0 and d[3] == pytest.approx(-4.0, abs=1e-9)
        else:
            assert msg_thrust == 0.0 and -4.0 < d[3] < -1.0  # drag only
