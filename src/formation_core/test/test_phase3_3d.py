"""scenarios/phase3_3d.yaml: the shipped 3-D formation (d = 3) is plannable and does what it says.

The planner must accept its 4 non-coplanar leaders (Lemmas 1-3 in 3-D need d + 1 = 4 affinely
independent ones); the batch flight (both methods) passes the 18 m gap between the walls without
a collision by trading width for height, climbs, and keeps every flight-path angle within the
default airframe's steady climb (point-mass model, paper eq. 2 with V' = 0: sin(gamma) <=
(T_max - D) / (m g)). That both backends fly it bit for bit the same is test_kernels.py's
shipped-scenario test; that the distributed system flies it as the batch does, tests/ros.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from formation_core.affine import check_formation
from formation_core.errors import InfeasibleFormation
from formation_core.metrics import compute_metrics
from formation_core.scenario import load_scenario
from formation_core.simulator import simulate

from formation_core import flight

PATH = Path(__file__).resolve().parents[3] / "scenarios" / "phase3_3d.yaml"
#: The walls' x-range and the gap's half width [m] (the scenario's two rectangles).
WALL_X, GAP_HALF = (-10.0, 20.0), 9.0
#: The gathering from the random start: the steady-climb bound is asserted after it [s].
GATHERED_S = 4.0


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(PATH)


@pytest.fixture(scope="module", params=["proposed", "affine"])
def record(request, scenario):
    return simulate(scenario, request.param)


def test_the_planner_accepts_the_four_non_coplanar_leaders(scenario) -> None:
    assert scenario.nominal.shape == (8, 3)
    leaders = scenario.leaders
    assert len(leaders) == 4
    r_l = np.column_stack((scenario.nominal[leaders], np.ones(4)))
    assert np.linalg.matrix_rank(r_l) == 4  # affinely independent: not coplanar
    report = check_formation(scenario.nominal, scenario.edges, leaders)
    omega = np.asarray(report.stress)
    np.testing.assert_allclose(omega @ np.column_stack((scenario.nominal, np.ones(8))), 0.0, atol=1e-9)  # eq. 9-10
    assert np.linalg.eigvalsh(omega[np.ix_(report.followers, report.followers)]).min() > 0.0  # Lemma 3
    with pytest.raises(InfeasibleFormation, match="lemma3"):  # three of them (coplanar) do not localize
        check_formation(scenario.nominal, scenario.edges, leaders[:3])


def test_the_gap_is_passed_by_trading_width_for_height(scenario, record) -> None:
    metrics = compute_metrics(record)
    assert metrics["collisions"] == 0 and not record.crashed.any()
    assert metrics["min_obstacle_clearance_m"] > scenario.agent_radius
    x, y, z = record.p[..., 0], record.p[..., 1], record.p[..., 2]
    between = (x > WALL_X[0]) & (x < WALL_X[1])
    assert between.any(axis=0).all()  # every agent flies between the walls ...
    assert np.abs(y[between]).max() < GAP_HALF - scenario.agent_radius  # ... inside the gap
    nominal_width = np.ptp(scenario.nominal[:, 1]) * 10.0
    assert nominal_width > 2 * GAP_HALF  # the nominal shape does not fit through
    passing = between.any(axis=1)
    height = np.ptp(z, axis=1)
    assert height[passing].min() > 1.5 * np.ptp(scenario.nominal[:, 2]) * 10.0  # the formation stood up
    centroid_z = z.mean(axis=1)
    assert centroid_z[-1] - centroid_z[0] > 10.0  # and climbed
    top = int(np.argmax(scenario.nominal[:, 2]))
    assert z[passing, top].max() - centroid_z[0] > 25.0  # the top agent climbed most


def test_flight_path_angles_stay_within_the_steady_climb(scenario, record) -> None:
    af = flight.default_airframe()
    for p, v, after in ((record.p_star, record.v_star, 0.0), (record.p, record.v, GATHERED_S)):
        rows = record.t >= after
        p, v = p[rows], v[rows]
        speed = np.linalg.norm(v, axis=2)
        gamma = np.arctan2(v[..., 2], np.hypot(v[..., 0], v[..., 1]))
        drag = flight.drag(speed, p[..., 2], 1.0, af)
        sin_max = (af.thrust_max - drag) / (af.mass * flight.G)
        climbing = gamma > 0.0
        assert climbing.any()
        assert np.all(np.sin(gamma[climbing]) < sin_max[climbing])
        assert np.degrees(np.abs(gamma)).max() < 15.0
