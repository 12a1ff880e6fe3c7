"""obstacle_server as a real process: latched obstacles, QoS, services, markers, clean SIGINT exit.

One server process is shared by the tests of this module (they run in file order; the last one
stops it with SIGINT). The test process talks to it through its own rclpy context on a ROS
domain of its own, loopback-only discovery and UDP transport, so parallel runs never meet.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from formation_ros.testing import ProcessProbe, probe_processes, start_logged  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from formation_msgs.msg import AgentState, Obstacle, ObstacleArray  # noqa: E402
from formation_msgs.srv import AddObstacle, ListObstacles, RemoveObstacle  # noqa: E402
from formation_ros import names, qos  # noqa: E402

pytestmark = pytest.mark.ros

# The session's own domain, leased for it by the repository's conftest.py (no other run flies in it).
DOMAIN_ID = int(os.environ["ROS_DOMAIN_ID"])
WAIT = 10.0  # s, longest wait for any one event (discovery included)
# The server's LATCHED QoS with a deeper history: no sample is overwritten before we read it.
LATCHED_DEEP = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=50,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

SCENARIO = """\
name: obstacle_server_test
dt: 0.1
duration: 10
formation:
  nominal: [[20, 0], [10, 10], [10, -10], [0, 10], [0, -10], [-10, 10], [-10, -10]]
  edges: [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]
  leaders: [1, 2, 3]
initial:
  positions: [[-60, -50], [-54, -50], [-48, -50], [-42, -50], [-36, -50], [-30, -50], [-24, -50]]
maneuver: [{t: 0}, {t: 10, b: [50, 0]}]
obstacles:
  - {rect: [-10, -5, 60, 6], id: wall}
  - {circle: {center: [120, 110], radius: 20}, id: later, appear_at: 1000}
  - {polygon: [[200, 0], [220, 0], [210, 15]], id: soon, appear_at: 2.5, vanish_at: 1000}
"""
STATIC_IDS = ["wall", "later", "soon"]


def ros_env() -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(DOMAIN_ID), FASTDDS_BUILTIN_TRANSPORTS="UDPv4", PYTHONUNBUFFERED="1")
    # The repository's conftest.py already chose loopback discovery without shared memory.
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    return env


def start_server(scenario: Path, log: Path, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "obstacle_server.node", "--ros-args", "-p", f"scenario:={scenario}"]
    for param in extra:
        cmd += ["-p", param]
    return start_logged(cmd, ros_env(), log)


@dataclass
class Harness(ProcessProbe):
    obstacles: list[ObstacleArray] = field(default_factory=list)
    markers: list[MarkerArray] = field(default_factory=list)

    @property
    def proc(self) -> subprocess.Popen:
        """The server process (one; a test may replace it with :meth:`restart`)."""
        return self.procs[0][0]

    @property
    def log(self) -> Path:
        return self.procs[0][1]

    def restart(self, proc: subprocess.Popen, log: Path) -> None:
        self.procs[0] = (proc, log)

    def spin_until(self, done: Callable[[], bool], timeout: float = WAIT, every: Callable[[], None] | None = None):
        return super().spin_until(done, timeout, every)

    def call(self, srv_type, name: str, request):
        return super().call(srv_type, name, request, WAIT)

    def ids(self, msg: ObstacleArray) -> list[str]:
        return [o.id for o in msg.obstacles]

    def wait_obstacles(self, predicate: Callable[[ObstacleArray], bool]) -> ObstacleArray:
        assert self.spin_until(lambda: bool(self.obstacles) and predicate(self.obstacles[-1])), (
            f"no matching ObstacleArray; last ids: {self.ids(self.obstacles[-1]) if self.obstacles else None}"
        )
        return self.obstacles[-1]

    def listed(self) -> list[Obstacle]:
        return list(self.call(ListObstacles, names.LIST_OBSTACLES, ListObstacles.Request()).obstacles)


@pytest.fixture(scope="module")
def harness(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Harness]:
    tmp = tmp_path_factory.mktemp("obstacle_server")
    scenario = tmp / "scenario.yaml"
    scenario.write_text(SCENARIO)
    log = tmp / "server.log"
    with pytest.MonkeyPatch.context() as mp:
        for key, value in ros_env().items():
            if key.startswith(("ROS_", "FASTDDS_", "RMW_")):
                mp.setenv(key, value)
        proc = start_server(scenario, log, "publish_period:=0.1", "marker_rate:=10.0")
        with probe_processes([(proc, log)], DOMAIN_ID, "obstacle_server_test") as probe:
            yield Harness(probe.procs, probe.node, probe.executor)


def circle(ident: str, cx: float, cy: float, r: float) -> AddObstacle.Request:
    req = AddObstacle.Request()
    req.obstacle.id = ident
    req.obstacle.shape = Obstacle.SHAPE_CIRCLE
    req.obstacle.geometry = [cx, cy, r]
    req.obstacle.appear_at = -math.inf
    req.obstacle.vanish_at = math.inf
    return req


# ----------------------------------------------------------------------------- tests


def test_latched_obstacles_reach_a_late_subscriber(harness: Harness) -> None:
    # The services are up once the node is constructed, i.e. after its first publication.
    client = harness.node.create_client(ListObstacles, names.LIST_OBSTACLES)
    assert harness.spin_until(client.service_is_ready), harness.log.read_text()
    harness.node.destroy_client(client)
    time.sleep(0.5)
    harness.node.create_subscription(ObstacleArray, names.OBSTACLES, harness.obstacles.append, LATCHED_DEEP)
    msg = harness.wait_obstacles(lambda m: True)
    assert harness.ids(msg) == STATIC_IDS
    assert msg.header.frame_id == "map"
    wall, later, _ = msg.obstacles
    assert wall.shape == Obstacle.SHAPE_RECTANGLE and list(wall.geometry) == [-10.0, -5.0, 60.0, 6.0]
    assert wall.active and wall.appear_at == -math.inf and wall.vanish_at == math.inf
    assert later.shape == Obstacle.SHAPE_CIRCLE and not later.active and later.appear_at == 1000.0


def test_publisher_qos_is_reliable_and_transient_local(harness: Harness) -> None:
    for topic in (names.OBSTACLES, names.MARKERS):
        assert harness.spin_until(lambda t=topic: bool(harness.node.get_publishers_info_by_topic(t)))
        infos = harness.node.get_publishers_info_by_topic(topic)
        assert [i.node_name for i in infos] == [names.OBSTACLE_SERVER_NODE], topic
        profile = infos[0].qos_profile
        assert profile.reliability == ReliabilityPolicy.RELIABLE, topic
        assert profile.durability == DurabilityPolicy.TRANSIENT_LOCAL, topic


def test_scripted_window_opening_is_republished(harness: Harness) -> None:
    """'soon' appears at run time 2.5 s (seconds since the server started, no sim time here)."""
    msg = harness.wait_obstacles(
        lambda m: "soon" in harness.ids(m) and m.obstacles[harness.ids(m).index("soon")].active
    )
    assert msg.header.stamp.sec >= 2


def test_add_valid_obstacle_is_published_and_listed(harness: Harness) -> None:
    res = harness.call(AddObstacle, names.ADD_OBSTACLE, circle("", 50.0, 60.0, 5.0))
    assert res.success, res.message
    assert res.id == "sudden1" and "added" in res.message
    msg = harness.wait_obstacles(lambda m: "sudden1" in harness.ids(m))
    added = msg.obstacles[harness.ids(msg).index("sudden1")]
    assert list(added.geometry) == [50.0, 60.0, 5.0] and added.active
    assert [o.id for o in harness.listed()] == [*STATIC_IDS, "sudden1"]

    # Same id again: replaced in place, not duplicated.
    req = AddObstacle.Request()
    req.obstacle.id = "sudden1"
    req.obstacle.shape = Obstacle.SHAPE_RECTANGLE
    req.obstacle.geometry = [40.0, 50.0, 10.0, 4.0]
    req.obstacle.appear_at, req.obstacle.vanish_at = -math.inf, math.inf
    res = harness.call(AddObstacle, names.ADD_OBSTACLE, req)
    assert res.success and res.id == "sudden1" and "replaced" in res.message
    msg = harness.wait_obstacles(lambda m: m.obstacles[-1].shape == Obstacle.SHAPE_RECTANGLE)
    assert harness.ids(msg) == [*STATIC_IDS, "sudden1"]


@pytest.mark.parametrize(
    ("shape", "geometry", "window", "field", "word"),
    [
        (Obstacle.SHAPE_CIRCLE, [1.0, math.nan, 3.0], (-math.inf, math.inf), "obstacle.geometry", "finite"),
        (Obstacle.SHAPE_CIRCLE, [1.0, 2.0, -3.0], (-math.inf, math.inf), "obstacle.geometry", "radius"),
        (Obstacle.SHAPE_CIRCLE, [1.0, 2.0], (-math.inf, math.inf), "obstacle.geometry", "circle"),
        (Obstacle.SHAPE_RECTANGLE, [0.0, 0.0, 0.0, 1.0], (-math.inf, math.inf), "obstacle.geometry", "width"),
        (Obstacle.SHAPE_POLYGON, [0.0, 0.0, 1.0, 1.0, 2.0, 2.0], (-math.inf, math.inf), "obstacle.geometry", "area"),
        (9, [1.0, 2.0, 3.0], (-math.inf, math.inf), "obstacle.shape", "unknown"),
        (Obstacle.SHAPE_CIRCLE, [1.0, 2.0, 3.0], (0.0, 0.0), "obstacle.vanish_at", "window"),
        (Obstacle.SHAPE_CIRCLE, [1.0, 2.0, 3.0], (math.nan, math.inf), "obstacle.appear_at", "finite"),
    ],
)
def test_add_invalid_obstacle_is_refused(harness: Harness, shape, geometry, window, field, word) -> None:
    req = AddObstacle.Request()
    req.obstacle.id = "bad"
    req.obstacle.shape = shape
    req.obstacle.geometry = geometry
    req.obstacle.appear_at, req.obstacle.vanish_at = window
    res = harness.call(AddObstacle, names.ADD_OBSTACLE, req)
    assert not res.success
    assert res.message.startswith(field + ":"), res.message
    assert word in res.message, res.message
    assert harness.proc.poll() is None
    assert "bad" not in [o.id for o in harness.listed()]


def test_remove(harness: Harness) -> None:
    res = harness.call(RemoveObstacle, names.REMOVE_OBSTACLE, RemoveObstacle.Request(id="nope"))
    assert not res.success
    assert "nope" in res.message and "wall" in res.message and "sudden1" in res.message
    assert harness.call(AddObstacle, names.ADD_OBSTACLE, circle("temp", -100.0, 0.0, 2.0)).success
    harness.wait_obstacles(lambda m: "temp" in harness.ids(m))
    res = harness.call(RemoveObstacle, names.REMOVE_OBSTACLE, RemoveObstacle.Request(id="temp"))
    assert res.success, res.message
    msg = harness.wait_obstacles(lambda m: "temp" not in harness.ids(m))
    assert harness.ids(msg) == [*STATIC_IDS, "sudden1"]
    assert "temp" not in [o.id for o in harness.listed()]


def test_markers_show_obstacles_and_agents(harness: Harness) -> None:
    harness.node.create_subscription(MarkerArray, names.MARKERS, harness.markers.append, LATCHED_DEEP)
    known = harness.listed()
    pub = harness.node.create_publisher(AgentState, names.agent_state(2), qos.STREAM)
    state = AgentState(agent_id=2, role=AgentState.ROLE_LEADER, status=AgentState.STATUS_OK, step=3)
    state.header.frame_id = "map"
    state.position.x, state.position.y = -54.0, -50.0

    def by_ns(msg: MarkerArray, ns: str) -> list[Marker]:
        return [m for m in msg.markers if m.ns == ns and m.action == Marker.ADD]

    def has_agent() -> bool:
        return bool(harness.markers) and len(by_ns(harness.markers[-1], "agents")) == 1

    assert harness.spin_until(has_agent, every=lambda: pub.publish(state)), "no agent sphere in the markers"
    msg = harness.markers[-1]
    shapes = by_ns(msg, "obstacles")
    assert len(shapes) == len(known) == 4
    assert sorted(m.text for m in by_ns(msg, "obstacle_labels")) == sorted(o.id for o in known)
    assert [m.type for m in shapes] == [Marker.CUBE, Marker.CYLINDER, Marker.LINE_STRIP, Marker.CUBE]
    assert all(m.header.frame_id == "map" for m in msg.markers)
    later = shapes[1]
    assert later.color.a < shapes[0].color.a  # inactive: translucent
    (sphere,) = by_ns(msg, "agents")
    assert sphere.type == Marker.SPHERE and (sphere.pose.position.x, sphere.pose.position.y) == (-54.0, -50.0)
    assert sphere.color.r > 0.5 and sphere.color.b < 0.5  # leader: red
    assert [m.text for m in by_ns(msg, "agent_labels")] == ["uav2"]
    # A DELETEALL opened the array when the agent first appeared (the marker set changed).
    assert any(m.markers and m.markers[0].action == Marker.DELETEALL and has_agent_in(m) for m in harness.markers)

    state.status = AgentState.STATUS_CRASHED
    crashed = harness.spin_until(
        lambda: has_agent() and by_ns(harness.markers[-1], "agents")[0].color.b == 0.0,
        every=lambda: pub.publish(state),
    )
    assert crashed and by_ns(harness.markers[-1], "agents")[0].color.r == 0.0  # crashed: black


def has_agent_in(msg: MarkerArray) -> bool:
    return any(m.ns == "agents" for m in msg.markers)


def test_sigint_exits_cleanly(harness: Harness) -> None:
    """Last test of the module: stops the shared server."""
    assert harness.proc.poll() is None
    harness.proc.send_signal(signal.SIGINT)
    rc = harness.proc.wait(timeout=5)
    log = harness.log.read_text()
    assert rc == 0, log
    assert "Traceback" not in log, log
    assert log.count("added obstacle") == 2 and log.count("replaced obstacle") == 1, log
    assert log.count("removed obstacle") == 1, log


def test_sim_time_follows_clock(harness: Harness, tmp_path: Path) -> None:
    """use_sim_time: windows are evaluated at /clock time (0 until the first /clock)."""
    if harness.proc.poll() is None:  # the shared server would answer on the same topics
        harness.proc.send_signal(signal.SIGINT)
        harness.proc.wait(timeout=5)
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(SCENARIO)
    log = tmp_path / "sim_server.log"
    harness.restart(start_server(scenario, log, "use_sim_time:=true", "publish_period:=0.1"), log)
    got: list[ObstacleArray] = []
    sub = harness.node.create_subscription(ObstacleArray, names.OBSTACLES, got.append, LATCHED_DEEP)
    pub = harness.node.create_publisher(Clock, names.CLOCK, qos.CLOCK)
    try:
        assert harness.spin_until(lambda: bool(got)), harness.log.read_text()
        first = got[-1]
        assert [o.id for o in first.obstacles] == STATIC_IDS
        assert not first.obstacles[2].active and (first.header.stamp.sec, first.header.stamp.nanosec) == (0, 0)
        tick = Clock()
        tick.clock.sec = 5

        def soon_active() -> bool:
            return bool(got) and got[-1].obstacles[2].active

        assert harness.spin_until(soon_active, every=lambda: pub.publish(tick)), harness.log.read_text()
        assert got[-1].header.stamp.sec == 5
        assert not got[-1].obstacles[1].active  # 'later' appears at 1000 s
    finally:
        harness.node.destroy_subscription(sub)
        harness.node.destroy_publisher(pub)
    harness.proc.send_signal(signal.SIGINT)
    assert harness.proc.wait(timeout=5) == 0, harness.log.read_text()


def test_bad_configuration_exits_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(SCENARIO.replace("radius: 20", "radius: -20"))
    for args in ([], ["-p", f"scenario:={bad}"], ["-p", f"scenario:={bad}", "-p", "marker_rate:=5"]):
        out = subprocess.run(
            [sys.executable, "-m", "obstacle_server.node", "--ros-args", *args],
            env=ros_env(),
            capture_output=True,
            text=True,
            timeout=30,
        )
        assert out.returncode == 2, out.stderr
        errors = [line for line in out.stderr.splitlines() if line.startswith("obstacle_server: error:")]
        assert len(errors) == 1 and "Traceback" not in out.stderr, out.stderr
