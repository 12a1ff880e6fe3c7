"""Lockstep MAVLink (``formation launch --plant mavlink`` in its default mode).

The bridge flies each agent step in substeps (:class:`LockstepStepper`); the vehicle
(``--lockstep``) integrates only up to the SYSTEM_TIME it is sent and then answers with its
telemetry. Oracles: the double integrator's exact step under a held acceleration (what the
agent's plan asks of the aircraft), and the vehicle model stepped directly in-process.
"""

from __future__ import annotations

import io
import socket
from pathlib import Path

import numpy as np
import pytest
from formation_core.flight import Airframe
from mavlink_bridge.bridge import LockstepStepper
from mavlink_bridge.link import GUIDED, MavCodec, MavlinkLink
from mavlink_bridge.lockstep_check import one_step_errors
from mavlink_bridge.process import VehicleProcess
from mavlink_bridge.vehicle import VehicleServer, build_parser
from mavlink_bridge.vehicle_model import VehicleModel
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_bridge import frames

AEROBATIC = Path(__file__).resolve().parents[3] / "scenarios" / "airframes" / "aerobatic.yaml"


# --------------------------------------------------------------------------- the bridge's schedule


def test_a_step_is_flown_in_whole_substeps_and_then_reported_as_the_next_step() -> None:
    st = LockstepStepper(period_ms=100, substeps=5)
    assert st.step_of(0.3) == 3
    assert st.request(3, np.array([1.0, 0.0, 0.0]), sample_ms=300) == "queued"
    targets = []
    sample = 300
    while True:
        target, finished = st.advance(sample, now=0.0)
        if finished is not None:
            break
        targets.append(target)
        sample = target  # the vehicle answers at the time it was sent
    assert targets == [320, 340, 360, 380, 400]
    assert finished == 4 and st.job is None


def test_an_unanswered_substep_is_asked_again_only_after_the_resend_time() -> None:
    st = LockstepStepper(period_ms=100, substeps=5, resend=0.2)
    st.request(0, np.zeros(3), sample_ms=0)
    assert st.advance(0, now=10.0) == (20, None)
    assert st.advance(0, now=10.1) == (None, None)  # still waiting for the answer
    assert st.advance(0, now=10.25) == (20, None)  # lost: asked again


def test_commands_for_flown_future_or_misaligned_steps() -> None:
    st = LockstepStepper(period_ms=100, substeps=5)
    assert st.request(2, np.zeros(3), sample_ms=300) == "flown"  # its end state exists: publish it again
    assert st.request(5, np.zeros(3), sample_ms=300) == "ahead"
    assert st.job is None
    with pytest.raises(ValueError, match="not a whole step of the lockstep period 100 ms"):
        st.step_of(0.1234)
    with pytest.raises(ValueError, match="does not split into 3 whole-millisecond substeps"):
        LockstepStepper(period_ms=100, substeps=3)


# --------------------------------------------------------------------------- bridge + vehicle, no sockets


def lockstep_server(state: str, *extra: str) -> VehicleServer:
    args = build_parser().parse_args(
        ["--lockstep", "--listen", "udp:127.0.0.1:0", "--airframe", str(AEROBATIC), f"--initial={state}", *extra]
    )
    return VehicleServer(args, out=io.StringIO())


def test_out_addresses_are_resolved_once_and_an_unresolvable_one_is_named() -> None:
    """``--out`` host names are looked up when the vehicle starts, not for every datagram it
    sends (a look-up per datagram cost 94 ms each here); one that does not resolve is an error
    naming the option."""
    server = lockstep_server("0,0,300,38,0", "--out", "udpout:localhost:14999")
    try:
        assert server.outs == [("127.0.0.1", 14999)]
    finally:
        server.sock.close()
    with pytest.raises(ValueError, match=r"--out 'udpout:no-such-host\.invalid:14999': cannot resolve"):
        lockstep_server("0,0,300,38,0", "--out", "udpout:no-such-host.invalid:14999")


def test_one_step_through_the_substeps_realises_the_held_acceleration() -> None:
    """The aircraft, re-linearised (eq. 4) at each 20 ms substep's state, ends one 0.1 s step
    where the double integrator does under the commanded acceleration: p0 + v0 h + u h^2 / 2."""
    errors = one_step_errors(AEROBATIC, substeps=5, cases=40, seed=7, period_ms=100)
    assert errors.end_ms == {100} and errors.end_t == pytest.approx([0.1] * 40, abs=1e-12)
    # measured 0.60 mm and 1.28 cm/s at |u| up to 21 m/s^2 (`benchmarks/mavlink_lockstep.py substeps
    # --seed 7`, these very cases): the controls are held over each substep
    assert errors.position < 2e-3, f"position {errors.position} m off the double integrator after one step"
    assert errors.velocity < 3e-2, f"velocity {errors.velocity} m/s off the double integrator after one step"


def test_system_time_advances_the_model_exactly_as_stepping_it_directly() -> None:
    server = lockstep_server("10,-20,300,38,0.7", "--armed", "--mode", str(GUIDED))
    twin = VehicleModel(Airframe.from_yaml(AEROBATIC), np.array([10, -20, 300, 38, 0, 0.7]), armed=True, mode=GUIDED)
    try:
        server.on_system_time(250)  # 25 physics steps of 10 ms, no setpoint: the hold
        for _ in range(25):
            twin.step(0.01, twin.t)
        assert server.sim_ms == 250
        np.testing.assert_allclose(server.model.state, twin.state, rtol=0, atol=1e-12)
        server.on_system_time(250)  # a repeat: no advance
        server.on_system_time(245)  # the past: no advance
        np.testing.assert_allclose(server.model.state, twin.state, rtol=0, atol=1e-12)
        server.on_system_time(250 + 60_000)  # a minute ahead: refused, named
        assert server.sim_ms == 250 and server.stats()["invalid"] == 1
    finally:
        server.sock.close()


def test_a_substep_asked_again_does_not_change_the_flight() -> None:
    """The bridge re-sends a substep's SET_ATTITUDE_TARGET + SYSTEM_TIME when the answer is late
    (a loaded machine): the vehicle then holds two setpoints between two physics steps. The
    flight must be that of the same setpoints sent once (oracle: a twin vehicle that got each
    substep once), to the bit, or a lockstep launch is not a function of its inputs."""
    start = "10,-20,300,38,0.7"
    once, twice = (lockstep_server(start, "--armed", "--mode", str(GUIDED)) for _ in range(2))
    companion = MavCodec(1, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER, key=None, link_id=1)
    # the companion's address: a bound loopback socket that takes the vehicles' answers (a host
    # name here costs a resolver look-up per datagram: 94 ms each, 100 s for this test)
    answers = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    answers.bind(("127.0.0.1", 0))
    rng = np.random.default_rng(3)

    def deliver(server: VehicleServer, *msgs) -> None:
        for msg in msgs:
            for decoded in server.codec.decode_datagram(companion.encode(msg)):
                server.handle(decoded, answers.getsockname(), 0.0)

    try:
        last = None
        for k in range(60):  # 60 substeps of 20 ms, each setpoint a new bank / pitch / throttle
            roll, pitch = rng.uniform(-0.4, 0.4), rng.uniform(-0.05, 0.12)
            q = frames.euler_to_quaternion(roll, pitch, 0.0)
            sp = companion.mav.set_attitude_target_encode(20 * k, 1, 1, 0, q, 0, 0, 0, float(rng.uniform(0.3, 0.8)))
            st = companion.mav.system_time_encode(0, 20 * (k + 1))
            if last is not None:
                deliver(twice, *last)  # the previous substep asked again: its time is reached, no advance
            deliver(once, sp, st)
            deliver(twice, sp, st)
            last = (sp, companion.mav.system_time_encode(0, 20 * k))
        assert once.sim_ms == twice.sim_ms == 1200
        assert twice.counters["setpoints"] == once.counters["setpoints"] + 59
        np.testing.assert_array_equal(twice.model.state, once.model.state)
    finally:
        once.sock.close()
        twice.sock.close()
        answers.close()


# --------------------------------------------------------------------------- the vehicle on loopback


def test_lockstep_vehicle_on_the_wire_stands_still_until_told_the_time() -> None:
    with VehicleProcess(["--lockstep", "--initial", "0,0,800,40,0"], duration=30) as vehicle:
        link = MavlinkLink(vehicle.url, sysid=1, vehicle_sysid=1)
        try:
            assert link.wait_heartbeat(5.0) is not None
            first = link.wait_message("LOCAL_POSITION_NED", 3.0)
            assert first is not None and first.time_boot_ms == 0
            # the wall clock runs, the model does not (telemetry repeats at 1 Hz)
            again = link.wait_message("LOCAL_POSITION_NED", 3.0, lambda m: m is not first)
            assert again is not None and again.time_boot_ms == 0 and again.y == pytest.approx(first.y)
            assert link.set_mode_guided(3.0) is not None and link.arm(3.0) is not None
            link.send_system_time(500)
            moved = link.wait_message("LOCAL_POSITION_NED", 3.0, lambda m: m.time_boot_ms == 500)
            assert moved is not None
            assert moved.y == pytest.approx(first.y + 40.0 * 0.5, abs=0.2)  # 0.5 s at 40 m/s, east (NED y)
            link.send_system_time(500 + 20_000)  # 20 s in one go: refused and counted
            vehicle.wait_for("SYSTEM_TIME: time_boot_ms 20500 is 20.000 s ahead", timeout=5.0)
        finally:
            link.close()
