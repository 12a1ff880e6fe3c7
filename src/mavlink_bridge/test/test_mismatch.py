"""The bridge's mismatch integrators per axis (mavlink_bridge.bridge.MismatchCorrector).

The oracle is the integrator written out by hand in the path frame: along the velocity (thrust),
across it in the horizontal plane (bank), and the across-track error's vertical part (load
factor), each at its own gain, the realised acceleration being the sample's finite difference.
"""

from __future__ import annotations

import numpy as np
import pytest
from mavlink_bridge.bridge import MismatchCorrector, VehicleSample


def _sample(v, a) -> VehicleSample:
    v, a = np.array(v, dtype=float), np.array(a, dtype=float)
    return VehicleSample(seq=1, time_boot_ms=20, received=0.0, p=np.zeros(3), v=v, a=a)


def _integrate(corrector: MismatchCorrector, u, sample: VehicleSample, dt: float = 0.02) -> np.ndarray:
    corrector.corrected(np.array(u, dtype=float))
    corrector.observe(sample, None, None, dt)
    return corrector.c.copy()


def test_vertical_gain_integrates_only_the_load_factor_part() -> None:
    u, s = (0.5, 1.0, 0.3), _sample((45.0, 0.0, 0.0), (0.1, 0.2, -0.1))  # error (0.4, 0.8, 0.4)
    c = _integrate(MismatchCorrector(ki=0.0, ki_along=0.0, ki_vertical=2.0), u, s)
    np.testing.assert_allclose(c, (0.0, 0.0, 2.0 * 0.4 * 0.02), rtol=0, atol=1e-15)
    c = _integrate(MismatchCorrector(ki=1.0, ki_along=0.5, ki_vertical=3.0), u, s)
    np.testing.assert_allclose(c, (0.5 * 0.4 * 0.02, 1.0 * 0.8 * 0.02, 3.0 * 0.4 * 0.02), rtol=0, atol=1e-15)


def test_vertical_gain_defaults_to_the_across_track_gain_bit_for_bit() -> None:
    u, s = (0.37, -1.2, 0.8), _sample((30.0, 20.0, 2.0), (0.3, 0.1, -0.2))
    implicit = _integrate(MismatchCorrector(ki=0.7, ki_along=0.4), u, s)
    explicit = _integrate(MismatchCorrector(ki=0.7, ki_along=0.4, ki_vertical=0.7), u, s)
    assert np.array_equal(implicit, explicit)
    assert np.array_equal(_integrate(MismatchCorrector(), u, s), np.zeros(3))  # all gains 0: off


def test_a_negative_vertical_gain_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="ki_vertical"):
        MismatchCorrector(ki=1.0, ki_vertical=-0.5)
