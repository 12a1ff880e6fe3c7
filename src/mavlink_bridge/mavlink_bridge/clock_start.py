"""The swarm's clock start, heard once per process: when the bridges release their aircraft.

In real time the bridges release their frozen aircraft when the virtual leader's first sample
arrives (:meth:`mavlink_bridge.node.BridgeNode.on_clock_start`), so that every aircraft leaves
its start point at t = 0, as on the ideal plant of "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
doi:10.3390/app14062292). A bridge host of K bridges hears that sample through one
subscription, not K: K readers of the one best-effort, depth-1 topic are served one per
executor round, and on a loaded machine each later one may find the first sample already
replaced by the second. Measured on ``scenarios/c172x_obstacles.yaml`` in real time (10 runs,
seven bridges in one host, one subscription each): the aircraft left 66-204 ms apart; the
closest approach, always between uav5 and the uav7 22 m behind it at the start, fell with uav5's
lag, to 11.97 m against a collision distance of 12 m at 169 ms. One callback releases every aircraft of
the process one after the other (eq. 4 and one SET_ATTITUDE_TARGET each, back to back), and only
then publishes their setpoints and logs.

After the first admitted sample the subscription stays (destroying a DDS reader blocked the
executor for about 50 ms) but defers (:class:`formation_ros.auth.Deferral`): later samples are
held raw, neither decoded nor verified, a dictionary store each.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from rclpy.node import Node

from formation_msgs.msg import VirtualLeaderState
from formation_ros import auth, names, qos

#: A listener of the clock's start: releases its aircraft at once and returns what is left to do
#: (publish, log), which waits until every aircraft of the process is released (None: nothing).
Release = Callable[[VirtualLeaderState], Callable[[], None] | None]


class ClockStart:
    """One subscription of ``/formation/virtual_leader`` (real-time QoS) on ``node`` that hands
    the first admitted sample to every one of ``listeners`` (:data:`Release`), in order, then runs
    what they returned, and ignores the later samples."""

    def __init__(self, node: Node, listeners: Sequence[Release]) -> None:
        self.listeners = list(listeners)
        self.heard: VirtualLeaderState | None = None  # the first admitted sample
        self._gate = auth.Deferral()
        self.subscription: Any = auth.subscription(
            node,
            VirtualLeaderState,
            names.VIRTUAL_LEADER,
            self._on_sample,
            qos.stream_subscription(True),
            defer=self._gate,
        )

    def _on_sample(self, msg: VirtualLeaderState) -> None:
        if self.heard is not None:
            return
        self.heard = msg
        self._gate.hold_again()  # from now on: held raw, not decoded, not verified
        # the releases back to back, nothing between them that may block or give up the GIL
        # for long (the signed publications, the log lines: after)
        rest = [listener(msg) for listener in self.listeners]
        for then in rest:
            if then is not None:
                then()
