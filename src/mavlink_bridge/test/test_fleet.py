"""mavlink_bridge.fleet: several vehicles in one process are still separate aircraft on the wire.

Two vehicles of one fleet process, each on its own port with its own system id: arming and
flying one leaves the other disarmed where it started; invalid options name the vehicle.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys

import pytest
from formation_core.priority import autogroup_nice, autogroups_enabled
from mavlink_bridge.link import MavlinkLink
from mavlink_bridge.process import LoggedProcess
from mavlink_bridge.vehicle import REALTIME_NICE
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_bridge import frames

FLEET = [sys.executable, "-m", "mavlink_bridge.fleet"]
LISTEN = re.compile(r"\[vehicle (\d+)\] .*listening on udp:127\.0\.0\.1:(\d+)")


def _ports(fleet: LoggedProcess, count: int) -> dict[int, int]:
    ports: dict[int, int] = {}
    index = 0
    while len(ports) < count:
        match = fleet.wait_for(LISTEN, 15.0, start=index)
        ports[int(match.group(1))] = int(match.group(2))
        index = fleet.lines.index(match.string) + 1
    return ports


def test_two_vehicles_of_one_process_fly_independently() -> None:
    vehicles = [
        "--sysid 1 --listen udp:127.0.0.1:0 --initial 0,0,1500,40,90deg --duration 60",
        "--sysid 2 --listen udp:127.0.0.1:0 --initial 500,0,1500,40,0 --duration 60",
    ]
    with LoggedProcess([*FLEET, *(a for v in vehicles for a in ("--vehicle", v))]) as fleet:
        ports = _ports(fleet, 2)
        one = MavlinkLink(f"udpout:127.0.0.1:{ports[1]}", sysid=1, vehicle_sysid=1)
        two = MavlinkLink(f"udpout:127.0.0.1:{ports[2]}", sysid=2, vehicle_sysid=2)
        try:
            assert one.wait_heartbeat(5.0) is not None and two.wait_heartbeat(5.0) is not None
            assert one.set_mode_guided(3.0) == mavlink.MAV_RESULT_ACCEPTED
            assert one.arm(3.0) == mavlink.MAV_RESULT_ACCEPTED
            q = frames.euler_to_quaternion(0.4, 0.05, 0.0)
            for _ in range(50):
                one.send_attitude_target(q, 0.7)
                one.poll(0.02)
                two.poll(0.0)
            assert one.get("ATTITUDE").roll == pytest.approx(0.4, abs=1e-4)
            hb2 = two.wait_message("HEARTBEAT", 3.0)
            assert hb2 is not None and not hb2.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            assert two.get("ATTITUDE").roll == pytest.approx(0.0, abs=1e-9)
            # vehicle 2 is untouched by vehicle 1's setpoints: disarmed, wings level, on its initial
            # heading (chi = 0 is east, NED yaw 90 deg)
            assert two.get("ATTITUDE").yaw == pytest.approx(math.pi / 2, abs=1e-3)
        finally:
            one.close()
            two.close()
    assert fleet.count(r"\[vehicle 1\] .*exit; stats:") == 1 and fleet.count(r"\[vehicle 2\] .*exit; stats:") == 1


def test_invalid_options_name_the_vehicle() -> None:
    run = subprocess.run(
        [*FLEET, "--vehicle", "--sysid 1 --listen udp:127.0.0.1:0", "--vehicle", "--sysid 2 --rate -3"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert run.returncode == 2
    assert "vehicle 2" in run.stderr and "--rate" in run.stderr and "Traceback" not in run.stderr


def test_duplicate_system_ids_are_refused() -> None:
    run = subprocess.run(
        [*FLEET, "--vehicle", "--sysid 3 --listen udp:127.0.0.1:0", "--vehicle", "--sysid 3 --listen udp:127.0.0.1:0"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert run.returncode == 2 and "duplicate system ids" in run.stderr


@pytest.mark.parametrize(
    ("options", "expected"),
    [
        ("", REALTIME_NICE),  # real time: the aircraft's hardware must not be starved
        (" --lockstep", None),  # lockstep: unchanged (the vehicle waits for the bridge's clock)
        (" --nice 7", 7),
    ],
    ids=["realtime", "lockstep", "explicit"],
)
def test_a_fleet_asks_for_its_scheduling_priority(options: str, expected: int | None) -> None:
    """The real-time fleet stands for aircraft with their own CPUs: it raises its priority above
    the flight software's (or says it could not); lockstep leaves it alone; ``--nice`` sets it.
    Started in a session of its own (as ``formation launch`` starts it), the session's autogroup
    nice is set too: with autogroups the process nice alone orders it only inside its session
    (formation_core.priority, whose test measures the CPU share)."""
    own = os.getpriority(os.PRIO_PROCESS, 0)
    vehicle = f"--sysid 1 --listen udp:127.0.0.1:0 --duration 30{options}"
    with LoggedProcess([*FLEET, "--vehicle", vehicle], new_session=True) as fleet:
        _ports(fleet, 1)  # the start line comes after the priority claim
        nice = os.getpriority(os.PRIO_PROCESS, fleet.proc.pid)
        group = autogroup_nice(fleet.proc.pid)
        refused = fleet.count(r"could not set") > 0
    if expected is None:
        assert nice == own and not refused
        assert group in (None, 0)  # a new session's autogroup starts at nice 0
    elif expected < own and refused:  # no privilege to raise it: kept, and said so
        assert nice == own
    else:
        assert nice == expected and not refused
        assert group == expected or not autogroups_enabled()


def test_an_out_of_range_nice_is_refused_naming_the_option() -> None:
    run = subprocess.run(
        [*FLEET, "--vehicle", "--sysid 1 --listen udp:127.0.0.1:0 --nice 42"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert run.returncode == 2
    assert "--nice" in run.stderr and "-20..19" in run.stderr and "Traceback" not in run.stderr


def test_vehicles_asking_for_different_priorities_are_refused_naming_the_vehicle() -> None:
    """One process has one priority: a fleet whose vehicles ask for different ones (here a
    real-time vehicle's default and a lockstep one's none) does not start."""
    run = subprocess.run(
        [
            *FLEET,
            "--vehicle",
            "--sysid 1 --listen udp:127.0.0.1:0",
            "--vehicle",
            "--sysid 2 --listen udp:127.0.0.1:0 --lockstep",
        ],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert "vehicle 2" in run.stderr and "one fleet, one priority" in run.stderr, run.stderr
