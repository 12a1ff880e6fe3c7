"""The bridge's energy split for real aircraft (mavlink_bridge.energy, deviation D25).

Oracles: the demand written out by hand (climb-rate demand, its path angle, the pull, the
path-angle integrator over the telemetry's own time stamps); the setpoint's pitch and thrust
recomputed from the airframe's lift line and drag polar at the *demanded* path angle; and,
closed loop, one JSBSim c172x of the batch chain (bridge, MAVLink frames, autopilot) flying
straight in the weather scenario's wind, moderate turbulence and noisy late fixes: with the
split it holds its altitude and speed, with eq. 4 at the measured path angle it does not
(docs/jsbsim.md, "The weather case").
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from formation_core.atmosphere import density
from formation_core.flight import Airframe, G, path_frame
from mavlink_bridge.bridge import Limits, MismatchCorrector, SetpointSolver, VehicleSample, compute_setpoint
from mavlink_bridge.energy import EnergyGains, EnergySplit, VerticalDemand

ROOT = Path(__file__).resolve().parents[3]
C172X = ROOT / "scenarios" / "airframes" / "c172x.yaml"
WEATHER = ROOT / "scenarios" / "c172x_obstacles_weather.yaml"


def test_demand_is_the_clipped_climb_rate_its_path_angle_and_the_pull() -> None:
    g = EnergyGains(k_h=0.2, climb_max=2.5, sink_max=4.0, k_vz=0.5, a_max=2.0, ki=0.3, i_max=math.radians(5.0))
    split = EnergySplit(g)
    d = split.demand(1000, 295.0, -1.0, 45.0, -0.02, 300.0)  # 5 m low, sinking at 1 m/s
    assert d.gamma_d == pytest.approx(math.asin(1.0 / 45.0), rel=1e-12)  # vz_d = 0.2 * 5 = 1 m/s
    assert d.u_h == pytest.approx(0.5 * (1.0 - -1.0), rel=1e-12)
    assert d.pitch_trim == 0.0  # the first sample has no interval to integrate over
    d = split.demand(1020, 250.0, -12.0, 60.0, -0.2, 300.0)  # 50 m low: the climb demand is clipped
    assert d.gamma_d == pytest.approx(math.asin(2.5 / 60.0), rel=1e-12)
    assert d.u_h == 2.0  # 0.5 * 14.5 clipped to a_max
    assert d.pitch_trim == pytest.approx(0.3 * (math.asin(2.5 / 60.0) + 0.2) * 0.02, rel=1e-12)
    d = split.demand(1040, 400.0, 0.0, 45.0, 0.0, 300.0)  # 100 m high: the sink demand is clipped
    assert d.gamma_d == pytest.approx(-math.asin(4.0 / 45.0), rel=1e-12)


def test_the_integrator_is_bounded_and_skips_gaps_and_repeats() -> None:
    split = EnergySplit(EnergyGains(ki=10.0, i_max=math.radians(5.0)))
    t = 0
    for _ in range(200):
        t += 20
        d = split.demand(t, 200.0, 0.0, 45.0, -0.3, 300.0)
    assert d.pitch_trim == pytest.approx(math.radians(5.0), rel=1e-12)
    before = split.integrator
    assert split.demand(t, 200.0, 0.0, 45.0, -0.3, 300.0).pitch_trim == before  # same stamp: dt 0
    assert split.demand(t + 2000, 400.0, 0.0, 45.0, 0.3, 300.0).pitch_trim == before  # a 2 s gap: frozen


@pytest.mark.parametrize("name", ["k_h", "climb_max", "sink_max", "k_vz", "a_max", "ki", "i_max"])
def test_bad_gains_are_refused_by_name(name: str) -> None:
    with pytest.raises(ValueError, match=name):
        EnergySplit(EnergyGains(**{name: -1.0}))
    with pytest.raises(ValueError, match=name):
        EnergySplit(EnergyGains(**{name: math.nan}))


def test_setpoint_flies_the_demanded_path_angle_and_pays_its_climb() -> None:
    af = Airframe.from_yaml(C172X)
    limits = Limits.from_airframe(af)
    V, gamma, chi, h = 50.0, math.radians(-8.0), 0.3, 280.0  # diving
    u = np.array((0.2, -0.4, 1.5))
    demand = VerticalDemand(u_h=1.5, gamma_d=math.radians(2.0), pitch_trim=math.radians(0.5))
    res = compute_setpoint(u, V, gamma, chi, h, af, limits, None, demand)
    n = res.controls.n
    qS = 0.5 * float(density(h)) * V * V * af.wing_area
    alpha = (n * af.mass * G / qS - af.cl0) / af.cl_alpha
    assert res.command.pitch == pytest.approx(math.radians(2.0) + alpha + math.radians(0.5), abs=1e-6)
    cl = n * af.mass * G / qS
    drag = qS * (af.cd0 + af.k_induced * cl * cl)
    e_v = path_frame(gamma, chi)[0]
    thrust = af.mass * (float(u @ e_v) + G * math.sin(math.radians(2.0))) + drag
    assert res.command.thrust == pytest.approx(min(1.0, max(limits.throttle_min, thrust / af.thrust_max)), rel=1e-9)
    plain = compute_setpoint(u, V, gamma, chi, h, af, limits)  # eq. 4: the nose follows the dive, idle
    assert res.controls.n == plain.controls.n
    assert plain.command.pitch < math.radians(-5.0) < math.radians(2.0) < res.command.pitch
    assert plain.command.thrust < res.command.thrust


def test_the_solver_uses_the_split_only_in_the_altitude_hold() -> None:
    af = Airframe.from_yaml(C172X)
    v = np.array((45.0 * math.cos(-0.05), 0.0, 45.0 * math.sin(-0.05)))
    s0 = VehicleSample(seq=0, time_boot_ms=0, received=0.0, p=np.array((0.0, 0.0, 300.0)), v=v, a=np.zeros(3))
    s1 = VehicleSample(seq=1, time_boot_ms=20, received=0.0, p=np.array((0.0, 0.0, 298.0)), v=v, a=np.zeros(3))
    u = np.zeros(3)
    hold = SetpointSolver(af, Limits.from_airframe(af), "hold", MismatchCorrector(), energy=EnergySplit())
    hold.solve(s0, u)
    res = hold.solve(s1, u)
    assert res is not None and res.u[2] == pytest.approx(0.5 * (0.2 * 2.0 - v[2]), rel=1e-12)
    assert res.command.pitch > 0.0  # 2 m low: nose up, whatever the measured -2.9 deg path
    command = SetpointSolver(af, Limits.from_airframe(af), "command", MismatchCorrector(), energy=EnergySplit())
    plain = SetpointSolver(af, Limits.from_airframe(af), "command", MismatchCorrector())
    assert command.solve(s1, u).command == plain.solve(s1, u).command


def _straight_in_weather(energy: bool, seconds: float = 20.0) -> np.ndarray:
    """(altitude, airspeed) at every 0.1 s step of one c172x of the batch chain, commanded u = 0."""
    batch = pytest.importorskip("mavlink_bridge.batch")
    from formation_core.scenario import load_scenario
    from mavlink_bridge.airframe_id import load_bridge_airframe

    sc = load_scenario(WEATHER)
    spec = batch.PlantSpec(
        fdm="jsbsim",
        airframe=str(C172X),
        physics_rate=100.0,
        estimate_wind=True,
        mismatch_ki_vertical=1.0,
        environment_from_scenario=True,
        energy_split=energy,
    )
    airframe, throttle_map = load_bridge_airframe(C172X)
    ac = batch._Aircraft(3, spec, (0.0, 0.0), (45.0, 0.0), airframe, throttle_map, 5, 100, (sc.environment, sc.sensors))
    out = []
    for k in range(round(seconds / 0.1)):
        ac.fly(k, np.zeros(3))
        assert ac.crashed is None, ac.crashed
        out.append((ac.vehicle.model.truth.p[2], ac.vehicle.model.truth.airspeed))
    return np.array(out)


def test_a_c172x_holds_altitude_and_speed_in_turbulence_with_the_split() -> None:
    split = _straight_in_weather(True)
    plain = _straight_in_weather(False)
    dev_split = np.abs(split[:, 0] - 300.0)
    dev_plain = np.abs(plain[:, 0] - 300.0)
    assert dev_split.max() < 10.0, dev_split.max()
    assert split[:, 1].min() > 38.0 and split[:, 1].max() < 55.0  # within the scenario's speed band
    assert dev_plain.max() > 2.0 * dev_split.max(), (dev_plain.max(), dev_split.max())
