"""Potential fields and predictive avoidance (formation_core.potentials): physics checks."""

from __future__ import annotations

import numpy as np
import pytest
from formation_core.obstacles import Circle, Rectangle
from formation_core.potentials import (
    approach_damping,
    attraction_slope,
    barrier_slope,
    barrier_value,
    interagent_forces,
    obstacle_forces,
    predictive_separation,
    predictive_steering,
    virtual_leader_forces,
)


def test_barrier_slope_is_the_derivative_of_the_potential() -> None:
    d = np.linspace(0.3, 9.9, 200)
    h = 1e-6
    numeric = (barrier_value(d + h, 10.0, 1.5) - barrier_value(d - h, 10.0, 1.5)) / (2 * h)
    np.testing.assert_allclose(barrier_slope(d, 10.0, 1.5), numeric, rtol=1e-6, atol=1e-8)


def test_barrier_is_c1_and_vanishes_at_its_range() -> None:
    # Value and slope are zero at d0 from both sides: the paper's constant branch joins smoothly.
    assert barrier_value(np.array([10.0 - 1e-9]), 10.0, 1.5)[0] == pytest.approx(0.0, abs=1e-12)
    assert barrier_slope(np.array([10.0 - 1e-9]), 10.0, 1.5)[0] == pytest.approx(0.0, abs=1e-8)
    assert barrier_value(np.array([12.0]), 10.0, 1.5)[0] == 0.0
    # Minimum at d0 (the desired distance), unbounded as d -> 0 (U_0 of Theorem 1).
    d = np.linspace(0.1, 9.99, 500)
    assert np.all(barrier_value(d, 10.0, 1.5) > 0.0)
    assert barrier_value(np.array([0.1]), 10.0, 1.5)[0] > 100.0


def test_paper_printed_constants_put_the_minimum_at_2_31_m() -> None:
    # U = a ln d + b / (c d^2), a, b, c = 1.5, 2, 0.5: dU/dd = 0 at sqrt(2 b / (a c)).
    a, b, c = 1.5, 2.0, 0.5
    d = np.linspace(0.5, 30.0, 200_001)
    u = a * np.log(d) + b / (c * d**2)
    assert d[np.argmin(u)] == pytest.approx(np.sqrt(2 * b / (a * c)), abs=1e-3)
    assert np.sqrt(2 * b / (a * c)) == pytest.approx(2.309, abs=1e-3)


def test_interagent_force_is_repulsive_and_reciprocal() -> None:
    p = np.array([[0.0, 0.0], [3.0, 0.0]])
    pi, pj = np.array([0, 1]), np.array([1, 0])
    f = interagent_forces(p, p, pi, pj, d_agent=6.0, a=1.5, lam=2.0)
    assert f[0, 0] < 0.0 < f[1, 0]
    np.testing.assert_allclose(f[0], -f[1])
    np.testing.assert_allclose(f[:, 1], 0.0)
    # Beyond the range: nothing.
    far = np.array([[0.0, 0.0], [7.0, 0.0]])
    np.testing.assert_array_equal(interagent_forces(far, far, pi, pj, 6.0, 1.5, 2.0), 0.0)


def test_obstacle_force_pushes_out_through_the_nearest_boundary() -> None:
    wall = Rectangle(x=0.0, y=0.0, width=10.0, height=2.0, id="w")
    p = np.array([[5.0, 4.0], [5.0, -3.0], [5.0, 1.5]])  # above, below, inside near the top
    v = np.zeros_like(p)
    f = obstacle_forces(p, v, [wall], agent_radius=0.5, d_react=10.0, a=1.5, lam=1.0, tangential=0.0)
    assert f[0, 1] > 0.0 and f[1, 1] < 0.0 and f[2, 1] > 0.0
    np.testing.assert_allclose(f[:, 0], 0.0, atol=1e-12)


def test_tangential_share_turns_along_the_side_already_flown() -> None:
    wall = Rectangle(x=-50.0, y=0.0, width=100.0, height=2.0, id="w")
    p = np.array([[0.0, -4.0]])
    heading_right = np.array([[3.0, 5.0]])  # towards the wall, drifting +x
    heading_left = np.array([[-3.0, 5.0]])
    fr = obstacle_forces(p, heading_right, [wall], 0.5, 10.0, 1.5, 1.0, tangential=1.0)
    fl = obstacle_forces(p, heading_left, [wall], 0.5, 10.0, 1.5, 1.0, tangential=1.0)
    assert fr[0, 0] > 0.0 > fl[0, 0]
    assert fr[0, 1] < 0.0 and fl[0, 1] < 0.0  # still pushed away


def test_predictive_steering_dodges_sideways_early_and_only_when_needed() -> None:
    circle = Circle(center=(100.0, 2.0), radius=3.0, id="c")
    p = np.array([[0.0, 0.0], [0.0, 40.0]])
    v = np.array([[45.0, 0.0], [45.0, 0.0]])
    f = predictive_steering(p, v, [circle], agent_radius=1.0, horizon=3.0, margin=2.0)
    # Agent 0 would pass 2 m from the centre, inside the disc: it is told to turn, sideways
    # (perpendicular to its velocity) and away from the centre (the obstacle is on its left).
    assert f[0, 0] == 0.0 and f[0, 1] < 0.0
    np.testing.assert_array_equal(f[1], 0.0)  # clear path: no command
    # The command is what opens the predicted clearance to the margin in the time left.
    tau = 100.0 / 45.0
    assert abs(f[0, 1]) >= 2.0 * (2.0 + 1.0) / (3.0**2) - 1e-9
    assert abs(f[0, 1]) < 2.0 * (2.0 + 1.0 + 3.0 + 2.0) / (tau - 0.25) ** 2


def test_predictive_steering_tie_goes_outwards_from_the_formation_centre() -> None:
    circle = Circle(center=(100.0, 0.0), radius=3.0, id="c")
    p = np.array([[0.0, 0.0]])
    v = np.array([[45.0, 0.0]])
    up = predictive_steering(p, v, [circle], 1.0, 3.0, 2.0, centre=np.array([0.0, -20.0]))
    down = predictive_steering(p, v, [circle], 1.0, 3.0, 2.0, centre=np.array([0.0, 20.0]))
    assert up[0, 1] > 0.0 > down[0, 1]


def test_predictive_separation_is_reciprocal_and_opens_head_on_conflicts() -> None:
    p = np.array([[0.0, 0.0], [60.0, 1.0]])
    v = np.array([[30.0, 0.0], [-30.0, 0.0]])
    pi, pj = np.array([0, 1]), np.array([1, 0])
    f = predictive_separation(p, v, p, v, pi, pj, horizon=2.0, safe_distance=6.0)
    np.testing.assert_allclose(f[0], -f[1], atol=1e-12)
    assert f[0, 1] < 0.0 < f[1, 1]  # each turns away from the other's side
    # Diverging pair: nothing to do.
    f2 = predictive_separation(p, -v, p, -v, pi, pj, horizon=2.0, safe_distance=6.0)
    np.testing.assert_array_equal(f2, 0.0)


def test_approach_damping_only_brakes_closing_pairs() -> None:
    p = np.array([[0.0, 0.0], [2.0, 0.0]])
    pi, pj = np.array([0, 1]), np.array([1, 0])
    closing = np.array([[5.0, 0.0], [-5.0, 0.0]])
    f = approach_damping(p, closing, p, closing, pi, pj, d_agent=6.0, k_damp=2.0)
    assert f[0, 0] < 0.0 < f[1, 0]
    np.testing.assert_array_equal(approach_damping(p, -closing, p, -closing, pi, pj, 6.0, 2.0), 0.0)


def test_virtual_leader_potential_only_gathers_stragglers() -> None:
    p = np.array([[5.0, 0.0], [50.0, 0.0]])
    f = virtual_leader_forces(p, np.zeros(2), d_vl=30.0, a=1.5, lam=1.0)
    np.testing.assert_array_equal(f[0], 0.0)
    assert f[1, 0] < 0.0  # pulled back towards the virtual leader
    assert attraction_slope(np.array([31.0]), 30.0, 1.5)[0] > 0.0
