"""Tests of the ISA atmosphere and the point-mass model / feedback linearisation (eqs. 1-4).

Oracles: tabulated ISA values; the nonlinear model of eqs. 1-2 (transcribed
again here) integrated with scipy's solve_ivp and finite-differenced;
the analytic coordinated turn and the drag polar in closed form.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from formation_core.atmosphere import density, isa
from formation_core.errors import FormationError, ScenarioError
from formation_core.flight import (
    Airframe,
    Controls,
    accel_to_controls,
    accel_to_controls_paper_eq4,
    angle_of_attack,
    controls_to_accel,
    default_airframe,
    drag,
    path_to_velocity,
    point_mass_derivatives,
    saturate_controls,
    stall_speed,
    velocity_to_path,
)
from scipy.integrate import solve_ivp

from formation_core import flight

G = 9.80665
AF = default_airframe()

# --------------------------------------------------------------------------- ISA


@pytest.mark.parametrize(
    ("h", "T", "p", "rho", "a"),
    [
        # ICAO Doc 7488 / ISO 2533, geopotential altitude.
        (0.0, 288.15, 101325.0, 1.2250, 340.294),
        (5000.0, 255.65, 54019.9, 0.73612, 320.529),
        (11000.0, 216.65, 22632.1, 0.36392, 295.070),
        (15000.0, 216.65, 12044.6, 0.19367, 295.070),
        (20000.0, 216.65, 5474.89, 0.088035, 295.070),
        (-500.0, 291.40, 107477.0, 1.2849, 342.208),
    ],
)
def test_isa_matches_tables(h: float, T: float, p: float, rho: float, a: float) -> None:
    temperature, pressure, dens, sound = isa(h)
    assert temperature == pytest.approx(T, abs=0.01)
    assert pressure == pytest.approx(p, rel=2e-5)
    assert dens == pytest.approx(rho, rel=2e-4)
    assert sound == pytest.approx(a, abs=0.002)


def test_isa_geometric_altitude_matches_us1976_tables() -> None:
    # US Standard Atmosphere 1976, tabulated by geometric altitude.
    rho = isa(np.array([5000.0, 11000.0]), geometric=True)[2]
    np.testing.assert_allclose(rho, [0.73643, 0.36480], rtol=2e-4)


def test_isa_is_vectorised_and_continuous_at_tropopause() -> None:
    h = np.linspace(0.0, 20000.0, 41).reshape(41, 1) * np.ones((1, 3))
    T, _, rho, _ = isa(h)
    assert T.shape == h.shape
    assert np.all(np.diff(rho[:, 0]) < 0.0)
    below, above = isa(np.array([11000.0 - 1e-6, 11000.0 + 1e-6]))[1]
    assert below == pytest.approx(above, rel=1e-9)
    # hydrostatic balance dp/dh = -rho g (finite difference oracle)
    hh = np.array([2000.0, 15000.0])
    dp = (isa(hh + 0.5)[1] - isa(hh - 0.5)[1]) / 1.0
    np.testing.assert_allclose(dp, -isa(hh)[2] * G, rtol=1e-6)


@pytest.mark.parametrize("h", [-501.0, 20001.0, math.nan, math.inf, [0.0, 25000.0]])
def test_isa_rejects_out_of_range(h: object) -> None:
    with pytest.raises(FormationError, match=r"^h: altitude"):
        isa(h)


# --------------------------------------------------------------------------- airframe


def test_default_airframe_is_a_plausible_small_uav() -> None:
    assert 20.0 <= AF.mass <= 30.0
    assert 1.0 <= AF.wing_area <= 2.0
    assert float(stall_speed(AF)) < 20.0  # cruise band 30-45 m/s is well above stall
    # can hold 50 m/s level at sea level and climb at cruise
    assert float(drag(50.0, 0.0, 1.0, AF)) < AF.thrust_max
    climb_thrust = AF.weight * math.sin(math.radians(8.0)) + float(drag(35.0, 0.0, 1.0, AF))
    assert climb_thrust < AF.thrust_max


def test_airframe_yaml_round_trip_and_field_errors(tmp_path: Path) -> None:
    good = tmp_path / "af.yaml"
    good.write_text("\n".join(f"{k}: {getattr(AF, k)}" for k in Airframe.numeric_fields()) + "\nname: test\n")
    assert Airframe.from_yaml(good) == Airframe(**{k: getattr(AF, k) for k in Airframe.numeric_fields()}, name="test")

    cases = {
        "mass: -1.0": "airframe.mass",
        "mass: .nan": "airframe.mass",
        "bank_max: 2.0": "airframe.bank_max",
        "n_max: 0.5": "airframe.n_max",
        "cd0: fast": "airframe.cd0",
        "wingspan: 3.5": "airframe.wingspan",
        "thrust_min: 10.0": "airframe.thrust_min",  # reverse thrust is negative
        "thrust_min: -1000.0": "airframe.thrust_min",  # more than thrust_max in reverse
    }
    for line, field in cases.items():
        key = line.split(":")[0]
        body = [f"{k}: {getattr(AF, k)}" for k in Airframe.numeric_fields() if k != key] + [line]
        bad = tmp_path / f"{key}.yaml"
        bad.write_text("\n".join(body) + "\n")
        with pytest.raises(ScenarioError) as err:
            Airframe.from_yaml(bad)
        assert err.value.field == field
        assert str(bad) in str(err.value)
    # thrust_min is optional (a fixed propeller: no reverse thrust).
    optional = tmp_path / "optional.yaml"
    optional.write_text("\n".join(f"{k}: {getattr(AF, k)}" for k in Airframe.numeric_fields() if k != "thrust_min"))
    assert Airframe.from_yaml(optional).thrust_min == 0.0
    missing = tmp_path / "missing.yaml"
    missing.write_text("mass: 25\n")
    with pytest.raises(ScenarioError, match="missing"):
        Airframe.from_yaml(missing)
    with pytest.raises(ScenarioError, match="cannot read"):
        Airframe.from_yaml(tmp_path / "nope.yaml")


# --------------------------------------------------------------------------- model, independent oracle


def _eq12_rhs(state: np.ndarray, phi: np.ndarray, n: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Eqs. 1-2 transcribed independently: state rows (x, y, h, V, gamma, chi)."""
    _, _, h, V, gam, chi = state
    rho = isa(h)[2]
    q = 0.5 * rho * V**2
    CL = n * AF.mass * G / (q * AF.wing_area)
    D = q * AF.wing_area * (AF.cd0 + AF.k_induced * CL**2)
    L = n * AF.mass * G
    return np.array(
        [
            V * np.cos(gam) * np.cos(chi),
            V * np.cos(gam) * np.sin(chi),
            V * np.sin(gam),
            (T - D) / AF.mass - G * np.sin(gam),
            G / V * (n * np.cos(phi) - np.cos(gam)),
            L * np.sin(phi) / (AF.mass * V * np.cos(gam)),
        ]
    )


def _random_cases(rng: np.random.Generator, count: int, gamma_max_deg: float = 20.0):
    V = rng.uniform(20.0, 60.0, count)
    gamma = np.radians(rng.uniform(-gamma_max_deg, gamma_max_deg, count))
    chi = rng.uniform(-math.pi, math.pi, count)
    h = rng.uniform(0.0, 3000.0, count)
    direction = rng.normal(size=(count, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    u = direction * rng.uniform(0.0, 15.0, (count, 1))
    return u, V, gamma, chi, h


def _fd_inertial_accel(V, gamma, chi, h, ctrl: Controls, dt: float = 2e-3) -> np.ndarray:
    """d/dt of the inertial velocity at t = 0 under constant controls, by integrating eqs. 1-2.

    Integrates the whole batch as one system forward and backward with solve_ivp
    and combines central differences at dt and dt/2 (Richardson, O(dt^4)).
    """
    m = V.size
    y0 = np.stack([np.zeros(m), np.zeros(m), h, V, gamma, chi])

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        return _eq12_rhs(y.reshape(6, m), ctrl.phi, ctrl.n, ctrl.thrust).ravel()

    def velocity_at(t: float) -> np.ndarray:
        sol = solve_ivp(rhs, (0.0, t), y0.ravel(), method="DOP853", rtol=1e-13, atol=1e-13)
        _, _, _, Vt, gt, ct = sol.y[:, -1].reshape(6, m)
        return np.stack([Vt * np.cos(gt) * np.cos(ct), Vt * np.cos(gt) * np.sin(ct), Vt * np.sin(gt)], axis=1)

    d1 = (velocity_at(dt) - velocity_at(-dt)) / (2 * dt)
    d2 = (velocity_at(dt / 2) - velocity_at(-dt / 2)) / dt
    return (4.0 * d2 - d1) / 3.0


def test_point_mass_derivatives_match_eqs_1_2() -> None:
    rng = np.random.default_rng(1)
    _, V, gamma, chi, h = _random_cases(rng, 50)
    ctrl = Controls(rng.uniform(-1, 1, 50), rng.uniform(-1, 3, 50), rng.uniform(0, 100, 50))
    state = np.stack([rng.normal(size=50), rng.normal(size=50), h, V, gamma, chi], axis=1)
    np.testing.assert_allclose(point_mass_derivatives(state, ctrl, AF), _eq12_rhs(state.T, *ctrl).T, rtol=1e-12)
    packed = np.stack(ctrl, axis=1)
    np.testing.assert_allclose(point_mass_derivatives(state, packed, AF), point_mass_derivatives(state, ctrl, AF))


@pytest.mark.parametrize("branch", ["upright", "positive_load"])
def test_feedback_linearisation_reproduces_u_in_the_nonlinear_model(branch: str) -> None:
    rng = np.random.default_rng(2024)
    u, V, gamma, chi, h = _random_cases(rng, 200)
    ctrl = accel_to_controls(u, V, gamma, chi, AF, h=h, branch=branch)
    if branch == "upright":
        assert np.all(np.abs(ctrl.phi) <= math.pi / 2)
    else:
        assert np.all(ctrl.n >= 0.0)
    a_fd = _fd_inertial_accel(V, gamma, chi, h, ctrl)
    np.testing.assert_allclose(a_fd, u, rtol=0.0, atol=1e-6)
    # the library's forward map agrees with the integrated model too
    np.testing.assert_allclose(controls_to_accel(ctrl, V, gamma, chi, AF, h=h), a_fd, rtol=0.0, atol=1e-6)


def test_paper_eq4_as_printed_fails_off_level_and_agrees_in_level_flight() -> None:
    rng = np.random.default_rng(7)
    u, V, gamma, chi, h = _random_cases(rng, 200)
    gamma = np.sign(gamma) * np.maximum(np.abs(gamma), math.radians(5.0))
    paper = accel_to_controls_paper_eq4(u, V, gamma, chi, AF, h=h)
    err = np.linalg.norm(_fd_inertial_accel(V, gamma, chi, h, paper) - u, axis=1)
    # the printed sign error costs 2 sin(gamma) u_y sin(chi) along e_gamma
    np.testing.assert_allclose(err, np.abs(2.0 * np.sin(gamma) * u[:, 1] * np.sin(chi)), atol=1e-6)
    assert np.median(err) > 0.1 and err.max() > 2.0

    # level flight: the wrong term is multiplied by sin(gamma) = 0
    zero = np.zeros_like(gamma)
    paper0 = accel_to_controls_paper_eq4(u, V, zero, chi, AF, h=h)
    ours0 = accel_to_controls(u, V, zero, chi, AF, h=h)
    for a, b in zip(paper0, ours0, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(_fd_inertial_accel(V, zero, chi, h, paper0), u, atol=1e-6)


def test_paper_eq4_with_the_sign_fixed_is_our_solution() -> None:
    rng = np.random.default_rng(3)
    u, V, gamma, chi, h = _random_cases(rng, 100)
    ux, uy, uh = u.T
    cg, sg, cc, sc = np.cos(gamma), np.sin(gamma), np.cos(chi), np.sin(chi)
    den = cg * (uh + G) - sg * (ux * cc + uy * sc)  # "+ u_y sin chi"
    phi = np.arctan((uy * cc - ux * sc) / den)
    ours = accel_to_controls(u, V, gamma, chi, AF, h=h)
    np.testing.assert_allclose(ours.phi, phi, atol=1e-12)
    np.testing.assert_allclose(ours.n, den / (G * np.cos(phi)), rtol=1e-12)


def test_level_coordinated_turn_is_analytic() -> None:
    V, chi, h = 35.0, math.radians(30.0), 500.0
    for a in (0.0, 2.0, 5.0, 9.80665, 14.0):
        for side in (1.0, -1.0):
            # perpendicular to the velocity, horizontal; +1 = left of track (towards +chi)
            u = side * a * np.array([-math.sin(chi), math.cos(chi), 0.0])
            ctrl = accel_to_controls(u, V, 0.0, chi, AF, h=h)
            assert math.tan(ctrl.phi) == pytest.approx(side * a / G, abs=1e-12)
            assert ctrl.n == pytest.approx(math.sqrt(1.0 + (a / G) ** 2), rel=1e-12)
            assert ctrl.thrust == pytest.approx(float(drag(V, h, ctrl.n, AF)), rel=1e-12)
            # turn rate of the model equals a / V
            state = np.array([0.0, 0.0, h, V, 0.0, chi])
            rates = point_mass_derivatives(state, ctrl, AF)
            assert rates[5] == pytest.approx(side * a / V, abs=1e-12)
            assert rates[4] == pytest.approx(0.0, abs=1e-12)


def test_2d_input_is_level_flight_with_zero_vertical_acceleration() -> None:
    u2 = np.array([[1.0, -2.0], [0.0, 3.0]])
    V, chi = np.array([30.0, 40.0]), np.array([0.3, -2.0])
    c2 = accel_to_controls(u2, V, 0.0, chi, AF)
    c3 = accel_to_controls(np.c_[u2, np.zeros(2)], V, 0.0, chi, AF)
    for a, b in zip(c2, c3, strict=True):
        np.testing.assert_array_equal(a, b)
    accel = controls_to_accel(c2, V, 0.0, chi, AF)
    np.testing.assert_allclose(accel, np.c_[u2, np.zeros(2)], atol=1e-12)


def test_steady_level_cruise_thrust_equals_closed_form_drag() -> None:
    V = np.array([30.0, 38.0, 45.0])
    ctrl = accel_to_controls(np.zeros(3), V, 0.0, 1.0, AF, h=0.0)
    np.testing.assert_allclose(ctrl.phi, 0.0, atol=1e-15)
    np.testing.assert_allclose(ctrl.n, 1.0, rtol=1e-15)
    q = 0.5 * 1.225 * V**2  # tabulated sea-level density
    W = 25.0 * G
    expected = q * 1.5 * 0.030 + 0.0487 * W**2 / (q * 1.5)  # parasite + induced, default.yaml data
    np.testing.assert_allclose(ctrl.thrust, expected, rtol=1e-6)
    assert np.all(ctrl.thrust < AF.thrust_max)


def test_steady_climb_thrust_balances_drag_and_weight() -> None:
    gamma = math.radians(6.0)
    ctrl = accel_to_controls([0.0, 0.0, 0.0], 35.0, gamma, 0.0, AF, h=100.0)
    assert ctrl.n == pytest.approx(math.cos(gamma), rel=1e-12)  # L = W cos(gamma)
    expected = float(drag(35.0, 100.0, math.cos(gamma), AF)) + AF.weight * math.sin(gamma)
    assert ctrl.thrust == pytest.approx(expected, rel=1e-12)


def test_velocity_path_round_trip() -> None:
    rng = np.random.default_rng(5)
    V = rng.uniform(1.0, 80.0, (4, 5))
    gamma = rng.uniform(-1.4, 1.4, (4, 5))
    chi = rng.uniform(-math.pi, math.pi, (4, 5))
    v = path_to_velocity(V, gamma, chi)
    assert v.shape == (4, 5, 3)
    V2, g2, c2 = velocity_to_path(v)
    np.testing.assert_allclose(V2, V, rtol=1e-13)
    np.testing.assert_allclose(g2, gamma, atol=1e-13)
    np.testing.assert_allclose(c2, chi, atol=1e-13)
    V2, g2, c2 = velocity_to_path([[3.0, 4.0]])
    assert (V2[0], g2[0], c2[0]) == pytest.approx((5.0, 0.0, math.atan2(4.0, 3.0)))


def test_saturate_controls_reports_active_limits() -> None:
    ctrl = Controls(
        phi=np.array([0.1, 1.2, -1.2, 0.0]),
        n=np.array([1.0, 5.0, -3.0, 1.0]),
        thrust=np.array([50.0, 150.0, -10.0, 50.0]),
    )
    out, rep = saturate_controls(ctrl, AF)
    np.testing.assert_allclose(out.phi, [0.1, AF.bank_max, -AF.bank_max, 0.0])
    np.testing.assert_allclose(out.n, [1.0, AF.n_max, AF.n_min, 1.0])
    np.testing.assert_allclose(out.thrust, [50.0, AF.thrust_max, 0.0, 50.0])
    np.testing.assert_array_equal(rep.bank, [False, True, True, False])
    np.testing.assert_array_equal(rep.load, [False, True, True, False])
    np.testing.assert_array_equal(rep.thrust, [False, True, True, False])
    assert rep.any and not np.any(rep.stall)
    # near stall speed, CL_max caps n below n_max
    V = 20.0
    n_stall = 0.5 * 1.225 * V**2 * AF.wing_area * AF.cl_max / AF.weight
    out, rep = saturate_controls(Controls(0.0, 3.0, 50.0), AF, V=V, h=0.0)
    assert float(out.n) == pytest.approx(n_stall, rel=1e-3)
    assert bool(rep.stall) and not bool(rep.load)
    assert float(angle_of_attack(V, 0.0, out.n, AF)) == pytest.approx(AF.alpha_max, rel=1e-3)
    out, rep = saturate_controls(Controls(0.0, 1.0, 50.0), AF, V=V)
    assert not rep.any


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"V": 0.0}, "V"),
        ({"V": -3.0}, "V"),
        ({"V": math.nan}, "V"),
        ({"gamma": math.radians(90.0)}, "gamma"),
        ({"gamma": -math.pi}, "gamma"),
        ({"chi": math.inf}, "chi"),
        ({"u": [1.0, math.nan, 0.0]}, "u"),
        ({"u": [1.0, 2.0, 3.0, 4.0]}, "u"),
        ({"u": "up"}, "u"),
        ({"h": 30000.0}, "h"),
        ({"h": math.nan}, "h"),
    ],
)
def test_bad_input_errors_name_the_field(kwargs: dict, field: str) -> None:
    args = {"u": [0.0, 0.0, 0.0], "V": 30.0, "gamma": 0.0, "chi": 0.0, "h": 0.0} | kwargs
    with pytest.raises(FormationError, match=rf"^{field}: "):
        accel_to_controls(args["u"], args["V"], args["gamma"], args["chi"], AF, h=args["h"])


def test_bad_state_and_velocity_errors_name_the_field() -> None:
    with pytest.raises(FormationError, match=r"^state\.V: "):
        point_mass_derivatives([0, 0, 0, 0.0, 0, 0], Controls(0, 1, 0), AF)
    with pytest.raises(FormationError, match=r"^state\.gamma: "):
        point_mass_derivatives([0, 0, 0, 30.0, 2.0, 0], Controls(0, 1, 0), AF)
    with pytest.raises(FormationError, match=r"^state\.h: "):
        point_mass_derivatives([0, 0, -900.0, 30.0, 0, 0], Controls(0, 1, 0), AF)
    with pytest.raises(FormationError, match=r"^state: "):
        point_mass_derivatives([0, 0, 0, 30.0], Controls(0, 1, 0), AF)
    with pytest.raises(FormationError, match=r"^controls\.n: "):
        point_mass_derivatives([0, 0, 0, 30.0, 0, 0], Controls(0, math.nan, 0), AF)
    with pytest.raises(FormationError, match=r"^v: zero"):
        velocity_to_path([0.0, 0.0, 0.0])
    with pytest.raises(FormationError, match=r"^v: vertical"):
        velocity_to_path([0.0, 0.0, 5.0])
    with pytest.raises(FormationError, match="broadcast"):
        accel_to_controls(np.zeros((3, 3)), np.full(2, 30.0), 0.0, 0.0, AF)


def test_float_rates_equal_the_checked_model_on_random_states() -> None:
    """point_mass_rates (float arithmetic, the vehicle's inner loop) against point_mass_derivatives."""
    from formation_core.flight import in_flight_envelope, point_mass_rates

    rng = np.random.default_rng(11)
    for _ in range(500):
        x = [rng.uniform(-1e4, 1e4), rng.uniform(-1e4, 1e4), rng.uniform(-400.0, 19000.0), rng.uniform(5.0, 90.0)]
        x += [rng.uniform(-1.4, 1.4), rng.uniform(-math.pi, math.pi)]
        phi, n, thrust = rng.uniform(-1.3, 1.3), rng.uniform(-1.5, 4.5), rng.uniform(-150.0, 300.0)
        assert in_flight_envelope(x)
        fast = np.array(point_mass_rates(x, phi, n, thrust, AF))
        checked = point_mass_derivatives(np.array(x), np.array((phi, n, thrust)), AF)
        np.testing.assert_allclose(fast, checked, rtol=1e-12, atol=1e-12)


def test_flight_envelope_test_rejects_what_the_checked_model_refuses() -> None:
    from formation_core.flight import in_flight_envelope

    good = [0.0, 0.0, 300.0, 40.0, 0.1, 0.0]
    assert in_flight_envelope(good)
    for index, bad in ((3, 0.0), (3, -5.0), (4, math.pi / 2), (2, 25000.0), (2, -600.0), (0, math.nan), (5, math.inf)):
        x = list(good)
        x[index] = bad
        assert not in_flight_envelope(x)
        with pytest.raises(FormationError):
            point_mass_derivatives(np.array(x), np.array((0.0, 1.0, 50.0)), AF)


def test_float_density_equals_the_isa_table_function() -> None:
    from formation_core.atmosphere import density_unchecked

    for h in np.linspace(-500.0, 20000.0, 411):
        assert density_unchecked(float(h)) == pytest.approx(float(isa(h)[2]), rel=1e-13)


# ------------------------------------------------------------------ field checks: scalars and arrays alike


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda af, x: flight.drag(x, 100.0, 1.0, af), ("V", "finite")),
        (lambda af, x: flight.drag(40.0, x, 1.0, af), ("h", "finite")),
        (lambda af, x: flight.drag(40.0, 100.0, x, af), ("n", "finite")),
    ],
)
def test_a_non_finite_field_is_named_as_a_scalar_and_in_an_array(call, words) -> None:
    """The scalar fast path of the field checks gives the array path's verdict and message."""
    af = flight.default_airframe()
    for bad in (math.nan, math.inf, np.array([1.0, math.nan])):
        with pytest.raises(FormationError) as err:
            call(af, bad)
        assert all(w in str(err.value) for w in words), str(err.value)


def test_out_of_range_scalars_are_refused_like_arrays() -> None:
    af = flight.default_airframe()
    for V in (0.0, -3.0, np.array([40.0, -3.0])):
        with pytest.raises(FormationError, match="V: airspeed must be > 0"):
            flight.drag(V, 100.0, 1.0, af)
    for h in (-1000.0, 30000.0, np.array([0.0, 30000.0])):
        with pytest.raises(FormationError, match="outside the ISA model range"):
            density(h, field="h")
    with pytest.raises(FormationError, match="flight-path angle"):
        flight.path_to_velocity(40.0, math.pi / 2, 0.0)
    with pytest.raises(FormationError, match="zero velocity"):
        flight.velocity_to_path(np.zeros(3))
    with pytest.raises(FormationError, match="vertical velocity"):
        flight.velocity_to_path(np.array([0.0, 0.0, 5.0]))
    # and accepted values give the array path's numbers, element for element
    hs = np.array([0.0, 150.0, 12000.0])
    assert [float(density(h)) for h in hs] == density(hs).tolist()
    Vs = np.array([20.0, 40.0, 70.0])
    assert [float(flight.drag(V, 300.0, 1.5, af)) for V in Vs] == flight.drag(Vs, 300.0, 1.5, af).tolist()
