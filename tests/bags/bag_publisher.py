"""Test publisher of the bag tests (run as a script): known messages on formation-like topics.

    python bag_publisher.py --manifest FILE [--count N] [--rate HZ] [--wait-subscribers]

Publishes, with the stack's own QoS profiles:

* latched (reliable, transient-local, depth 1): /formation/nominal, /formation/obstacles,
  /formation/markers (visualization_msgs/MarkerArray) -- once, before anything subscribes;
* stream (reliable, transient-local, depth 100): /uav1/state, /uav1/cmd_accel
  (geometry_msgs/Vector3Stamped), /formation/virtual_leader -- N messages each at HZ;
* /clock (rosgraph_msgs/Clock, reliable volatile) and /formation/metrics (best effort,
  volatile) -- N messages each at HZ;
* /chatter (std_msgs/String), which the recorder must leave out by default.

With --wait-subscribers the streams start only once every recorded topic has a subscriber
(``--subscribers N``: N of them, e.g. two recorders).
Prints ``STREAMING <unix time>`` when the streams start. Every message sent is one JSON line of
the manifest: topic, type, index, sha256 of its content (``bag_dump.content_sha``) and the send
time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import rclpy
from bag_dump import content_sha
from geometry_msgs.msg import Vector3Stamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from formation_msgs.msg import (
    AgentState,
    FormationMetrics,
    NominalFormation,
    Obstacle,
    ObstacleArray,
    VirtualLeaderState,
)
from formation_ros import names, qos

BEST_EFFORT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)


def stamp(msg, t: float) -> None:
    msg.header.stamp.sec = int(t)
    msg.header.stamp.nanosec = round((t - int(t)) * 1e9) % 1_000_000_000
    msg.header.frame_id = "map"


def nominal() -> NominalFormation:
    m = NominalFormation()
    stamp(m, 0.0)
    m.scenario, m.method, m.dimension = "bagtest", "proposed", 2
    m.agent_ids = [1, 2, 3]
    m.nominal = [1.0, 0.0, 0.0, 1.0, -1.0, -1.0]
    m.edges = [1, 2, 2, 3, 1, 3]
    m.leaders = [1, 2, 3]
    m.stress = [0.5] * 9
    m.agent_radius, m.tracking_tolerance, m.dt = 1.0, 10.0, 0.1
    return m


def obstacles() -> ObstacleArray:
    m = ObstacleArray()
    stamp(m, 0.0)
    o = Obstacle()
    o.id, o.shape, o.geometry, o.active = "wall", Obstacle.SHAPE_RECTANGLE, [0.0, 1.0, 2.0, 3.0], True
    o.appear_at, o.vanish_at = -float("inf"), float("inf")
    m.obstacles = [o]
    return m


def markers() -> MarkerArray:
    m = MarkerArray()
    mk = Marker()
    stamp(mk, 0.0)
    mk.ns, mk.id, mk.type, mk.action = "obstacles", 7, Marker.CUBE, Marker.ADD
    mk.scale.x, mk.scale.y, mk.scale.z = 2.0, 3.0, 1.0
    mk.color.r, mk.color.a = 0.5, 1.0
    m.markers = [mk]
    return m


def state(i: int) -> AgentState:
    m = AgentState()
    stamp(m, 0.1 * i)
    m.agent_id, m.role, m.status, m.step = 1, AgentState.ROLE_LEADER, AgentState.STATUS_OK, i
    m.position.x, m.position.y = 0.5 * i, -0.25 * i
    m.velocity.x = 5.0
    m.apf_force = 0.01 * i
    return m


def accel(i: int) -> Vector3Stamped:
    m = Vector3Stamped()
    stamp(m, 0.1 * i)
    m.vector.x, m.vector.y = 0.1 * i, -1.0
    return m


def leader(i: int) -> VirtualLeaderState:
    m = VirtualLeaderState()
    stamp(m, 0.1 * i)
    m.step = i
    m.position.x = 0.5 * i
    m.speed_scale, m.maneuver_time = 1.0, 0.1 * i
    m.agents = [1, 2, 3]
    return m


def clock(i: int) -> Clock:
    m = Clock()
    m.clock.sec, m.clock.nanosec = i // 10, (i % 10) * 100_000_000
    return m


def metrics(i: int) -> FormationMetrics:
    m = FormationMetrics()
    stamp(m, 0.1 * i)
    m.step, m.tracking_error_rms, m.agents_alive = i, 0.001 * i, 3
    return m


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--manifest", required=True)
    ap.add_argument("--count", type=int, default=40)
    ap.add_argument("--rate", type=float, default=40.0)
    ap.add_argument("--wait-subscribers", action="store_true")
    ap.add_argument("--subscribers", type=int, default=1, help="with --wait-subscribers: how many per topic")
    ap.add_argument("--linger", type=float, default=1.0)
    args = ap.parse_args()

    rclpy.init()
    node = rclpy.create_node("bag_test_publisher")
    spec = {
        names.NOMINAL: (NominalFormation, qos.LATCHED),
        names.OBSTACLES: (ObstacleArray, qos.LATCHED),
        names.MARKERS: (MarkerArray, qos.LATCHED),
        "/uav1/state": (AgentState, qos.STREAM),
        "/uav1/cmd_accel": (Vector3Stamped, qos.STREAM),
        names.VIRTUAL_LEADER: (VirtualLeaderState, qos.STREAM),
        names.CLOCK: (Clock, qos.CLOCK),
        names.METRICS: (FormationMetrics, BEST_EFFORT),
        "/chatter": (String, 10),
    }
    pubs = {topic: node.create_publisher(cls, topic, profile) for topic, (cls, profile) in spec.items()}
    types = {topic: f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}" for topic, (cls, _) in spec.items()}
    out = open(args.manifest, "w")  # noqa: SIM115

    def send(topic: str, msg, i: int) -> None:
        pubs[topic].publish(msg)
        line = {"topic": topic, "type": types[topic], "i": i, "sha": content_sha(msg), "t": time.time()}
        out.write(json.dumps(line) + "\n")
        out.flush()

    send(names.NOMINAL, nominal(), 0)
    send(names.OBSTACLES, obstacles(), 0)
    send(names.MARKERS, markers(), 0)
    if args.wait_subscribers:
        deadline = time.monotonic() + 30.0
        waiting = [t for t in pubs if t != "/chatter"]
        while any(pubs[t].get_subscription_count() < args.subscribers for t in waiting):
            if time.monotonic() > deadline:
                missing = [t for t in waiting if pubs[t].get_subscription_count() < args.subscribers]
                print(f"no subscriber on {missing}", file=sys.stderr)
                return 3
            rclpy.spin_once(node, timeout_sec=0.05)
    print(f"STREAMING {time.time():.6f}", flush=True)
    period = 1.0 / args.rate
    start = time.monotonic()
    for i in range(args.count):
        if not rclpy.ok():  # SIGINT / SIGTERM: the test has seen enough
            return 0
        try:
            send("/uav1/state", state(i), i)
            send("/uav1/cmd_accel", accel(i), i)
            send(names.VIRTUAL_LEADER, leader(i), i)
            send(names.CLOCK, clock(i), i)
            send(names.METRICS, metrics(i), i)
            send("/chatter", String(data=f"hello {i}"), i)
        except Exception:
            if rclpy.ok():
                raise
            return 0
        delay = start + (i + 1) * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    end = time.monotonic() + args.linger
    while time.monotonic() < end:  # let reliable deliveries finish
        rclpy.spin_once(node, timeout_sec=0.05)
    out.close()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
