"""The JSBSim vehicle (mavlink_bridge.jsbsim_vehicle) and its autopilot against JSBSim itself.

Oracles: JSBSim's own integration of the aircraft (the attitude the autopilot reaches is read
back from JSBSim's state), the identified airframe's limits, and the vehicle's documented
refusals.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from mavlink_bridge.autopilot import AutopilotGains
from mavlink_bridge.autopilot_steps import step_response
from mavlink_bridge.frames import euler_to_quaternion
from mavlink_bridge.jsbsim_fdm import TrimError, UnknownAircraft, check_aircraft
from mavlink_bridge.jsbsim_vehicle import JsbsimVehicleModel
from mavlink_bridge.vehicle import build_model, build_parser
from mavlink_bridge.vehicle_model import GUIDED

ROOT = Path(__file__).resolve().parents[3]
GAINS = {name: ROOT / "scenarios" / "airframes" / f"{name.lower()}_autopilot.yaml" for name in ("c172x", "J3Cub")}


@pytest.mark.parametrize(("aircraft", "airspeed"), [("c172x", 45.0), ("J3Cub", 30.0)])
@pytest.mark.parametrize(("axis", "deg"), [("roll", 30.0), ("pitch", 3.0)])
def test_shipped_gains_track_attitude_steps(aircraft: str, airspeed: float, axis: str, deg: float) -> None:
    """The step responses docs/jsbsim.md quotes, within bounds that a mistuned or wrongly signed
    loop (e.g. elevator sign flipped: the pitch diverges) cannot meet."""
    r = step_response(aircraft, AutopilotGains.from_yaml(GAINS[aircraft]), axis, math.radians(deg), airspeed=airspeed)
    assert 0.2 < r.rise_time < 1.5
    assert r.overshoot_pct < 15.0
    assert abs(math.degrees(r.steady_error)) < 0.5


def _model(**kw) -> JsbsimVehicleModel:
    state = kw.pop("state", np.array((0.0, 0.0, 300.0, 45.0, 0.0, 0.0)))
    return JsbsimVehicleModel("c172x", AutopilotGains.from_yaml(GAINS["c172x"]), state, armed=True, mode=GUIDED, **kw)


def test_guided_bank_turns_the_aircraft_the_way_the_frames_say() -> None:
    """A MAVLink roll of +20 deg (right wing down) turns right: the yaw grows, the heading chi
    (from +x towards +y) falls, and the aircraft holds its altitude within a few metres."""
    m = _model()
    q = euler_to_quaternion(math.radians(20.0), m.trim_pitch, 0.0)
    for k in range(300):  # 6 s
        m.set_setpoint(q, m.trim_throttle, k * 0.02)
        m.step(0.02, k * 0.02)
    assert m.crashed is None
    assert math.degrees(m.truth.roll) == pytest.approx(20.0, abs=1.5)
    assert m.state[5] < -0.3  # chi fell: a right turn in this x-east / y-north frame
    assert abs(m.truth.p[2] - 300.0) < 15.0


def test_bad_setpoints_are_refused_by_name() -> None:
    m = _model()
    with pytest.raises(ValueError, match="q:"):
        m.set_setpoint((math.nan, 0.0, 0.0, 1.0), 0.5, 0.0)
    with pytest.raises(ValueError, match="thrust"):
        m.set_setpoint((1.0, 0.0, 0.0, 0.0), 7.0, 0.0)
    with pytest.raises(ValueError, match="thrust"):
        m.set_setpoint((1.0, 0.0, 0.0, 0.0), math.inf, 0.0)
    assert m.setpoint is None


def test_unknown_aircraft_lists_those_available() -> None:
    with pytest.raises(UnknownAircraft, match=r"unknown JSBSim aircraft .c172.; available:.*J3Cub.*c172x"):
        check_aircraft("c172")
    args = build_parser().parse_args(["--fdm", "jsbsim", "--aircraft", "Rascal", "--listen", "udp:127.0.0.1:0"])
    with pytest.raises(ValueError, match="aircraft: unknown JSBSim aircraft 'Rascal'"):
        build_model(args)


def test_an_untrimmable_start_is_a_named_error() -> None:
    with pytest.raises(TrimError, match=r"could not trim at airspeed 8\.0 m/s"):
        _model(state=np.array((0.0, 0.0, 300.0, 8.0, 0.0, 0.0)))


def test_bad_gains_file_names_the_field(tmp_path: Path) -> None:
    bad = tmp_path / "gains.yaml"
    bad.write_text("roll_tau: -1\n")
    with pytest.raises(ValueError, match=r"autopilot\.roll_tau: must be > 0"):
        AutopilotGains.from_yaml(bad)
    bad.write_text("rol_tau: 1\n")
    with pytest.raises(ValueError, match=r"autopilot\.rol_tau: unknown autopilot gain"):
        AutopilotGains.from_yaml(bad)


def test_a_dive_into_the_ground_is_reported_as_a_crash_not_raised() -> None:
    """Nose 30 deg down from 60 m: JSBSim's height above the terrain reaches the clearance,
    the model reports one crash event and freezes (later steps are no-ops)."""
    m = _model(state=np.array((0.0, 0.0, 60.0, 45.0, 0.0, 0.0)))
    q = euler_to_quaternion(0.0, math.radians(-30.0), 0.0)
    events: list[str] = []
    for k in range(1000):
        m.set_setpoint(q, 1.0, k * 0.02)
        events += m.step(0.02, k * 0.02)
        if m.crashed:
            break
    assert m.crashed is not None and m.crashed.startswith("hit the ground")
    assert [e for e in events if e.startswith("CRASH")] == [f"CRASH: {m.crashed}"]
    frozen = m.state.copy()
    assert m.step(0.02, 99.0) == [] and np.array_equal(m.state, frozen)


def test_setpoint_timeout_engages_the_hold_and_keeps_altitude() -> None:
    m = _model(setpoint_timeout=0.5)
    m.set_setpoint(euler_to_quaternion(0.0, m.trim_pitch, 0.0), m.trim_throttle, 0.0)
    events: list[str] = []
    for k in range(500):  # 10 s, no further setpoint
        events += m.step(0.02, k * 0.02)
    assert m.failsafe and any(e.startswith("FAILSAFE") for e in events)
    assert abs(m.truth.p[2] - 300.0) < 10.0 and abs(math.degrees(m.truth.roll)) < 3.0
