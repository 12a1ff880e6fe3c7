"""MAVProxy, headless, routes between the bridge's link and ``formation vehicle``.

``mavproxy.py --master=udpout:<vehicle> --out=udpout:<link> --daemon --non-interactive``:
the link (udpin) hears the vehicle only through MAVProxy, and its GUIDED / arm commands and
attitude setpoints reach the vehicle only through MAVProxy.  MAVProxy comes from PyPI
(ros2_ws/requirements.txt: MAVProxy==1.8.74 plus `future`, which it imports on Linux without
declaring it).  When it is missing the test fails and says how to install it.
"""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

import pytest
from mavlink_bridge.link import GUIDED, MavlinkLink
from mavlink_bridge.process import LoggedProcess, VehicleProcess
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_bridge import frames


def mavproxy_script() -> str:
    exe = shutil.which("mavproxy.py")
    if exe is None:
        pytest.fail(
            "mavproxy.py is not on PATH: ros2_ws/requirements.txt pins MAVProxy==1.8.74 (+ future, pyserial, "
            "pynmeagps); run `bash ros2_ws/setup.sh` and `source ros2_ws/activate.sh`",
            pytrace=False,
        )
    return exe


def formation_vehicle() -> list[str]:
    exe = shutil.which("formation")
    if exe is None:
        pytest.fail("`formation` is not on PATH: run `bash ros2_ws/setup.sh` and `source ros2_ws/activate.sh`")
    return [exe, "vehicle"]


def test_mavproxy_routes_link_to_vehicle(tmp_path: Path):
    script = mavproxy_script()
    args = ["--sysid", "1", "--initial", "0,0,1000,40,0"]
    with VehicleProcess(args, command=formation_vehicle(), duration=60) as vehicle:
        link = MavlinkLink("udpin:127.0.0.1:0", sysid=1, vehicle_sysid=1)
        proxy = LoggedProcess(
            [
                sys.executable,
                script,
                f"--master=udpout:127.0.0.1:{vehicle.port}",
                f"--out=udpout:127.0.0.1:{link.local_port}",
                "--daemon",
                "--non-interactive",
                f"--state-basedir={tmp_path}",
                f"--logfile={tmp_path / 'mav.tlog'}",
            ],
            cwd=str(tmp_path),
        )
        try:
            with proxy:
                hb = link.wait_heartbeat(20.0)
                assert hb is not None, f"no vehicle heartbeat through MAVProxy; MAVProxy said:\n{proxy.output}"
                assert hb.type == mavlink.MAV_TYPE_FIXED_WING and link.vehicle_sysid == 1
                proxy.wait_for(r"Detected vehicle 1:1", 5.0)
                assert link.set_mode_guided(5.0) == mavlink.MAV_RESULT_ACCEPTED
                assert link.arm(5.0) == mavlink.MAV_RESULT_ACCEPTED
                q = frames.euler_to_quaternion(-0.3, 0.05, 0.0)
                end = time.monotonic() + 1.5
                while time.monotonic() < end:
                    link.send_attitude_target(q, 0.6)
                    link.poll(0.02)
                att = link.get("ATTITUDE")
                assert att.roll == pytest.approx(-0.3, abs=1e-4), att
                hb = link.get("HEARTBEAT")
                assert hb.custom_mode == GUIDED and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                assert link.stats.counts["error"] == 0
        finally:
            link.close()
    # the vehicle only ever talked to MAVProxy (system 255, component 230), never to the link directly
    peers = [line for line in vehicle.lines if "new peer" in line]
    assert peers and all("system 255, component 230" in line for line in peers), peers
    assert "setpoints=" in vehicle.output and "Traceback" not in vehicle.output
