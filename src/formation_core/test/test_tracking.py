"""Plan tracking (deviation D20) against the analytic solution of a first-order-lag plant.

The oracle: an aircraft whose acceleration follows the command through a first-order lag,
``tau a' + a = u``, integrated exactly between commands (the matrix exponential of the lag and
the double integrator, scipy.linalg.expm) with ``u = PlanTracking.command(...)`` re-computed
every 10 ms, behind a plan of constant jerk ``j``. The tracking error ``e = p_plan - p`` obeys
``tau e''' + e'' + kv e' + kp e = tau j`` (formation_core.tracking), so it settles at
``tau j / kp`` when ``kv > tau kp`` (Routh) and grows without bound when ``kv < tau kp``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from formation_core.tracking import PlanTracking
from scipy.linalg import expm

H = 0.01  # command period [s]


def _fly(tracking: PlanTracking, tau: float, jerk: float, t_end: float) -> np.ndarray:
    """Tracking error p_plan - p along x at every command over [0, t_end] (a plan of constant
    jerk along x, 2-D states; the command held over each period, the plant solved exactly)."""
    a_c = np.array(((0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0 / tau)))
    b_c = np.array((0.0, 0.0, 1.0 / tau))
    m = expm(np.block([[a_c, b_c[:, None]], [np.zeros((1, 4))]]) * H)
    ad, bd = m[:3, :3], m[:3, 3]
    x = np.zeros((3, 2))  # rows p, v, a; columns the two axes
    errors = []
    for k in range(round(t_end / H)):
        t = k * H
        p_plan, v_plan, a_plan = (np.array((c, 0.0)) for c in (jerk * t**3 / 6.0, jerk * t**2 / 2.0, jerk * t))
        errors.append(p_plan[0] - x[0, 0])
        u = tracking.command(a_plan, p_plan, v_plan, x[0], x[1])
        x = ad @ x + np.outer(bd, u)
    return np.array(errors)


def test_tracking_error_settles_at_the_analytic_steady_state_of_the_lag() -> None:
    tau, jerk = 1.1, 0.2
    tracking = PlanTracking(kp=0.3, kv=1.0, limit=1e6)
    e = _fly(tracking, tau, jerk, 80.0)
    # the command held over 10 ms adds at most that much lag: within 2 %
    assert e[-1] == pytest.approx(tau * jerk / tracking.kp, rel=0.02)
    # with a lag 100 times shorter the error is 100 times smaller (the feed-forward is the plan's)
    assert abs(_fly(tracking, tau / 100.0, jerk, 80.0)[-1]) < 0.02 * tau * jerk / tracking.kp


def test_routh_bound_kv_against_tau_kp_separates_stable_from_unstable() -> None:
    tau = 1.1
    settled = tau * 1e-3 / 0.3
    stable = _fly(PlanTracking(kp=0.3, kv=1.5 * tau * 0.3, limit=1e6), tau, 1e-3, 300.0)
    unstable = _fly(PlanTracking(kp=0.3, kv=0.7 * tau * 0.3, limit=1e6), tau, 1e-3, 300.0)
    assert abs(stable[-1] - settled) < 0.05 * settled
    assert np.max(np.abs(unstable[-1000:])) > 100.0 * settled


def test_correction_is_the_pd_pull_bounded_in_norm_keeping_its_direction() -> None:
    tracking = PlanTracking(kp=0.5, kv=2.0, limit=3.0)
    p, v = np.array((10.0, -4.0)), np.array((45.0, 1.0))
    dp, dv, far = np.array((1.0, 0.5)), np.array((0.2, -0.1)), np.array((30.0, 40.0))
    small = tracking.correction(p + dp, v + dv, p, v)
    np.testing.assert_allclose(small, 0.5 * dp + 2.0 * dv, rtol=0, atol=1e-12)
    big = tracking.correction(p + far, v, p, v)
    assert float(np.linalg.norm(big)) == pytest.approx(3.0, rel=1e-12)
    np.testing.assert_allclose(big / np.linalg.norm(big), (0.6, 0.8), rtol=0, atol=1e-12)
    a_plan = np.array((0.3, -0.2))
    np.testing.assert_allclose(tracking.command(a_plan, p + far, v, p, v), a_plan + big, atol=1e-12)


def test_off_by_default_and_bad_gains_are_named() -> None:
    assert not PlanTracking().active
    assert PlanTracking(kp=0.3).active and PlanTracking(kv=1.0).active
    for kwargs, field in (({"kp": -1.0}, "kp"), ({"kv": math.nan}, "kv"), ({"limit": 0.0}, "limit")):
        with pytest.raises(ValueError, match=field):
            PlanTracking(**kwargs)


def test_along_track_envelope_clips_only_the_component_along_the_measured_velocity() -> None:
    tracking = PlanTracking(kp=0.3, kv=1.0, limit=3.0)
    p, v = np.zeros(2), np.array((30.0, 40.0))  # heading (0.6, 0.8)
    e, n = np.array((0.6, 0.8)), np.array((-0.8, 0.6))
    free = tracking.command(0.4 * e + 1.5 * n, p, v + 2.0 * e, p, v)  # along 0.4 + kv 2.0 = 2.4
    clipped = tracking.command(0.4 * e + 1.5 * n, p, v + 2.0 * e, p, v, u_along=(-0.9, 0.45))
    assert float(free @ e) == pytest.approx(2.4, abs=1e-12)
    assert float(clipped @ e) == pytest.approx(0.45, abs=1e-12)
    assert float(clipped @ n) == pytest.approx(float(free @ n), abs=1e-12)
    assert float(clipped @ n) == pytest.approx(1.5, abs=1e-12)
    braking = tracking.command(np.zeros(2), p, v - 3.0 * e, p, v, u_along=(-0.9, 0.45))
    np.testing.assert_allclose(braking, -0.9 * e, atol=1e-12)
