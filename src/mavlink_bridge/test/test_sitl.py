"""The vehicle in a subprocess flown through the bridge's link, on loopback (software in the loop).

GUIDED and arming are acknowledged, attitude setpoints change the attitude the vehicle
reports, the failsafe engages after the setpoint timeout (and clears when setpoints resume),
and with MAVLink 2 signing only correctly signed setpoints are flown; unsigned and wrongly
signed ones are rejected and counted (the vehicle's NAMED_VALUE_INT counters and its log).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from mavlink_bridge.bridge import Startup
from mavlink_bridge.link import GUIDED, MavlinkLink, load_signing_key
from mavlink_bridge.process import VehicleProcess
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_bridge import frames

HIGH = ["--initial", "0,0,1500,40,90deg"]  # plenty of height: nothing here may hit the ground


def fly(link: MavlinkLink, roll: float, pitch: float, thrust: float, seconds: float, rate: float = 50.0) -> list:
    """Stream one attitude setpoint at ``rate`` Hz for ``seconds``; returns the messages received meanwhile."""
    q = frames.euler_to_quaternion(roll, pitch, 0.0)
    end = time.monotonic() + seconds
    received = []
    while time.monotonic() < end:
        link.send_attitude_target(q, thrust)
        received += link.poll(1.0 / rate)
    return received


def counters(link: MavlinkLink, timeout: float = 3.0) -> dict[str, float]:
    """A fresh batch of the vehicle's NAMED_VALUE_INT counters (sent at 1 Hz)."""
    since = time.monotonic()
    deadline = since + timeout
    while time.monotonic() < deadline:
        link.poll(0.05)
        fresh = {k: v for k, (v, t) in link.named_values.items() if t > since}
        if "failsafe" in fresh:
            return fresh
    raise AssertionError(f"no counters within {timeout} s")


def test_guided_arm_attitude_and_failsafe():
    with VehicleProcess([*HIGH, "--setpoint-timeout", "0.4"], duration=60) as vehicle:
        link = MavlinkLink(vehicle.url, sysid=1, vehicle_sysid=1)
        try:
            hb = link.wait_heartbeat(5.0)
            assert hb is not None and hb.type == mavlink.MAV_TYPE_FIXED_WING
            assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
            assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            # setpoints outside GUIDED are ignored
            fly(link, 0.3, 0.05, 0.6, 0.2)
            assert link.set_mode_guided(3.0) == mavlink.MAV_RESULT_ACCEPTED
            assert link.arm(3.0) == mavlink.MAV_RESULT_ACCEPTED
            hb = link.wait_message("HEARTBEAT", 3.0, lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            assert hb is not None and hb.custom_mode == GUIDED
            assert hb.base_mode & mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
            # an unknown mode is refused; disarming in flight needs the force code
            assert link.command_and_wait(lambda: link.request_mode(42), mavlink.MAV_CMD_DO_SET_MODE, 3.0) == (
                mavlink.MAV_RESULT_FAILED
            )
            assert link.arm(3.0, arm=False) == mavlink.MAV_RESULT_DENIED

            # attitude setpoints change the reported attitude: left bank (roll < 0) -> yaw decreases
            yaw0 = link.wait_message("ATTITUDE", 2.0).yaw
            fly(link, -0.4, 0.06, 0.7, 1.5)
            att = link.get("ATTITUDE")
            assert att.roll == pytest.approx(-0.4, abs=1e-4)
            assert att.pitch == pytest.approx(0.06, abs=1e-4)
            assert frames.wrap_pi(att.yaw - yaw0) < -0.05, "a left bank must turn left (NED yaw decreasing)"
            fly(link, 0.4, 0.06, 0.7, 0.6)
            assert link.get("ATTITUDE").roll == pytest.approx(0.4, abs=1e-4)
            hud = link.get("VFR_HUD")
            assert hud.throttle == 70

            # failsafe: setpoints stop -> after 0.4 s the vehicle holds wings level and reports it
            stopped = time.monotonic()
            hb = link.wait_message("HEARTBEAT", 3.0, lambda m: m.system_status == mavlink.MAV_STATE_CRITICAL)
            assert hb is not None, "no CRITICAL heartbeat after the setpoint timeout"
            assert time.monotonic() - stopped >= 0.4
            assert any("FAILSAFE" in text for _, _, text in link.statustexts)
            att = link.wait_message("ATTITUDE", 1.0)
            assert att.roll == pytest.approx(0.0, abs=1e-9), "failsafe must fly wings level"
            assert counters(link)["failsafe"] == 1
            vehicle.wait_for(r"FAILSAFE: setpoint timeout, holding alt \d+ m", 1.0)
            # setpoints resume -> failsafe cleared
            received = fly(link, 0.2, 0.05, 0.6, 1.2)
            statuses = [m.system_status for m in received if m.get_type() == "HEARTBEAT"]
            assert statuses and statuses[-1] == mavlink.MAV_STATE_ACTIVE, statuses
            vehicle.wait_for("failsafe cleared", 2.0)
            received = fly(link, 0.2, 0.05, 0.6, 1.2)
            c = {m.name: m.value for m in received if m.get_type() == "NAMED_VALUE_INT"}
            assert c["failsafe"] == 0 and c["ignored"] >= 1 and c["setpoints"] >= 100

            # a link with signing on rejects this unsigned vehicle's telemetry and counts it
            keyed = MavlinkLink(vehicle.url, sysid=1, vehicle_sysid=1, key=bytes(range(32)))
            try:
                assert keyed.wait_heartbeat(2.0) is None
                assert keyed.stats.accepted == 0 and keyed.stats.counts["unsigned"] > 10
            finally:
                keyed.close()
        finally:
            link.close()


def test_signing(tmp_path: Path):
    key_file = tmp_path / "swarm.key"
    key_file.write_text(bytes(range(1, 33)).hex() + "\n")
    wrong_file = tmp_path / "wrong.key"
    wrong_file.write_bytes(bytes(32))
    key, wrong = load_signing_key(key_file), load_signing_key(wrong_file)
    with VehicleProcess([*HIGH, "--sysid", "2", "--signing-key", str(key_file), "--armed"], duration=60) as vehicle:
        good = MavlinkLink(vehicle.url, sysid=2, vehicle_sysid=2, key=key, link_id=1)
        plain = MavlinkLink(vehicle.url, sysid=2, vehicle_sysid=2)
        forged = MavlinkLink(vehicle.url, sysid=2, vehicle_sysid=2, key=wrong, link_id=2)
        try:
            assert good.wait_heartbeat(5.0) is not None
            assert good.set_mode_guided(3.0) == mavlink.MAV_RESULT_ACCEPTED
            fly(good, 0.3, 0.05, 0.6, 0.5)
            assert good.get("ATTITUDE").roll == pytest.approx(0.3, abs=1e-4)
            before = counters(good)
            assert before["setpoints"] >= 10 and before["unsigned"] == 0 and before["bad_sig"] == 0

            # the unsigned and the wrongly signed links: their setpoints are not flown, only counted
            bad_q = frames.euler_to_quaternion(-0.5, 0.0, 0.0)
            good_q = frames.euler_to_quaternion(0.3, 0.05, 0.0)
            rolls = []
            for i in range(25):
                plain.send_attitude_target(bad_q, 0.1)
                forged.send_attitude_target(bad_q, 0.1)
                good.send_attitude_target(good_q, 0.6)
                plain.poll(0.0)
                forged.poll(0.0)
                attitude = [m.roll for m in good.poll(0.02) if m.get_type() == "ATTITUDE"]
                # counters() sent no setpoint for over the 0.5 s timeout: the first samples may
                # still show the failsafe's wings level, sent before the signed setpoint landed
                rolls += attitude if i >= 3 else []
            assert rolls and all(r == pytest.approx(0.3, abs=1e-4) for r in rolls), rolls
            after = counters(good)
            assert after["unsigned"] >= 25, after  # + their heartbeats
            assert after["bad_sig"] >= 25, after
            accepted = after["setpoints"] - before["setpoints"]
            assert 20 <= accepted <= 25, f"{accepted} setpoints accepted: only the 25 signed ones may count"
            # the unsigned link cannot command anything and hears nothing it accepts as signed
            assert plain.set_mode_guided(1.5) is None
            # an unauthenticated peer is not even answered: no telemetry leaks to it
            assert plain.stats.accepted == 0 and forged.stats.accepted == 0
            vehicle.wait_for(r"dropped unsigned .*SET_ATTITUDE_TARGET|dropped unsigned", 2.0)
            vehicle.wait_for(r"dropped bad_signature", 2.0)
        finally:
            for link in (good, plain, forged):
                link.close()


class FakeLink:
    """Just enough of MavlinkLink for :class:`Startup`: a heartbeat and scripted ACKs."""

    def __init__(self) -> None:
        self.vehicle_sysid = 1
        self.latest: dict = {}
        self.sent: list[str] = []
        self.acks: dict[int, int] = {}

    def beat(self, mode: int, armed: bool, t: float) -> None:
        hb = mavlink.MAVLink_heartbeat_message(1, 3, mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0, mode, 4, 3)
        self.latest["HEARTBEAT"] = (hb, t)

    def connected(self, timeout: float) -> bool:
        return "HEARTBEAT" in self.latest

    def get(self, name: str):
        return self.latest[name][0] if name in self.latest else None

    def request_mode(self, mode: int) -> bool:
        self.sent.append("mode")
        return True

    def request_arm(self, arm: bool) -> bool:
        self.sent.append("arm")
        return True

    def take_ack(self, command: int):
        return self.acks.pop(command, None)


def test_startup_retries_until_acknowledged():
    link, log = FakeLink(), []
    startup = Startup(link, ack_timeout=1.0, log=log.append)  # type: ignore[arg-type]
    startup.tick(0.0)
    assert startup.state == "wait_heartbeat" and not link.sent
    link.beat(7, False, 0.1)
    startup.tick(0.1)
    assert startup.state == "set_mode" and link.sent == ["mode"]
    startup.tick(0.5)
    assert link.sent == ["mode"]  # still within the ACK timeout
    startup.tick(1.2)
    assert link.sent == ["mode", "mode"]  # timed out: re-sent
    link.acks[mavlink.MAV_CMD_DO_SET_MODE] = mavlink.MAV_RESULT_DENIED
    startup.tick(1.3)
    assert link.sent[-1] == "mode" and startup.state == "set_mode"  # refused: re-sent
    link.acks[mavlink.MAV_CMD_DO_SET_MODE] = mavlink.MAV_RESULT_ACCEPTED
    startup.tick(1.4)
    assert startup.state == "arm" and link.sent[-1] == "arm"
    link.acks[mavlink.MAV_CMD_COMPONENT_ARM_DISARM] = mavlink.MAV_RESULT_ACCEPTED
    startup.tick(1.5)
    assert startup.active
    link.beat(GUIDED, True, 1.6)
    startup.tick(1.6)
    link.beat(5, True, 2.0)  # a pilot switched to FBWA: reported once, not overridden
    startup.tick(2.0)
    startup.tick(2.1)
    assert sum("not overriding" in line for line in log) == 1 and link.sent.count("mode") == 3
