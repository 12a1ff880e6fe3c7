"""The separation between the aircraft on their measured states (deviation D21).

Oracles: the closed forms of the module docstring evaluated by hand for chosen geometries
(ramp: u_max (d_act - d) / (d_act - d_min); braking: (w^2 / 4) (1 / h - 1 / h_act) with
h = d - d_min - w lag), the symmetry of the rule (the neighbour gets the opposite push), and
a physical one: two aircraft whose acceleration follows the command through a first-order lag
``tau a' + a = u`` (integrated exactly, scipy.linalg.expm), closing head-on, commanded by the
term alone, stop before contact (two agent radii), where without it they would collide.

The along-track authority (``u_along``): the turned push written out by hand for an in-line
overtaking pair (its along-track part the envelope's edge, its norm kept, the rest sideways,
the two aircraft to opposite sides), and a physical oracle: the same lagging pair whose
along-track acceleration the aircraft cannot take beyond the envelope (-0.9 .. +0.45 m/s^2, the
c172x's, clipped after the command as the engine and drag clip it) overtaking at 5.5 m/s from
30 m comes within two agent radii with the push along the track and stays clear with it turned.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from formation_core.measured_separation import MeasuredSeparation, prioritised
from formation_core.obstacles import ObstacleField, Rectangle
from formation_core.tracking import PlanTracking
from scipy.linalg import expm

SEP = MeasuredSeparation(d_act=24.0, d_min=12.0, lag=0.9, u_max=3.0)


def test_aircraft_displaced_towards_each_other_get_the_ramp_push_apart() -> None:
    # 18 m apart along a diagonal, same velocity (not closing): the ramp alone, half of u_max
    n = np.array((0.6, 0.8))
    p_i, p_j, v = np.array((100.0, 50.0)), np.array((100.0, 50.0)) - 18.0 * n, np.array((45.0, 0.0))
    expected = 3.0 * (24.0 - 18.0) / (24.0 - 12.0)  # 1.5 m/s^2
    u_i = SEP.command(p_i, v, [(p_j, v)])
    u_j = SEP.command(p_j, v, [(p_i, v)])
    np.testing.assert_allclose(u_i, expected * n, rtol=0, atol=1e-12)
    np.testing.assert_allclose(u_j, -u_i, rtol=0, atol=1e-12)


def test_closing_pair_gets_the_delayed_braking_on_top_of_the_ramp() -> None:
    d, w = 22.0, 4.0  # closing at 4 m/s, 22 m apart along x
    p_i, p_j = np.array((d, 0.0)), np.zeros(2)
    v_i, v_j = np.array((45.0 - w / 2.0, 0.0)), np.array((45.0 + w / 2.0, 0.0))
    h, h_act = d - 12.0 - w * 0.9, 24.0 - 12.0
    expected = 0.25 * w * w * (1.0 / h - 1.0 / h_act) + 3.0 * (24.0 - d) / 12.0
    assert SEP.pair(p_i - p_j, v_i - v_j) == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(SEP.command(p_i, v_i, [(p_j, v_j)]), (expected, 0.0), rtol=1e-12, atol=0)
    # the same pair separating: only the ramp
    assert SEP.pair(p_i - p_j, v_j - v_i) == pytest.approx(3.0 * (24.0 - d) / 12.0, rel=1e-12)
    # inside the room the lag leaves: the full bound
    assert SEP.pair(np.array((13.0, 0.0)), np.array((-2.0, 0.0))) == 3.0


def test_zero_when_far_apart_and_the_tracking_command_is_then_the_d20_one_bit_for_bit() -> None:
    p, v = np.array((0.0, 0.0)), np.array((45.0, 0.0))
    # 30 m apart, closing at 6 m/s: 30 - 6 * 0.9 = 24.6 m >= d_act, not yet
    far = [(np.array((30.0, 0.0)), np.array((39.0, 0.0))), (np.array((0.0, -60.0)), v)]
    u_sep = SEP.command(p, v, far)
    assert not u_sep.any()
    tracking = PlanTracking(kp=0.3, kv=1.0, limit=3.0)
    a_plan, p_plan, v_plan = np.array((0.2, -0.7)), p + np.array((3.0, 1.0)), v + np.array((0.5, 0.1))
    plain = tracking.command(a_plan, p_plan, v_plan, p, v)
    with_term = tracking.command(a_plan, p_plan, v_plan, p, v, None, u_sep, 3.0)
    assert plain.tobytes() == with_term.tobytes()
    # a hair closer and the push starts (continuously: from near zero)
    near = SEP.pair(np.array((-29.0, 0.0)), np.array((6.0, 0.0)))
    assert 0.0 < near < 0.05
    assert not MeasuredSeparation().active and not MeasuredSeparation().command(p, v, far).any()


def test_bounded_by_u_max_and_prioritised_over_the_pull_within_the_command_bound() -> None:
    p, v = np.zeros(2), np.array((45.0, 0.0))
    crowd = [(12.5 * np.array((math.cos(a), math.sin(a))) + (0.0, 1.0), v) for a in np.linspace(0.0, 1.5, 5)]
    u_sep = SEP.command(p, v, crowd)
    assert float(np.linalg.norm(u_sep)) == pytest.approx(3.0, rel=1e-12)
    # a pull straight against the separation loses its opposing part; the total stays in bound
    rest = -5.0 * u_sep / np.linalg.norm(u_sep) + np.array((0.0, 0.0))
    u = prioritised(u_sep, rest, 6.0)
    np.testing.assert_allclose(u, u_sep, rtol=0, atol=1e-12)
    side = np.array((-u_sep[1], u_sep[0])) / 3.0 * 10.0  # 10 m/s^2 across the push
    u = prioritised(u_sep, side, 6.0)
    # the push kept whole, the pull across it cut to the budget 6 - 3 left: |u| <= 6 (D12's rule)
    assert float(u @ u_sep) == pytest.approx(9.0, rel=1e-12)
    assert float(np.linalg.norm(u - u_sep)) == pytest.approx(3.0, rel=1e-12)
    assert float(np.linalg.norm(u)) == pytest.approx(math.hypot(3.0, 3.0), rel=1e-12)


def test_a_neighbour_never_pushes_an_aircraft_into_a_nearby_obstacle() -> None:
    # a wall whose face is y = 20; the aircraft 10 m below it (clearance 10 - 6 = 4 m < d_act)
    wall = ObstacleField([Rectangle(0.0, 20.0, 200.0, 50.0)])
    p, v = np.array((100.0, 10.0)), np.array((45.0, 0.0))
    n = np.array((0.6, 0.8))  # the neighbour below-left: the push points up-right, into the wall
    neighbour = [(p - 18.0 * n, v)]
    free = SEP.command(p, v, neighbour)
    np.testing.assert_allclose(free, 1.5 * n, rtol=0, atol=1e-12)
    np.testing.assert_allclose(SEP.command(p, v, neighbour, wall, 0.0), (1.5 * 0.6, 0.0), rtol=0, atol=1e-12)
    # pushed away from the wall: kept whole; the wall out of reach (clearance >= d_act): ignored
    np.testing.assert_allclose(SEP.command(p, v, [(p + 18.0 * n, v)], wall, 0.0), -1.5 * n, rtol=0, atol=1e-12)
    far = np.array((100.0, -30.0))
    np.testing.assert_allclose(SEP.command(far, v, [(far - 18.0 * n, v)], wall, 0.0), free, rtol=0, atol=1e-12)


def _closest_approach(
    sep: MeasuredSeparation | None,
    tau: float,
    w: float,
    d0: float,
    envelope: tuple[float, float] | None = None,
    seconds: float = 20.0,
) -> float:
    """Two aircraft on the x axis closing head-on at w from d0, each acceleration a first-order
    lag of its command (exact between 10 ms commands); the minimum distance over ``seconds``.
    ``envelope``: the command's component along each aircraft's velocity clipped to it before
    the lag (what the aircraft can realise along its path)."""
    h = 0.01
    a_c = np.array(((0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0 / tau)))
    b_c = np.array((0.0, 0.0, 1.0 / tau))
    m = expm(np.block([[a_c, b_c[:, None]], [np.zeros((1, 4))]]) * h)
    ad, bd = m[:3, :3], m[:3, 3]
    x = [
        np.array(((0.0, 0.0), (45.0 + w / 2.0, 0.0), (0.0, 0.0))),
        np.array(((d0, 0.0), (45.0 - w / 2.0, 0.0), (0.0, 0.0))),
    ]
    closest = d0
    for _ in range(round(seconds / h)):
        u = [np.zeros(2), np.zeros(2)]
        if sep is not None:
            u = [sep.command(x[i][0], x[i][1], [(x[1 - i][0], x[1 - i][1])]) for i in (0, 1)]
        if envelope is not None:
            for i in (0, 1):
                e = x[i][1] / np.linalg.norm(x[i][1])
                along = float(u[i] @ e)
                u[i] = u[i] + (min(max(along, envelope[0]), envelope[1]) - along) * e
        x = [ad @ x[i] + np.outer(bd, u[i]) for i in (0, 1)]
        closest = min(closest, float(np.linalg.norm(x[1][0] - x[0][0])))
    return closest


@pytest.mark.parametrize("w", [2.0, 5.0])
def test_two_lagging_aircraft_closing_head_on_stop_before_contact(w: float) -> None:
    tau = 0.9
    assert _closest_approach(None, tau, w, 40.0) < 1.0  # they would meet
    assert _closest_approach(SEP, tau, w, 40.0) >= SEP.d_min


ENVELOPE = (-0.9, 0.45)
TURN = MeasuredSeparation(d_act=24.0, d_min=12.0, lag=0.9, u_max=3.0, u_along=ENVELOPE)


def test_an_overtaking_push_beyond_the_along_track_envelope_is_turned_sideways() -> None:
    # in line along x, 14 m apart, closing at 5 m/s: the bound, along the track (n = -x for
    # the trailer i); turned: along part at the envelope's edge, norm kept, the rest sideways
    # by the rule (in line: the one pushed back to the right, -y; the one pushed ahead left)
    p_i, v_i = np.array((0.0, 0.0)), np.array((50.0, 0.0))
    p_j, v_j = np.array((14.0, 0.0)), np.array((45.0, 0.0))
    assert SEP.pair(p_i - p_j, v_i - v_j) == 3.0
    np.testing.assert_allclose(SEP.command(p_i, v_i, [(p_j, v_j)]), (-3.0, 0.0), rtol=0, atol=1e-12)
    u_i = TURN.command(p_i, v_i, [(p_j, v_j)])
    u_j = TURN.command(p_j, v_j, [(p_i, v_i)])
    np.testing.assert_allclose(u_i, (-0.9, -math.sqrt(9.0 - 0.81)), rtol=1e-12, atol=0)
    np.testing.assert_allclose(u_j, (0.45, math.sqrt(9.0 - 0.45**2)), rtol=1e-12, atol=0)
    # head-on (opposite velocities): both brake, both turn to their own right
    u_a = TURN.command(np.zeros(2), np.array((45.0, 0.0)), [(np.array((14.0, 0.0)), np.array((-45.0, 0.0)))])
    u_b = TURN.command(np.array((14.0, 0.0)), np.array((-45.0, 0.0)), [(np.zeros(2), np.array((45.0, 0.0)))])
    np.testing.assert_allclose(u_a, (-0.9, -math.sqrt(9.0 - 0.81)), rtol=1e-12, atol=0)
    np.testing.assert_allclose(u_b, (0.9, math.sqrt(9.0 - 0.81)), rtol=1e-12, atol=0)
    # offset sideways by 10 m: the geometry's side, away from the neighbour (+y for i, below j)
    p_j = np.array((14.0, -10.0))
    u_i = TURN.command(p_i, v_i, [(p_j, v_j)])
    assert u_i[0] == pytest.approx(-0.9, rel=1e-12) and u_i[1] > 0.0
    assert float(np.linalg.norm(u_i)) == pytest.approx(float(np.linalg.norm(SEP.command(p_i, v_i, [(p_j, v_j)]))))


def test_a_push_within_the_envelope_is_left_as_it_is_bit_for_bit() -> None:
    # side by side (the push across the track, along-track part 0): unchanged
    v = np.array((45.0, 0.0))
    p_i, p_j = np.array((0.0, 0.0)), np.array((0.0, -18.0))
    assert TURN.command(p_i, v, [(p_j, v)]).tobytes() == SEP.command(p_i, v, [(p_j, v)]).tobytes()
    assert not TURN.command(p_i, v, [(np.array((0.0, -60.0)), v)]).any()


def test_an_overtaking_pair_the_envelope_cannot_brake_stays_clear_when_the_push_turns() -> None:
    tau, w, d0 = 0.9, 5.5, 30.0  # seed 1015 of the weather sweep: 50 against 44.5 m/s, 30 m apart
    assert _closest_approach(SEP, tau, w, d0, ENVELOPE, 15.0) < SEP.d_min  # braking along the track
    assert _closest_approach(TURN, tau, w, d0, ENVELOPE, 15.0) >= SEP.d_min


def test_bad_fields_are_named() -> None:
    for kwargs, field in (
        ({"d_act": -1.0}, "d_act"),
        ({"d_min": 0.0}, "d_min"),
        ({"lag": math.nan}, "lag"),
        ({"u_max": math.inf}, "u_max"),
        ({"d_act": 10.0, "d_min": 12.0}, "d_act"),
        ({"u_along": (0.5, 0.45)}, "u_along"),
        ({"u_along": (-0.9, math.nan)}, "u_along"),
    ):
        with pytest.raises(ValueError, match=field):
            MeasuredSeparation(**kwargs)
