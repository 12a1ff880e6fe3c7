"""Tests of formation_core.maneuver: C2 monotone interpolation of A(t), b(t) (eq. 22)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from formation_core.affine import zhao_example
from formation_core.errors import ScenarioError
from formation_core.maneuver import (
    AffineSample,
    Keyframe,
    Maneuver,
    phase1_keyframes,
    rotation,
    scaling,
    shear,
    translation,
)


def channels(sample: AffineSample) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stack [A, b] entries of a (vectorised) sample: values, first, second derivatives, each (K, d^2 + d)."""
    k = sample.A.shape[0]
    return (
        np.hstack([sample.A.reshape(k, -1), sample.b]),
        np.hstack([sample.dA.reshape(k, -1), sample.db]),
        np.hstack([sample.ddA.reshape(k, -1), sample.ddb]),
    )


def random_maneuver(rng: np.random.Generator, count: int = 9) -> Maneuver:
    t = np.cumsum(rng.uniform(0.5, 4.0, size=count))
    frames = []
    for k in range(count):
        A = 3.0 * np.eye(2) + rng.uniform(-1.0, 1.0, size=(2, 2))  # diagonally dominant: stays nonsingular
        if k and rng.random() < 0.3:
            A = frames[-1].A.copy()  # some flat segments
        b = rng.uniform(-50, 50, size=2)
        frames.append(Keyframe(t[k], A, b))
    return Maneuver(frames)


# ----------------------------------------------------------------------------- requirement (1)


def test_exactly_constant_between_equal_keyframes() -> None:
    A1, A2 = np.array([[1.0, 0.2], [0.0, 1.0]]), np.array([[2.0, 0.2], [0.3, 1.0]])
    b = np.array([3.0, -4.0])
    m = Maneuver([Keyframe(0, A1, b), Keyframe(2, A2, b), Keyframe(5, A2, b), Keyframe(7, A1, b + 1)])
    ts = np.linspace(2.0, 5.0, 301)
    s = m.evaluate_many(ts)
    assert np.all(s.A == A2) and np.all(s.b == b)
    assert np.all(s.dA == 0.0) and np.all(s.ddA == 0.0) and np.all(s.db == 0.0) and np.all(s.ddb == 0.0)
    # entries equal at consecutive keyframes stay constant there too (A[0, 1] = 0.2 on [0, 5])
    s = m.evaluate_many(np.linspace(0.0, 5.0, 501))
    assert np.all(s.A[:, 0, 1] == 0.2)


# ----------------------------------------------------------------------------- requirement (2)


def test_monotone_run_keeps_its_speed_through_interior_keyframes() -> None:
    t = [0.0, 2.0, 3.0, 6.0, 7.0]
    ax = [1.0, 1.5, 2.5, 2.8, 3.0]  # increasing A[0, 0]
    bx = [0.0, 10.0, 50.0, 60.0, 100.0]  # increasing, not linear
    m = Maneuver([Keyframe(tk, np.diag([a, 1.0]), [x, 0.0]) for tk, a, x in zip(t, ax, bx, strict=True)])
    for tk in t[1:-1]:
        s = m.evaluate(tk)
        assert s.dA[0, 0] > 0.05
        assert s.db[0] > 1.0
    # and the rate never drops to zero inside the run
    ts = np.linspace(0.01, 6.99, 2000)
    assert np.all(m.evaluate_many(ts).db[:, 0] > 0.0)
    assert np.all(m.evaluate_many(ts).dA[:, 0, 0] > 0.0)


def test_local_extremum_has_zero_slope() -> None:
    m = Maneuver([Keyframe(0, np.eye(2), [0, 0]), Keyframe(1, np.eye(2), [5, 0]), Keyframe(2, np.eye(2), [1, 0])])
    assert m.evaluate(1.0).db[0] == 0.0


# ----------------------------------------------------------------------------- requirement (3)


def test_constant_velocity_translation_is_reproduced_exactly() -> None:
    rng = np.random.default_rng(4)
    b0, v = np.array([12.0, -7.0]), np.array([45.0, -3.5])
    for count in (2, 3, 7):
        t = np.sort(rng.uniform(-10, 30, size=count))
        A = np.array([[2.0, 0.5], [0.0, 1.5]])
        m = Maneuver([Keyframe(tk, A, b0 + v * tk) for tk in t])
        ts = np.linspace(t[0], t[-1] + 20.0, 3001)  # including the cruise after the last keyframe
        s = m.evaluate_many(ts)
        np.testing.assert_allclose(s.b, b0 + np.outer(ts, v), rtol=0, atol=1e-10)
        np.testing.assert_allclose(s.db, np.broadcast_to(v, s.db.shape), rtol=0, atol=1e-11)
        np.testing.assert_allclose(s.ddb, 0.0, atol=1e-10)
        assert np.all(s.A == A)


# ----------------------------------------------------------------------------- requirement (4)


@pytest.mark.parametrize("seed", range(6))
def test_no_overshoot_between_keyframes(seed: int) -> None:
    rng = np.random.default_rng(seed)
    m = random_maneuver(rng)
    y = np.array([np.concatenate([f.A.ravel(), f.b]) for f in m.keyframes])
    for k in range(len(m.keyframes) - 1):
        ts = np.linspace(m.keyframes[k].t, m.keyframes[k + 1].t, 400)
        val, _, _ = channels(m.evaluate_many(ts))
        lo, hi = np.minimum(y[k], y[k + 1]), np.maximum(y[k], y[k + 1])
        span = np.maximum(hi - lo, 1.0)
        assert np.all(val >= lo - 1e-12 * span) and np.all(val <= hi + 1e-12 * span)
        # monotone on the segment: first derivative never against the secant
        _, d1, _ = channels(m.evaluate_many(ts))
        assert np.all(d1 * np.sign(y[k + 1] - y[k]) >= -1e-9)


def test_keyframes_are_interpolated() -> None:
    m = random_maneuver(np.random.default_rng(9))
    for f in m.keyframes:
        s = m.evaluate(f.t)
        np.testing.assert_allclose(s.A, f.A, atol=1e-12)
        np.testing.assert_allclose(s.b, f.b, atol=1e-12)


# ----------------------------------------------------------------------------- requirement (5)


@pytest.mark.parametrize("seed", range(4))
def test_c2_across_knots(seed: int) -> None:
    m = random_maneuver(np.random.default_rng(100 + seed))
    for f in m.keyframes[1:]:  # before the first keyframe the plan is held (documented jump in db)
        for eps in (1e-4, 1e-6):
            left = channels(m.evaluate_many([f.t - eps]))
            right = channels(m.evaluate_many([f.t + eps]))
            for order, (lv, rv) in enumerate(zip(left, right, strict=True)):
                scale = np.abs(channels(m.evaluate_many([f.t - 0.5, f.t + 0.5]))[order]).max() + 1.0
                # a jump would not shrink with eps; continuity leaves O(eps) differences
                assert np.abs(lv - rv).max() <= 200 * eps * scale, (f.t, order)


@pytest.mark.parametrize("seed", range(4))
def test_derivatives_match_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(200 + seed)
    m = random_maneuver(rng)
    h = 1e-4
    knots = np.array([f.t for f in m.keyframes])
    ts = rng.uniform(m.t_start - 2.0, m.t_end + 5.0, size=400)
    ts = ts[np.min(np.abs(ts[:, None] - knots[None, :]), axis=1) > 10 * h]
    val_p = channels(m.evaluate_many(ts + h))[0]
    val_0, d1, d2 = channels(m.evaluate_many(ts))
    val_m = channels(m.evaluate_many(ts - h))[0]
    np.testing.assert_allclose(d1, (val_p - val_m) / (2 * h), atol=1e-5 * (1 + np.abs(d1).max()))
    np.testing.assert_allclose(d2, (val_p - 2 * val_0 + val_m) / h**2, atol=2e-3 * (1 + np.abs(d2).max()))
    # first derivative integrates back to the value (trapezoid on a fine grid across several knots)
    grid = np.linspace(m.t_start, m.t_end, 20001)
    val, d1g, _ = channels(m.evaluate_many(grid))
    integral = np.concatenate(
        [np.zeros((1, val.shape[1])), np.cumsum((d1g[1:] + d1g[:-1]) / 2 * np.diff(grid)[:, None], axis=0)]
    )
    np.testing.assert_allclose(val - val[0], integral, atol=1e-5 * (1 + np.abs(val).max()))


# ----------------------------------------------------------------------------- outside the keyframes


def test_hold_before_and_cruise_after() -> None:
    kf = [Keyframe(1.0, np.eye(2), [0, 0]), Keyframe(3.0, 2 * np.eye(2), [10, 5]), Keyframe(4.0, np.eye(2), [30, 5])]
    m = Maneuver(kf)
    before = m.evaluate(-5.0)
    assert np.array_equal(before.A, kf[0].A) and np.array_equal(before.b, kf[0].b)
    assert not before.dA.any() and not before.db.any() and not before.ddA.any()
    end = m.evaluate(4.0)
    np.testing.assert_allclose(end.dA, 0.0, atol=1e-12)  # A comes to rest at the last keyframe (C1 into the hold)
    assert end.db[0] > 0.0
    for t in (4.5, 10.0, 100.0):
        s = m.evaluate(t)
        assert np.array_equal(s.A, kf[-1].A)
        np.testing.assert_allclose(s.b, kf[-1].b + end.db * (t - 4.0), atol=1e-9)
        np.testing.assert_allclose(s.db, end.db, atol=0)
        assert not s.ddb.any()


def test_single_keyframe_is_static() -> None:
    m = Maneuver([{"t": 0.0, "A": rotation(0.3), "b": [1.0, 2.0]}])
    for t in (-1.0, 0.0, 5.0):
        s = m.evaluate(t)
        np.testing.assert_allclose(s.A, rotation(0.3))
        assert not s.db.any() and not s.dA.any()


# ----------------------------------------------------------------------------- time warp, targets


def test_time_warped_chain_rule_matches_finite_differences() -> None:
    m = random_maneuver(np.random.default_rng(31))

    def tau(t: float) -> float:
        return m.t_start + 0.8 * t + 0.5 * math.sin(0.7 * t)

    def tau_rate(t: float) -> float:
        return 0.8 + 0.35 * math.cos(0.7 * t)

    def tau_acc(t: float) -> float:
        return -0.245 * math.sin(0.7 * t)

    h = 1e-4
    for t in np.linspace(0.3, 20.0, 37):
        s = m.time_warped(tau(t), tau_rate(t), tau_acc(t))
        a_p, a_0, a_m = (m.evaluate(tau(t + dt)) for dt in (h, 0.0, -h))
        np.testing.assert_allclose(s.A, a_0.A, atol=0)
        np.testing.assert_allclose(s.dA, (a_p.A - a_m.A) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(s.db, (a_p.b - a_m.b) / (2 * h), atol=1e-5)
        np.testing.assert_allclose(s.ddA, (a_p.A - 2 * a_0.A + a_m.A) / h**2, atol=2e-3)
        np.testing.assert_allclose(s.ddb, (a_p.b - 2 * a_0.b + a_m.b) / h**2, atol=5e-2)


def test_targets_and_centroid_are_the_affine_image() -> None:
    r, _, _ = zhao_example()
    m = random_maneuver(np.random.default_rng(41))
    for t in (m.t_start, 3.7, 0.5 * (m.t_start + m.t_end), m.t_end + 2.0):
        s = m.evaluate(t)
        p, v, a = m.targets(r, t)
        for i, ri in enumerate(r):
            np.testing.assert_allclose(p[i], s.A @ ri + s.b, atol=1e-12)
            np.testing.assert_allclose(v[i], s.dA @ ri + s.db, atol=1e-12)
            np.testing.assert_allclose(a[i], s.ddA @ ri + s.ddb, atol=1e-12)
        c = m.centroid(r, t)
        for got, full in zip(c, (p, v, a), strict=True):
            np.testing.assert_allclose(got, full.mean(axis=0), atol=1e-9)


def test_evaluate_many_agrees_with_evaluate() -> None:
    m = random_maneuver(np.random.default_rng(51))
    ts = np.linspace(m.t_start - 1, m.t_end + 1, 57)
    many = m.evaluate_many(ts)
    for k, t in enumerate(ts):
        one = m.evaluate(float(t))
        for name in ("A", "b", "dA", "db", "ddA", "ddb"):
            np.testing.assert_array_equal(getattr(many, name)[k], getattr(one, name))


# ----------------------------------------------------------------------------- helpers


def test_transform_helpers_follow_their_documented_conventions() -> None:
    np.testing.assert_allclose(rotation(math.pi / 2) @ [1, 0], [0, 1], atol=1e-15)  # counter-clockwise
    r3 = rotation(0.4, dim=3)
    np.testing.assert_allclose(r3 @ r3.T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(r3 @ [0, 0, 1], [0, 0, 1])
    np.testing.assert_allclose(shear(0.5) @ [0, 2], [1, 2])
    np.testing.assert_allclose(scaling(2, 0.5) @ [1, 1], [2, 0.5])
    # composition applies right to left: scale y first, then rotate
    np.testing.assert_allclose((rotation(math.pi / 2) @ scaling(1, 0.5)) @ [0, 2], [-1, 0], atol=1e-15)
    np.testing.assert_array_equal(translation(1, 2, 3), [1.0, 2.0, 3.0])
    with pytest.raises(ScenarioError) as info:
        scaling(0, 1)
    assert info.value.field == "scaling.sx"


# ----------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("frames", "field"),
    [
        ([], "maneuver"),
        ([{"t": 0, "A": np.eye(2), "b": [0, 0]}, {"t": 0, "A": np.eye(2), "b": [1, 0]}], "maneuver[1].t"),
        (
            [
                {"t": 0, "A": np.eye(2), "b": [0, 0]},
                {"t": 1, "A": np.eye(2), "b": [0, 0]},
                {"t": 0.5, "A": np.eye(2), "b": [0, 0]},
            ],
            "maneuver[2].t",
        ),
        ([{"t": 0, "A": np.eye(2), "b": [0, 0]}, {"t": 1, "A": [[1, 2], [2, 4]], "b": [0, 0]}], "maneuver[1].A"),
        ([{"t": 0, "A": np.eye(2), "b": [0, 0]}, {"t": 1, "A": np.eye(3), "b": [0, 0, 0]}], "maneuver[1].A"),
        ([{"t": 0, "A": np.eye(2), "b": [0, 0, 0]}], "maneuver[0].b"),
        ([{"t": float("nan"), "A": np.eye(2), "b": [0, 0]}], "maneuver[0].t"),
        ([{"t": 0, "A": [[1, 0], [0, np.inf]], "b": [0, 0]}], "maneuver[0].A"),
        ([{"t": 0, "A": np.eye(4), "b": [0, 0, 0, 0]}], "maneuver[0].A"),
        ([{"t": 0, "b": [0, 0]}], "maneuver[0].A"),
        ([{"t": 0, "A": np.eye(2), "b": [0, 0], "c": 1}], "maneuver[0].c"),
        ([{"t": "soon", "A": np.eye(2), "b": [0, 0]}], "maneuver[0].t"),
        ([3.0], "maneuver[0]"),
        # 180 deg in one segment: entrywise interpolation passes through A = 0
        ([{"t": 0, "A": np.eye(2), "b": [0, 0]}, {"t": 4, "A": rotation(math.pi), "b": [0, 0]}], "maneuver[1].A"),
    ],
)
def test_validation_errors_name_the_field(frames: list, field: str) -> None:
    with pytest.raises(ScenarioError) as info:
        Maneuver(frames)
    assert info.value.field == field
    assert str(info.value).startswith(field + ":")


def test_keyframe_and_call_validation() -> None:
    with pytest.raises(ScenarioError) as info:
        Keyframe(0.0, np.eye(2), [0, 0, 0])
    assert info.value.field == "keyframe.b"
    m = Maneuver(phase1_keyframes())
    for call, field in (
        (lambda: m.evaluate(float("inf")), "t"),
        (lambda: m.evaluate_many([[0.0, 1.0]]), "ts"),
        (lambda: m.targets(np.zeros((3, 3)), 0.0), "nominal"),
        (lambda: m.time_warped(1.0, float("nan")), "tau_rate"),
        (lambda: phase1_keyframes(transition=5.0), "phase1.transition"),
    ):
        with pytest.raises(ScenarioError) as info:
            call()
        assert info.value.field == field


def test_keyframe_arrays_are_read_only() -> None:
    f = Keyframe(0.0, np.eye(2), [1.0, 2.0])
    with pytest.raises(ValueError):
        f.A[0, 0] = 5.0


# ----------------------------------------------------------------------------- Phase I


def test_phase1_schedule_matches_the_paper_and_is_flyable() -> None:
    frames = phase1_keyframes(scale=10.0, speed=45.0)
    times = [f.t for f in frames]
    assert times[0] == 0.0 and times[-1] == 40.0
    for event in (6.0, 13.0, 19.0, 24.0, 28.0, 36.0):
        assert event in times
    by_t = {f.t: f for f in frames}
    np.testing.assert_allclose(by_t[10.0].A, 10 * np.diag([1.0, 0.5]))
    np.testing.assert_allclose(by_t[23.0].A, 10 * rotation(math.pi / 6))
    np.testing.assert_allclose(by_t[32.0].A, 10 * shear(0.5))
    for f in frames:
        np.testing.assert_allclose(f.b, [45.0 * f.t, 0.0])
    m = Maneuver(frames)
    r, _, _ = zhao_example()
    ts = np.linspace(0.0, 50.0, 5001)
    s = m.evaluate_many(ts)
    v = np.einsum("kij,nj->kni", s.dA, r) + s.db[:, None, :]
    a = np.einsum("kij,nj->kni", s.ddA, r) + s.ddb[:, None, :]
    assert np.linalg.norm(a, axis=2).max() < 4.0  # m/s^2
    assert np.linalg.norm(v, axis=2).min() > 40.0  # never slows far from cruise
    np.testing.assert_allclose(s.b[:, 0], 45.0 * ts, atol=1e-9)
    # A is the identity shape at the end and held afterwards
    np.testing.assert_allclose(m.evaluate(45.0).A, 10 * np.eye(2))
    assert len(phase1_keyframes(dim=3)[0].b) == 3


def test_half_turn_split_into_quarter_turns_is_accepted() -> None:
    frames = [Keyframe(4.0 * k, rotation(k * math.pi / 2), [0.0, 0.0]) for k in range(3)]
    m = Maneuver(frames)
    sigma = np.linalg.svd(m.evaluate_many(np.linspace(0.0, 8.0, 801)).A, compute_uv=False)
    assert sigma.min() >= math.cos(math.pi / 4) - 1e-2  # mid-segment shrink of a 90 deg step is cos(45 deg)
