"""Tests of the RK4 step (eqs. 16-17), the double integrator (eq. 5) and the limits of eq. 18.

Oracles: closed-form ODE solutions, the matrix exponential, Simpson's rule
error term and the Taylor polynomial RK4 reproduces on linear systems.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from formation_core.errors import FormationError
from formation_core.integrate import (
    RK4_B,
    RK4_C,
    double_integrator_rhs,
    rk4_step,
    rk4_step_with_slope,
    saturate_norm,
    saturate_speed,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.linalg import expm


def _integrate(f, x0, t_end: float, steps: int) -> np.ndarray:
    h = t_end / steps
    x = np.asarray(x0, dtype=float)
    for i in range(steps):
        x = rk4_step(f, i * h, x, h)
    return x


def _observed_orders(f, x0, exact: np.ndarray, t_end: float, steps=(10, 20, 40, 80)) -> np.ndarray:
    errors = np.array([np.max(np.abs(_integrate(f, x0, t_end, n) - exact)) for n in steps])
    return np.log2(errors[:-1] / errors[1:])


# --------------------------------------------------------------------------- RK4 convergence


def test_butcher_tableau_is_classic_rk4() -> None:
    assert RK4_C == (0.0, 0.5, 0.5, 1.0)
    assert sum(RK4_B) == pytest.approx(1.0)
    np.testing.assert_allclose(RK4_B, (1 / 6, 1 / 3, 1 / 3, 1 / 6), rtol=1e-15)


def test_fourth_order_on_harmonic_oscillator() -> None:
    w, t_end = 2.0, 3.0
    f = double_integrator_rhs(lambda _t, p, _v: -(w**2) * p)
    exact = np.array([math.cos(w * t_end), -w * math.sin(w * t_end)])
    orders = _observed_orders(f, [1.0, 0.0], exact, t_end)
    assert np.all(np.abs(orders - 4.0) < 0.3), orders


def test_fourth_order_on_nonautonomous_riccati() -> None:
    # ydot = -2 t y^2, y(0) = 1  ->  y = 1 / (1 + t^2)
    t_end = 2.0
    orders = _observed_orders(lambda t, y: -2.0 * t * y**2, np.array([1.0]), 1.0 / (1.0 + t_end**2), t_end)
    assert np.all(np.abs(orders - 4.0) < 0.3), orders


def test_fourth_order_on_damped_double_integrator_batch() -> None:
    # N = 3 agents in d = 2, u = -k p - c v, state (2, N, d); oracle: matrix exponential per component
    k, c, t_end = 1.5, 0.8, 4.0
    rng = np.random.default_rng(0)
    x0 = rng.normal(size=(2, 3, 2))
    f = double_integrator_rhs(lambda _t, p, v: -k * p - c * v)
    phi = expm(np.array([[0.0, 1.0], [-k, -c]]) * t_end)
    exact = np.einsum("ij,j...->i...", phi, x0)
    orders = _observed_orders(f, x0, exact, t_end)
    assert np.all(np.abs(orders - 4.0) < 0.3), orders
    assert np.max(np.abs(_integrate(f, x0, t_end, 80) - exact)) < 1e-6


def test_linear_system_step_is_the_fourth_order_taylor_polynomial() -> None:
    rng = np.random.default_rng(1)
    A = rng.normal(size=(4, 4))
    x0 = rng.normal(size=4)
    h = 0.3
    hA = h * A
    taylor = np.eye(4) + hA + hA @ hA / 2 + hA @ hA @ hA / 6 + hA @ hA @ hA @ hA / 24
    np.testing.assert_allclose(rk4_step(lambda _t, x: A @ x, 0.0, x0, h), taylor @ x0, rtol=1e-13, atol=1e-14)


def test_quadrature_exact_up_to_cubic_and_simpson_error_for_quartic() -> None:
    # With f = f(t) RK4 is Simpson's rule: exact when x(t) is a polynomial of degree <= 4
    # (f of degree <= 3), and off by h^5 / 120 for f = t^4.
    t0, h = 0.7, 1.3
    cubic = lambda t, x: np.full_like(x, 2.0 - 3.0 * t + 0.5 * t**2 + 4.0 * t**3)  # noqa: E731
    primitive = lambda t: 2.0 * t - 1.5 * t**2 + t**3 / 6.0 + t**4  # noqa: E731
    x1 = rk4_step(cubic, t0, np.array([5.0]), h)
    assert x1[0] == pytest.approx(5.0 + primitive(t0 + h) - primitive(t0), rel=1e-14)
    quartic = lambda t, x: np.full_like(x, t**4)  # noqa: E731
    x1 = rk4_step(quartic, t0, np.array([0.0]), h)
    exact = ((t0 + h) ** 5 - t0**5) / 5.0
    assert x1[0] - exact == pytest.approx(h**5 / 120.0, rel=1e-10)


def test_local_error_is_fifth_order() -> None:
    # one step of ydot = -2 t y^2 from t0 = 0.5 against the exact solution: error O(h^5)
    t0 = 0.5
    y0 = np.array([1.0 / (1.0 + t0**2)])
    f = lambda t, y: -2.0 * t * y**2  # noqa: E731
    errs = [abs(rk4_step(f, t0, y0, h)[0] - 1.0 / (1.0 + (t0 + h) ** 2)) for h in (0.1, 0.05)]
    assert math.log2(errs[0] / errs[1]) == pytest.approx(5.0, abs=0.3)


def test_step_with_slope_reports_mean_acceleration() -> None:
    u = np.array([[0.5, -1.0, 2.0], [0.0, 3.0, -0.2]])
    f = double_integrator_rhs(lambda _t, _p, _v: u)
    x0 = np.stack([np.arange(6.0).reshape(2, 3), np.ones((2, 3))])
    h = 0.25
    x1, slope = rk4_step_with_slope(f, 10.0, x0, h)
    np.testing.assert_allclose(x1, x0 + h * slope, rtol=1e-15)
    np.testing.assert_allclose(slope[1], u, rtol=1e-15)
    # constant acceleration: p(t) is quadratic, so RK4 is exact
    np.testing.assert_allclose(x1[0], x0[0] + h * x0[1] + 0.5 * h**2 * u, rtol=1e-14)
    np.testing.assert_allclose(x1[1], x0[1] + h * u, rtol=1e-14)


def test_double_integrator_accepts_broadcast_accel_and_rejects_bad_shapes() -> None:
    f = double_integrator_rhs(lambda _t, _p, _v: np.array([0.0, -9.8]))
    x = np.zeros((2, 4, 2))
    assert f(0.0, x).shape == (2, 4, 2)
    with pytest.raises(FormationError, match=r"^x: "):
        f(0.0, np.zeros((3, 4, 2)))
    g = double_integrator_rhs(lambda _t, _p, _v: np.zeros(3))
    with pytest.raises(FormationError, match=r"^accel_fn: "):
        g(0.0, x)


def test_rk4_errors_name_the_input() -> None:
    f = lambda _t, x: -x  # noqa: E731
    with pytest.raises(FormationError, match=r"^h: "):
        rk4_step(f, 0.0, [1.0], math.nan)
    with pytest.raises(FormationError, match=r"^t: "):
        rk4_step(f, math.inf, [1.0], 0.1)
    with pytest.raises(FormationError, match=r"^x: contains NaN"):
        rk4_step(f, 0.0, [1.0, math.nan], 0.1)
    with pytest.raises(FormationError, match=r"^f: stage 1 returned shape"):
        rk4_step(lambda _t, x: np.zeros(3), 0.0, [1.0], 0.1)
    with pytest.raises(FormationError, match=r"^f: stage 2 returned NaN"):
        rk4_step(lambda t, x: np.where(t > 0.0, math.nan, x), 0.0, [1.0], 0.1)


# --------------------------------------------------------------------------- eq. 18 limits

# Bounded, physically sized examples on a 1e-3 grid (exact zeros and exact boundary hits included).
_component = st.integers(-(10**6), 10**6).map(lambda i: i / 1000.0)
_rows = st.integers(1, 6).flatmap(
    lambda n: st.integers(1, 4).flatmap(lambda d: arrays(np.float64, (n, d), elements=_component))
)
_limit = st.integers(0, 500_000).map(lambda i: i / 1000.0)


def _assert_same_direction(out: np.ndarray, v: np.ndarray) -> None:
    nv = np.linalg.norm(v, axis=-1)
    no = np.linalg.norm(out, axis=-1)
    both = (nv > 0.0) & (no > 0.0)  # a zero output is only allowed by a zero limit (checked by the callers)
    cos = np.einsum("ij,ij->i", out[both], v[both]) / (no[both] * nv[both])
    np.testing.assert_allclose(cos, 1.0, atol=1e-12)


@settings(max_examples=150, deadline=None)
@given(u=_rows, u_max=_limit)
def test_saturate_norm_properties(u: np.ndarray, u_max: float) -> None:
    out = saturate_norm(u, u_max)
    norm_u = np.linalg.norm(u, axis=-1)
    norm_out = np.linalg.norm(out, axis=-1)
    assert out.shape == u.shape
    assert np.all(norm_out <= u_max * (1.0 + 1e-12) + 1e-300)
    _assert_same_direction(out, u)
    if u_max > 0.0:
        assert np.all(norm_out[norm_u > 0.0] > 0.0)
    inside = norm_u <= u_max
    np.testing.assert_array_equal(out[inside], u[inside])
    np.testing.assert_allclose(norm_out[~inside], u_max, rtol=1e-12)


@settings(max_examples=150, deadline=None)
@given(v=_rows, lo=_limit, span=_limit)
def test_saturate_speed_properties(v: np.ndarray, lo: float, span: float) -> None:
    hi = lo + span
    out = saturate_speed(v, lo, hi)
    norm_v = np.linalg.norm(v, axis=-1)
    norm_out = np.linalg.norm(out, axis=-1)
    assert np.all(norm_out >= lo * (1.0 - 1e-12))
    assert np.all(norm_out <= hi * (1.0 + 1e-12))
    _assert_same_direction(out, v)
    if hi > 0.0:
        assert np.all(norm_out[norm_v > 0.0] > 0.0)
    valid = (norm_v >= lo) & (norm_v <= hi)
    np.testing.assert_array_equal(out[valid], v[valid])


def test_saturate_speed_zero_vector_uses_fallback_heading() -> None:
    v = np.array([[0.0, 0.0], [3.0, 4.0], [0.0, 0.0]])
    out = saturate_speed(v, 20.0, 40.0)
    np.testing.assert_allclose(out, [[20.0, 0.0], [12.0, 16.0], [20.0, 0.0]])
    chi = np.array([math.pi / 2, 0.0, math.pi])
    out = saturate_speed(v, 20.0, 40.0, fallback=np.c_[np.cos(chi), np.sin(chi)] * 7.0)
    np.testing.assert_allclose(out, [[0.0, 20.0], [12.0, 16.0], [-20.0, 0.0]], atol=1e-12)
    # v_min = 0: a zero vector is valid and left alone
    np.testing.assert_array_equal(saturate_speed(np.zeros((1, 3)), 0.0, 5.0), np.zeros((1, 3)))


def test_saturation_per_row_limits_and_batch_shapes() -> None:
    u = np.ones((2, 3, 2)) * 10.0
    out = saturate_norm(u, np.array([[1.0, 2.0, 100.0], [0.0, 5.0, 1.0]]))
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), [[1.0, 2.0, math.sqrt(200.0)], [0.0, 5.0, 1.0]])
    np.testing.assert_array_equal(saturate_norm(u, math.inf), u)
    with pytest.raises(FormationError, match=r"^u_max: .*broadcast"):
        saturate_norm(u, np.ones(4))


@pytest.mark.parametrize(
    ("call", "pattern"),
    [
        (lambda: saturate_norm([[1.0, math.nan]], 1.0), r"^u: contains NaN"),
        (lambda: saturate_norm([[1.0, 2.0]], -1.0), r"^u_max: must be >= 0"),
        (lambda: saturate_norm([[1.0, 2.0]], math.nan), r"^u_max: must not be NaN"),
        (lambda: saturate_norm(3.0, 1.0), r"^u: must be an array of vectors"),
        (lambda: saturate_speed([[1.0, math.inf]], 1.0, 2.0), r"^v: contains inf"),
        (lambda: saturate_speed([[1.0, 2.0]], 3.0, 2.0), r"^v_min: must be <= v_max"),
        (lambda: saturate_speed([[1.0, 2.0]], -1.0, 2.0), r"^v_min: must be >= 0"),
        (lambda: saturate_speed([[1.0, 2.0]], 1.0, math.nan), r"^v_max: must not be NaN"),
        (lambda: saturate_speed([[0.0, 0.0]], 1.0, 2.0, fallback=[0.0, 0.0]), r"^fallback: "),
    ],
)
def test_saturation_errors_name_the_field(call, pattern: str) -> None:
    with pytest.raises(FormationError, match=pattern):
        call()
