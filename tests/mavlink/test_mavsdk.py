"""MAVSDK, an independent MAVLink 2 implementation, flies ``formation vehicle``.

MAVSDK 4.x (``mavsdk`` on PyPI) is the native binding: the wheel ships ``libcmavsdk.so`` and
talks MAVLink itself, so there is no ``mavsdk_server`` process and nothing is downloaded at
run time; everything stays on 127.0.0.1.  MAVSDK must discover the vehicle as an ArduPilot
autopilot, read its attitude (ATTITUDE) and position (GLOBAL_POSITION_INT), arm it, and fly
offboard attitude setpoints (for ArduPilot MAVSDK switches to GUIDED and streams
SET_ATTITUDE_TARGET).  When mavsdk is missing the test fails and says how to install it.
"""

from __future__ import annotations

import math
import shutil
import time

import pytest
from mavlink_bridge.frames import EARTH_RADIUS
from mavlink_bridge.process import VehicleProcess

try:
    from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.offboard import Attitude, Offboard
    from mavsdk.plugins.telemetry import Telemetry
except ImportError as exc:  # reported by the test, not skipped
    MAVSDK_IMPORT_ERROR: ImportError | None = exc
else:
    MAVSDK_IMPORT_ERROR = None

HOME = (47.0, 8.0, 0.0)
START = (100.0, 200.0, 1000.0)  # x east, y north, h [m]


def formation_vehicle() -> list[str]:
    exe = shutil.which("formation")
    if exe is None:
        pytest.fail("`formation` is not on PATH: run `bash ros2_ws/setup.sh` and `source ros2_ws/activate.sh`")
    return [exe, "vehicle"]


def wait(get, ok, timeout: float, what: str):
    """Poll ``get()`` until ``ok(value)``; fail with ``what`` on timeout."""
    end = time.monotonic() + timeout
    while True:
        value = get()
        if ok(value):
            return value
        if time.monotonic() > end:
            pytest.fail(f"MAVSDK: {what} within {timeout} s (last: {value})")
        time.sleep(0.05)


#: per flight model: extra vehicle options, and how closely the attitude follows the setpoint [deg]
#: (the point mass instantly; JSBSim's c172x through its autopilot, within its settling error).
FDMS = {
    "point-mass": ([], 0.01),
    "jsbsim": (["--fdm", "jsbsim", "--aircraft", "c172x"], 1.5),
}


@pytest.mark.parametrize("fdm", list(FDMS))
def test_mavsdk_reads_telemetry_and_flies_offboard_attitude(fdm: str):
    if MAVSDK_IMPORT_ERROR is not None:
        pytest.fail(
            f"mavsdk is not importable ({MAVSDK_IMPORT_ERROR}); ros2_ws/requirements.txt pins mavsdk==4.1.0 "
            "(the native binding with libcmavsdk.so, no mavsdk_server): run `bash ros2_ws/setup.sh`",
            pytrace=False,
        )
    home = ",".join(str(c) for c in HOME)
    initial = f"{START[0]},{START[1]},{START[2]},40,90deg"  # heading north
    extra, tol = FDMS[fdm]
    args = ["--sysid", "1", "--home", home, "--initial", initial, "--armed", *extra]
    with VehicleProcess(args, command=formation_vehicle(), duration=60) as vehicle:
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            assert sdk.add_any_connection(f"udpout://127.0.0.1:{vehicle.port}") == ConnectionResult.SUCCESS
            system = sdk.first_autopilot(10.0)
            assert system is not None, f"MAVSDK found no autopilot; vehicle log:\n{vehicle.output}"
            telemetry = Telemetry(system)

            # position: GLOBAL_POSITION_INT around --home (flat earth), flying north wings level
            pos = wait(telemetry.position, lambda p: p.latitude_deg > 1.0, 5.0, "no position")
            east = math.radians(pos.longitude_deg - HOME[1]) * EARTH_RADIUS * math.cos(math.radians(HOME[0]))
            north = math.radians(pos.latitude_deg - HOME[0]) * EARTH_RADIUS
            assert east == pytest.approx(START[0], abs=0.5)
            assert START[1] < north < START[1] + 40.0 * 10.0
            assert pos.absolute_altitude_m == pytest.approx(START[2], abs=5.0)
            att = telemetry.attitude_euler()
            assert att.roll_deg == pytest.approx(0.0, abs=max(0.1, tol / 3.0))
            assert min(att.yaw_deg % 360.0, 360.0 - att.yaw_deg % 360.0) < 1.0  # north

            Action(system).arm()
            wait(telemetry.armed, bool, 3.0, "not armed")
            offboard = Offboard(system)
            setpoint = Attitude(25.0, 4.0, 0.0, 0.65)  # roll right 25 deg, pitch 4 deg, 65 % thrust
            offboard.set_attitude(setpoint)
            offboard.start()  # ArduPilot: GUIDED; MAVSDK re-sends the setpoint at 20 Hz
            yaw0 = telemetry.attitude_euler().yaw_deg
            vehicle.wait_for(r"mode GUIDED", 5.0)
            att = wait(
                telemetry.attitude_euler, lambda a: abs(a.roll_deg - 25.0) < tol, 5.0, "no offboard roll of 25 deg"
            )
            att = wait(telemetry.attitude_euler, lambda a: abs(a.pitch_deg - 4.0) < tol, 5.0, "no offboard pitch")
            time.sleep(1.0)
            turned = (telemetry.attitude_euler().yaw_deg - yaw0 + 180.0) % 360.0 - 180.0
            assert turned > 3.0, f"a right bank must turn right (yaw +), turned {turned:.2f} deg"
            assert offboard.is_active()
        finally:
            sdk.destroy()
    assert vehicle.stats().get("setpoints", 0) > 10 or "setpoints=" in vehicle.output
    assert "Traceback" not in vehicle.output
