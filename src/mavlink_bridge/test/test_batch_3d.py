"""A 3-D scenario through the MAVLink chain (mavlink_bridge.batch): the bridges fly the climb.

Planar scenarios fly at a held altitude (``vertical`` hold); a 3-D one (d = 3) has its aircraft
start at the scenario's own altitude and its bridges solve eq. 4 for the commanded vertical
acceleration too (``vertical`` command), so the point-mass aircraft climb with the plan.
scenarios/phase3_3d.yaml's first 5 s: the gathering from a flat random start (z within 95-105 m)
into the 3-D nominal shape, its top agent climbing and its bottom one descending about 10 m each
(a hold-altitude bridge would keep them level).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from formation_core.scenario import load_scenario
from formation_core.simulator import simulate
from mavlink_bridge.batch import FLIGHT_ALTITUDE, PlantSpec, simulate_plant

ROOT = Path(__file__).resolve().parents[3]
SCENARIO = ROOT / "scenarios" / "phase3_3d.yaml"
#: The point-mass plant of ``formation launch --plant mavlink`` (its aerobatic airframe, lockstep).
PLANT = PlantSpec(fdm="point-mass", airframe=str(ROOT / "scenarios" / "airframes" / "aerobatic.yaml"))


def test_the_vertical_mode_and_start_altitude_follow_the_scenario_dimension() -> None:
    spec = PlantSpec()
    assert spec.bridge_parameters(2)["vertical"] == "hold" and spec.bridge_parameters()["vertical"] == "hold"
    assert spec.bridge_parameters(3)["vertical"] == "command"
    planar = spec.vehicle_options(1, [5.0, 6.0], [40.0, 0.0])
    spatial = spec.vehicle_options(1, [5.0, 6.0, 123.5], [40.0, 0.0, 1.0])
    assert f"--initial=5.0,6.0,{FLIGHT_ALTITUDE},40.0,0.0" in planar
    assert "--initial=5.0,6.0,123.5,40.0,0.0" in spatial


def test_phase3_3d_climbs_through_the_mavlink_chain() -> None:
    mapping = yaml.safe_load(SCENARIO.read_text())
    mapping["duration"] = 5.0
    scenario = load_scenario(mapping)
    record, report = simulate_plant(scenario, "proposed", PLANT)
    ideal = simulate(scenario, "proposed")
    assert record.p.shape == ideal.p.shape == (51, 8, 3)
    assert not report.crashes and not record.crashed.any()
    z, z_star = record.p[..., 2], record.p_star[..., 2]
    top, bottom = int(np.argmax(scenario.nominal[:, 2])), int(np.argmin(scenario.nominal[:, 2]))
    assert z[-1, top] - z[0, top] > 8.0 and abs(z[-1, top] - z_star[-1, top]) < 1.0  # climbed to its plan
    assert z[-1, bottom] < z[0, bottom] - 8.0  # descended (measured: 104.8 -> 87.6 m, planned 90 m)
    assert np.ptp(z[-1]) > 2.0 * np.ptp(z[0])  # the flat random start stood up (9 -> 22.6 m)
    assert np.abs(z[-1] - z_star[-1]).mean() < np.abs(z[0] - z_star[0]).mean()
    # the chain realises the ideal plant's flight (measured 1.4 m, 1.04 m/s^2 RMS over the
    # gathering; a whole 24 s flight: 1.9 m, 0.48 m/s^2, 0 collisions, the gap passed)
    assert np.abs(record.p - ideal.p).max() < 5.0
    assert report.metrics()["accel_realisation_rms_mps2"] < 2.0
