"""Ground-side observer of a flight across namespaces: one JSON line per message, flushed at once.

    python netns_observer.py --out FILE [--states 6 7]

Runs next to the launcher in the ground namespace. It logs every ``/formation/virtual_leader``
sample (its scenario time and the agents it counted: the virtual leader lists only the agents
heard within ``neighbour_timeout``, so an agent that is aged out disappears from the list) and,
for the agents named by ``--states``, every state (its status: a cut-off agent reports
DEGRADED). Each line carries the observer's monotonic arrival time, so a test can relate faults
it injected on the wall clock to scenario time, and follow the flight while it runs.

It subscribes to the virtual leader only once the flight has started (the planner's first
transform sample; the virtual leader's 100-sample history brings the first steps): before the
start the virtual leader counts the subscriptions of its samples (``wait_for_subscribers``), and
one it does not expect could let it start before some agent's is matched.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from formation_msgs.msg import AffineTransform, AgentState, VirtualLeaderState
from formation_ros import names, qos


def _t(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


class Observer(Node):
    def __init__(self, out, states: list[int]) -> None:
        super().__init__("netns_observer")
        self.out = out
        self.vl_sub = None
        self.start_sub = self.create_subscription(AffineTransform, names.AFFINE, self.on_start, qos.STREAM)
        for j in states:
            self.create_subscription(AgentState, names.agent_state(j), self.on_state, qos.STREAM)

    def _write(self, entry: dict) -> None:
        self.out.write(json.dumps({"wall": time.monotonic(), **entry}) + "\n")
        self.out.flush()

    def on_start(self, msg: AffineTransform) -> None:
        if self.vl_sub is None:
            self.vl_sub = self.create_subscription(VirtualLeaderState, names.VIRTUAL_LEADER, self.on_vl, qos.STREAM)

    def on_vl(self, msg: VirtualLeaderState) -> None:
        self._write({"topic": "vl", "step": msg.step, "t": _t(msg.header.stamp), "agents": list(msg.agents)})

    def on_state(self, msg: AgentState) -> None:
        self._write({"topic": "state", "id": msg.agent_id, "t": _t(msg.header.stamp), "status": msg.status})


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True)
    p.add_argument("--states", type=int, nargs="*", default=[])
    args = p.parse_args()
    rclpy.init()
    with open(args.out, "w") as out:
        node = Observer(out, args.states)
        try:
            rclpy.spin(node)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
