"""mavlink_bridge.clock_start: one clock subscription releases every aircraft of a process."""

from __future__ import annotations

import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the sourced ROS workspace (source ros2_ws/activate.sh)")

from mavlink_bridge.clock_start import ClockStart  # noqa: E402

from formation_msgs.msg import VirtualLeaderState  # noqa: E402
from formation_ros import names  # noqa: E402

pytestmark = pytest.mark.ros


@pytest.fixture
def node():
    context = rclpy.Context()
    rclpy.init(context=context)
    n = rclpy.create_node("clock_start_test", context=context)
    yield n
    n.destroy_node()
    rclpy.shutdown(context=context)


def test_every_aircraft_is_released_before_any_report_and_only_once(node) -> None:
    events: list[str] = []

    def bridge(i: int):
        def release(msg: VirtualLeaderState):
            events.append(f"release {i} at t={msg.header.stamp.nanosec}")
            return lambda: events.append(f"report {i}")

        return release

    clock = ClockStart(node, [bridge(1), bridge(2), bridge(3), lambda msg: None])
    assert [t for t, _ in node.get_subscriber_names_and_types_by_node("clock_start_test", "/")] == [
        names.VIRTUAL_LEADER
    ]
    first, second = VirtualLeaderState(), VirtualLeaderState()
    second.header.stamp.nanosec = 100_000_000
    clock._on_sample(first)
    clock._on_sample(second)  # a later sample releases nothing
    assert events == [
        "release 1 at t=0",
        "release 2 at t=0",
        "release 3 at t=0",
        "report 1",
        "report 2",
        "report 3",
    ]
    assert clock.heard is first
