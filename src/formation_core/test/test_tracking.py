

def test_along_track_envelope_clips_only_the_component_along_the_measured_velocity() -> None:
    tracking = PlanTracking(kp=0.3, kv=1.0, limit=3.0)
    p, v = np.zeros(2), np.array((30.0, 40.0))  # heading (0.6, 0.8)
    e, n = np.array((0.6, 0.8)), np.array((-0.8, 0.6))
    free = tracking.command(0.4 * e + 1.5 * n, p, v + 2.0 * e, p, v)  # along 0.4 + kv 2.0 = 2.4
    clipped = tracking.command(0.4 * e + 1.5 * n, p, v + 2.0 * e, p, v, u_along=(-0.9, 0.45))
    assert float(free @ e) == pytest.approx(2.4, abs=1e-12)
    assert float(clipped @ e) == pytest.approx(0.45, abs=1e-12)
    assert float(clipped @ n) == pytest.approx(float(free @ n), abs=1e-12) == pytest.approx(1.5, abs=1e-12)
    braking = tracking.command(np.zeros(2), p, v - 3.0 * e, p, v, u_along=(-0.9, 0.45))
    np.testing.assert_allclose(braking, -0.9 * e, atol=1e-12)
