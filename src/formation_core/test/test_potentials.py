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
    blocked,
    brake_constraint,
    detour,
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


# --------------------------------------------------------------------------- the every-seed work additions

WALL = Rectangle(-10.0, -5.0, 60.0, 6.0, id="wall")  # phase2's wall: x in [-10, 50], y in [-5, 1]


@pytest.mark.parametrize("obstacle", [WALL, Circle((20.0, -2.0), 6.0)], ids=["rectangle", "circle"])
def test_blocked_agrees_with_sampling_the_segment(obstacle) -> None:
    rng = np.random.default_rng(5)
    start = rng.uniform(-40.0, 80.0, (300, 2))
    goal = rng.uniform(-40.0, 80.0, (300, 2))
    s = np.linspace(0.0, 1.0, 4001)
    points = start[:, None, :] + s[None, :, None] * (goal - start)[:, None, :]
    flat = points.reshape(-1, 2)
    if isinstance(obstacle, Circle):  # grown by 1.5 m: a disc of radius r + 1.5
        clear = np.asarray(obstacle.signed_distance(flat))
    else:  # grown by 1.5 m on every side: a box, square corners (the slab test's grown box)
        centre = np.array([obstacle.x + obstacle.width / 2, obstacle.y + obstacle.height / 2])
        half = np.array([obstacle.width / 2, obstacle.height / 2])
        clear = np.max(np.abs(flat - centre) - half, axis=1)
    clear = clear.reshape(300, -1).min(axis=1)
    got = blocked(obstacle, start, goal, 1.5)
    decided = np.abs(clear - 1.5) > 0.05  # sampling resolves every segment not grazing the edge
    np.testing.assert_array_equal(got[decided], (clear < 1.5)[decided])
    assert got.any() and (~got).any()


def test_brake_constraint_stops_an_agent_before_the_margin() -> None:
    # Closing on the bottom face of the wall at 6 m/s from 8.5 m (centre to face).
    p = np.array([[0.0, -13.5], [0.0, -13.5], [0.0, -13.5]])
    v = np.array([[0.0, 6.0], [6.0, 0.0], [0.0, 1.0]])  # closing fast, parallel, closing slowly
    u = np.array([[1.0, 1.5], [0.0, 1.5], [0.0, 1.5]])  # tracking pulls all three towards the wall
    out = brake_constraint(u, p, v, [WALL], agent_radius=0.5, margin=1.0, share=0.5, u_max=2.0)
    room = 8.5 - 0.5 - 1.0  # signed distance 8.5 m, minus the radius and the margin
    # 36 / (2 room) exceeds u_max: the agent brakes at u_max, its sideways command dropped to fit.
    assert 36.0 / (2.0 * room) > 2.0
    np.testing.assert_allclose(out[0], [0.0, -2.0], atol=1e-12)
    np.testing.assert_array_equal(out[1:], u[1:])  # parallel, and 1 m/s can stop within `room`
    assert 2.0 * 0.5 * 2.0 * room > 1.0 * 1.0  # closing 1 m/s: within the braking curve
    # 4 m/s needs 16 / 14 m/s^2, within u_max: the sideways part of the command is kept.
    slow = brake_constraint(np.array([[1.0, 0.0]]), p[:1], np.array([[0.0, 4.0]]), [WALL], 0.5, 1.0, 0.5, 2.0)
    np.testing.assert_allclose(slow[0], [1.0, -16.0 / 14.0], rtol=1e-12)


def test_brake_constraint_keeps_a_braking_command_and_respects_u_max() -> None:
    p = np.array([[0.0, -13.5]])
    v = np.array([[0.0, 6.0]])
    hard = np.array([[0.0, -2.0]])
    np.testing.assert_array_equal(brake_constraint(hard, p, v, [WALL], 0.5, 1.0, 0.5, 2.0), hard)
    rng = np.random.default_rng(2)
    ps = rng.uniform(-30.0, 60.0, (200, 2))
    vs = rng.normal(0.0, 8.0, (200, 2))
    us = rng.normal(0.0, 1.0, (200, 2))
    out = brake_constraint(us, ps, vs, [WALL], 0.5, 1.0, 0.5, 2.0)
    grown = np.hypot(*out.T) > np.maximum(np.hypot(*us.T), 2.0) + 1e-12
    assert not grown.any()


def test_detour_follows_the_wall_towards_its_nearer_end() -> None:
    # Pinned under the wall with the goal straight above: go round the end nearer the midpoint.
    p = np.array([[0.0, -7.0], [40.0, -7.0], [0.0, -7.0]])
    v = np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    goal = np.array([[2.0, 10.0], [42.0, 10.0], [0.0, -20.0]])  # the third goal is in plain view
    a = detour(p, v, goal, np.zeros(2), [WALL], agent_radius=0.5, d_react=12.0, margin=1.0, gain=1.0, v_max=15.0)
    weight = 1.0 - (2.0 - 0.5) / 12.0
    np.testing.assert_allclose(a[0], [weight * (-7.5 - 1.0), 0.0], atol=1e-12)  # left end (-10) nearer
    np.testing.assert_allclose(a[1], [weight * (7.5 - 1.0), 0.0], atol=1e-12)  # right end (50) nearer
    np.testing.assert_array_equal(a[2], 0.0)
    far = detour(p + np.array([0.0, -20.0]), v, goal, np.zeros(2), [WALL], 0.5, 12.0, 1.0, 1.0, 15.0)
    np.testing.assert_array_equal(far, 0.0)  # beyond d_react


def test_virtual_leader_pull_holds_its_peak_far_away() -> None:
    d = np.array([20.0, 30.0 * np.sqrt(3.0), 100.0, 1000.0])
    slope = attraction_slope(d, 30.0, 1.5)
    peak = 2.0 * 1.5 / (3.0 * np.sqrt(3.0) * 30.0)
    assert slope[0] == 0.0
    np.testing.assert_allclose(slope[1:], peak, rtol=1e-12)
    f = virtual_leader_forces(np.array([[1000.0, 0.0]]), np.zeros(2), d_vl=30.0, a=1.5, lam=1.0)
    np.testing.assert_allclose(f[0], [-peak, 0.0], rtol=1e-12)
