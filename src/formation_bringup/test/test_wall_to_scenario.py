"""formation_bringup.monitor.WallToScenario: the aircraft's wall-clock stamps in scenario time."""

from __future__ import annotations

import pytest
from formation_bringup.monitor import WallToScenario


def test_the_fastest_delivery_sets_the_offset() -> None:
    clock = WallToScenario()
    assert clock.scenario_time(1000.0) is None  # before the swarm's clock is heard
    start = 1.8e9  # the wall time of scenario time 0
    for k, delay in enumerate((0.030, 0.004, 0.250, 0.011)):  # delivery delays of the samples k dt
        clock.observe(start + 0.1 * k + delay, 0.1 * k)
    # the smallest delay (4 ms) is the estimate's only error
    assert clock.scenario_time(start + 12.5) == pytest.approx(12.5 - 0.004, abs=1e-6)
