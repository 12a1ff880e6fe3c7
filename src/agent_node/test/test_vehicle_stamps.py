"""agent_node.node.measured_monotonic: a real-time agent dates its aircraft's measured state by
the measurement's stamp, so that the telemetry's way to it counts as age (its dead reckoning
covers it), and falls back to the arrival when the stamp cannot be a delay."""

from __future__ import annotations

import pytest

pytest.importorskip("rclpy")

from agent_node.node import STAMP_MAX_AGE, STAMP_MAX_AHEAD, measured_monotonic

WALL, NOW = 1_800_000_000.0, 5000.0  # system and monotonic clocks at the same instant


def test_a_stamped_state_is_as_old_as_its_stamp_says_on_the_monotonic_clock() -> None:
    # measured 80 ms ago, arrived 20 ms ago: 80 ms old, whatever the arrival
    assert measured_monotonic(WALL - 0.080, NOW - 0.020, WALL, NOW) == pytest.approx(NOW - 0.080, abs=1e-6)
    # a model a step ahead of the wall clock (mavlink_bridge.vehicle.system_time): slightly ahead
    assert measured_monotonic(WALL + 0.010, NOW, WALL, NOW) == pytest.approx(NOW + 0.010, abs=1e-6)


@pytest.mark.parametrize("offset", [STAMP_MAX_AHEAD + 0.01, -(STAMP_MAX_AGE + 0.01), 3600.0, -3600.0])
def test_a_stamp_from_a_clock_that_disagrees_is_replaced_by_the_arrival(offset: float) -> None:
    assert measured_monotonic(WALL + offset, NOW - 0.020, WALL, NOW) == NOW - 0.020
