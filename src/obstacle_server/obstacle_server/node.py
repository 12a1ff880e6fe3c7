"""``obstacle_server``: the obstacles of the scene, latched, editable while the swarm flies.

The server owns the obstacle set of a run: the scenario's ``obstacles`` (static ones and
scripted "sudden" ones with ``appear_at`` / ``vanish_at``) plus any added at run time through
its services. It publishes:

* ``/formation/obstacles`` — :class:`formation_msgs.msg.ObstacleArray`, ``qos.LATCHED``: every
  obstacle it knows, active or scheduled, in insertion order (scenario order, then added ones;
  a replaced obstacle keeps its place). ``active`` is evaluated at the server's current run
  time and ``header.stamp`` is that run time. The array is re-published whenever the set
  changes and whenever an activity window opens or closes (checked every ``publish_period``
  s). Agents evaluate the windows themselves from ``appear_at`` / ``vanish_at``, so ``active``
  is informational.
* ``/formation/markers`` — ``visualization_msgs/MarkerArray``, ``qos.LATCHED``, frame ``map``,
  stamp 0 (= "latest transform"): per obstacle one grey shape (circle -> CYLINDER, rectangle
  -> CUBE, both prisms of height ``marker_height`` centred on z = 0; polygon -> closed
  LINE_STRIP outline at z = 0), translucent while inactive, and one TEXT_VIEW_FACING label with
  its id; per agent heard on ``/uav<j>/state`` one SPHERE of diameter ``2 * agent_radius``
  (leaders red, followers blue, crashed black) and a ``uav<j>`` label. A DELETEALL marker comes
  first whenever the set of markers changes (obstacle added / removed, new agent heard), so
  RViz / Foxglove never keep a stale shape. Published at once when the obstacle set changes
  and at most ``marker_rate`` Hz (wall clock) when agents move or a window opens / closes.
  With ``marker_rate`` > 0 the agents' states are subscribed only once the markers have a
  subscriber (checked at each marker tick): a flight nobody watches costs no state traffic here.

Run time, the clock the windows are evaluated against (scenario times are seconds from the
start of the run):

* ``use_sim_time: true`` (lockstep runs) — the ROS time, i.e. ``/clock`` (``k * dt``; 0 until
  the first ``/clock`` message arrives);
* otherwise — seconds elapsed since this node started (monotonic clock).

Services: ``/formation/add_obstacle`` adds an obstacle or replaces the one with the same id
(an empty id gets a generated unique one, ``sudden1``, ``sudden2``, ...); the request is
validated (geometry, shape, activity window) and a bad one is refused with ``success: false``
and a message naming the field — never an exception. The request's ``active`` flag is ignored
(activity follows ``appear_at`` / ``vanish_at``: -inf / +inf for now / never).
``/formation/remove_obstacle`` removes any obstacle by id, scenario ones included (an unknown
id is refused, listing the known ids). ``/formation/list_obstacles`` returns the current set.
In a signed run add and remove serve only calls signed by the roster's operator (any other is
refused with ``message`` "refused (<reason>): ..." and alarmed: ``formation_ros.signed_services``);
list only reads and is unsigned.
At most ``max_obstacles`` obstacles are kept: each agent checks every obstacle every step.
"""

from __future__ import annotations

import math
import sys
import time

from builtin_interfaces.msg import Time
from formation_core.errors import FormationError
from formation_core.obstacles import Circle, Rectangle
from formation_core.obstacles import Obstacle as CoreObstacle
from formation_core.scenario import load_scenario
from formation_ros.agent_states import subscribe_agent_states
from formation_ros.convert import (
    AgentSample,
    BadMessage,
    agent_state_from_msg,
    obstacle_from_msg,
    obstacle_to_msg,
    obstacles_to_msg,
)
from formation_ros.params import declare_all, reject_changes
from formation_ros.run import spin_node
from geometry_msgs.msg import Point
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from formation_msgs.msg import AgentState, Obstacle, ObstacleArray
from formation_msgs.srv import AddObstacle, ListObstacles, RemoveObstacle
from formation_ros import auth, names, qos, signed_services
from obstacle_server.parameters import ObstacleServerParameters

FRAME_ID = "map"
#: Prefix of generated ids (the paper's "sudden obstacles").
GENERATED_PREFIX = "sudden"
#: Marker namespaces (one integer id per marker inside each).
NS_OBSTACLES = "obstacles"
NS_OBSTACLE_LABELS = "obstacle_labels"
NS_AGENTS = "agents"
NS_AGENT_LABELS = "agent_labels"

GREY_ACTIVE = ColorRGBA(r=0.5, g=0.5, b=0.5, a=0.8)
GREY_INACTIVE = ColorRGBA(r=0.5, g=0.5, b=0.5, a=0.2)
LEADER_RED = ColorRGBA(r=0.9, g=0.1, b=0.1, a=1.0)
FOLLOWER_BLUE = ColorRGBA(r=0.1, g=0.3, b=0.9, a=1.0)
CRASHED_BLACK = ColorRGBA(r=0.0, g=0.0, b=0.0, a=1.0)
LABEL_WHITE = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
#: Width of polygon outlines and height of text labels [m].
LINE_WIDTH = 0.5
TEXT_HEIGHT = 2.0
#: Bounds on a request, so that one call cannot stall the server (polygon checks are O(n^2)).
MAX_ID_LENGTH = 128
MAX_POLYGON_VERTICES = 1000


def check_window(msg: Obstacle, where: str = "obstacle") -> None:
    """Reject an activity window obstacle_from_msg would report under ``geometry``.

    ``appear_at`` may be -inf (from the start) and ``vanish_at`` +inf (never); anything else
    must be finite, and the window must not be empty.
    """
    appear, vanish = float(msg.appear_at), float(msg.vanish_at)
    if math.isnan(appear) or appear == math.inf:
        raise BadMessage(f"{where}.appear_at", f"must be finite or -inf (from the start), got {appear}")
    if math.isnan(vanish) or vanish == -math.inf:
        raise BadMessage(f"{where}.vanish_at", f"must be finite or +inf (never), got {vanish}")
    if vanish <= appear:
        raise BadMessage(
            f"{where}.vanish_at",
            f"must be > appear_at = {appear}, got {vanish} (empty window; appear_at = -inf and "
            "vanish_at = +inf make an obstacle that is there from now on)",
        )


class ObstacleServer(Node):
    """Keeps the obstacle set, serves add / remove / list, publishes obstacles and markers."""

    def __init__(self) -> None:
        super().__init__(names.OBSTACLE_SERVER_NODE)
        p = self.params = declare_all(self, ObstacleServerParameters)
        scenario_path, self.marker_rate, self.publish_period = p.scenario, p.marker_rate, p.publish_period
        self.marker_height, self.max_obstacles, aggregate = p.marker_height, p.max_obstacles, p.aggregate_states
        reject_changes(self)
        if not scenario_path:
            raise FormationError("parameter scenario: a scenario file is required")
        self.scenario = load_scenario(scenario_path)
        self.num_agents = self.scenario.num_agents
        self.dim = self.scenario.dim
        self.agent_radius = float(self.scenario.agent_radius)

        # id -> obstacle, in insertion order (dicts keep it; a replacement keeps its slot).
        self.obstacles: dict[str, CoreObstacle] = {o.id: o for o in self.scenario.obstacles}
        self._next_generated = 1
        self.agents: dict[int, AgentSample] = {}  # 1-based id -> latest state
        self.dropped_states = 0

        self._t0 = time.monotonic()  # run time without sim time: immune to system clock steps
        self._last_flags: list[bool] | None = None
        self._markers_dirty = True
        self._marker_keys: tuple | None = None  # obstacle ids and agent ids of the last MarkerArray

        self.pub_obstacles = auth.publisher(self, ObstacleArray, names.OBSTACLES, qos.LATCHED)
        self.pub_markers = self.create_publisher(MarkerArray, names.MARKERS, qos.LATCHED)
        # signed calls only (the operator's), unless insecure: formation_ros.signed_services
        self.srv_add = signed_services.service(self, AddObstacle, names.ADD_OBSTACLE, self.on_add)
        self.srv_remove = signed_services.service(self, RemoveObstacle, names.REMOVE_OBSTACLE, self.on_remove)
        self.create_service(ListObstacles, names.LIST_OBSTACLES, self.on_list)
        # The agents' states only draw their spheres in the markers: with a marker rate, they are
        # subscribed once someone subscribes the markers (a viewer, a recorder; checked at each
        # marker tick), not in every flight: 7 signed states per tick verified and decoded for
        # nobody cost this process most of its CPU in a real-time flight (docs/mavlink.md).
        self._aggregate_states = aggregate
        self._states_subscribed = False
        if self.marker_rate <= 0.0:
            self._subscribe_states()
        # Windows follow run time (the node clock: /clock under use_sim_time); markers are for
        # people watching, so they follow the wall clock even when the simulation pauses.
        self.create_timer(self.publish_period, self.check_windows)
        if self.marker_rate > 0.0:
            self.create_timer(1.0 / self.marker_rate, self.marker_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

        self.publish_obstacles()
        self.publish_markers()
        scheduled = sum(1 for o in self.obstacles.values() if o.appear_at is not None or o.vanish_at is not None)
        self.get_logger().info(
            f"obstacle server: {len(self.obstacles)} obstacles from {scenario_path} ({scheduled} scheduled), "
            f"{self.num_agents} agents, run time = {'/clock' if self._sim_time() else 'seconds since start'}"
        )

    # ------------------------------------------------------------------ time
    def _sim_time(self) -> bool:
        return bool(self.get_clock().ros_time_is_active)

    def run_time(self) -> float:
        """Seconds from the start of the run: /clock under use_sim_time, else since this node started."""
        if self._sim_time():
            return self.get_clock().now().nanoseconds * 1e-9
        return time.monotonic() - self._t0

    # ------------------------------------------------------------------ publishing
    def publish_obstacles(self) -> None:
        t = self.run_time()
        values = list(self.obstacles.values())
        self._last_flags = [bool(o.active(t)) for o in values]
        self.pub_obstacles.publish(obstacles_to_msg(ObstacleArray(), values, t))

    def check_windows(self) -> None:
        """Re-publish when an activity window opened or closed since the last publication."""
        t = self.run_time()
        values = list(self.obstacles.values())
        flags = [bool(o.active(t)) for o in values]
        if flags == self._last_flags:
            return
        if self._last_flags is not None and len(self._last_flags) == len(flags):
            for obstacle, was, now in zip(values, self._last_flags, flags, strict=True):
                if was != now:
                    what = "appeared" if now else "vanished"
                    self.get_logger().info(f"obstacle {obstacle.id} {what} (run time {t:.2f} s)")
        self.publish_obstacles()
        self._markers_dirty = True

    def _subscribe_states(self) -> None:
        subscribe_agent_states(self, self.num_agents, self.on_state, qos.STREAM_FRESHEST, self._aggregate_states)
        self._states_subscribed = True

    def marker_tick(self) -> None:
        """Re-publish the markers if anything changed; subscribe the agents' states once the
        markers have a subscriber."""
        if not self._states_subscribed and self.pub_markers.get_subscription_count() > 0:
            self._subscribe_states()
        if self._markers_dirty:
            self.publish_markers()

    def publish_markers(self) -> None:
        self.pub_markers.publish(self.build_markers(self.run_time()))
        self._markers_dirty = False

    def _marker(self, ns: str, ident: int, kind: int, color: ColorRGBA) -> Marker:
        m = Marker()
        m.header.frame_id = FRAME_ID
        m.header.stamp = Time()  # 0: latest transform; the scene is static in "map"
        m.ns = ns
        m.id = ident
        m.type = kind
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        m.color = color
        return m

    def _label(self, ns: str, ident: int, text: str, x: float, y: float, z: float) -> Marker:
        m = self._marker(ns, ident, Marker.TEXT_VIEW_FACING, LABEL_WHITE)
        m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z
        m.scale.z = TEXT_HEIGHT
        m.text = text
        return m

    def _obstacle_marker(self, k: int, obstacle: CoreObstacle, active: bool) -> Marker:
        color = GREY_ACTIVE if active else GREY_INACTIVE
        h = self.marker_height
        if isinstance(obstacle, Circle):
            m = self._marker(NS_OBSTACLES, k, Marker.CYLINDER, color)
            m.pose.position.x, m.pose.position.y = obstacle.center
            m.scale.x = m.scale.y = 2.0 * obstacle.radius
            m.scale.z = h
        elif isinstance(obstacle, Rectangle):
            m = self._marker(NS_OBSTACLES, k, Marker.CUBE, color)
            m.pose.position.x = obstacle.x + obstacle.width / 2.0
            m.pose.position.y = obstacle.y + obstacle.height / 2.0
            m.scale.x, m.scale.y, m.scale.z = obstacle.width, obstacle.height, h
        else:
            m = self._marker(NS_OBSTACLES, k, Marker.LINE_STRIP, color)
            vertices = obstacle.as_polygon()
            m.points = [Point(x=float(x), y=float(y), z=0.0) for x, y in [*vertices, vertices[0]]]
            m.scale.x = LINE_WIDTH
        return m

    def build_markers(self, t: float) -> MarkerArray:
        """The whole scene (a latched topic keeps one message: it must hold everything)."""
        out = MarkerArray()
        keys = (tuple((o.id, type(o).__name__) for o in self.obstacles.values()), tuple(sorted(self.agents)))
        if keys != self._marker_keys:
            clear = Marker()
            clear.header.frame_id = FRAME_ID
            clear.action = Marker.DELETEALL
            out.markers.append(clear)
            self._marker_keys = keys
        for k, obstacle in enumerate(self.obstacles.values()):
            out.markers.append(self._obstacle_marker(k, obstacle, obstacle.active(t)))
            xy = obstacle.as_polygon(16).mean(axis=0)
            z = self.marker_height / 2.0 + TEXT_HEIGHT
            out.markers.append(self._label(NS_OBSTACLE_LABELS, k, obstacle.id, float(xy[0]), float(xy[1]), z))
        diameter = 2.0 * self.agent_radius
        for agent_id in sorted(self.agents):
            s = self.agents[agent_id]
            if s.crashed:
                color = CRASHED_BLACK
            elif s.role == AgentState.ROLE_LEADER:
                color = LEADER_RED
            else:
                color = FOLLOWER_BLUE
            m = self._marker(NS_AGENTS, agent_id, Marker.SPHERE, color)
            x, y = float(s.p[0]), float(s.p[1])
            z = float(s.p[2]) if self.dim == 3 else 0.0
            m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z
            m.scale.x = m.scale.y = m.scale.z = diameter
            out.markers.append(m)
            out.markers.append(self._label(NS_AGENT_LABELS, agent_id, f"uav{agent_id}", x, y, z + diameter + 1.0))
        return out

    def _changed(self) -> None:
        self.publish_obstacles()
        self.publish_markers()

    # ------------------------------------------------------------------ inputs
    def on_state(self, msg: AgentState) -> None:
        try:
            sample = agent_state_from_msg(msg, self.dim, self.num_agents)
        except BadMessage as exc:
            self.dropped_states += 1
            self.get_logger().warning(
                f"dropped state message ({self.dropped_states} so far): {exc}", throttle_duration_sec=5.0
            )
            return
        self.agents[sample.agent_id] = sample
        self._markers_dirty = True

    def _generated_id(self) -> str:
        k = self._next_generated
        while f"{GENERATED_PREFIX}{k}" in self.obstacles:
            k += 1
        return f"{GENERATED_PREFIX}{k}"

    def on_add(self, request: AddObstacle.Request, response: AddObstacle.Response) -> AddObstacle.Response:
        msg = request.obstacle
        requested = msg.id
        try:
            generated = not msg.id
            if generated:
                msg.id = self._generated_id()
            if len(msg.id) > MAX_ID_LENGTH or msg.id != msg.id.strip() or not msg.id.isprintable():
                raise BadMessage(
                    "obstacle.id", f"must be printable, without surrounding blanks, <= {MAX_ID_LENGTH} characters"
                )
            if len(msg.geometry) > 2 * MAX_POLYGON_VERTICES:
                raise BadMessage(
                    "obstacle.geometry", f"at most {MAX_POLYGON_VERTICES} vertices, got {len(msg.geometry)} values"
                )
            check_window(msg)
            obstacle = obstacle_from_msg(msg, "obstacle")
            replacing = obstacle.id in self.obstacles
            if not replacing and len(self.obstacles) >= self.max_obstacles:
                raise BadMessage("obstacle", f"the server already holds max_obstacles = {self.max_obstacles}")
        except (BadMessage, FormationError, ValueError, TypeError, OverflowError) as exc:
            response.success = False
            response.message = str(exc)
            response.id = requested
            self.get_logger().warning(f"add refused ({requested or '<generated id>'}): {exc}")
            return response
        if generated:
            self._next_generated = int(obstacle.id[len(GENERATED_PREFIX) :]) + 1
        self.obstacles[obstacle.id] = obstacle
        verb = "replaced" if replacing else "added"
        response.success = True
        response.message = f"{verb} {obstacle.id}"
        response.id = obstacle.id
        spec = obstacle.to_spec()
        self.get_logger().info(f"{verb} obstacle {obstacle.id}: {spec} ({len(self.obstacles)} obstacles)")
        self._changed()
        return response

    def on_remove(self, request: RemoveObstacle.Request, response: RemoveObstacle.Response) -> RemoveObstacle.Response:
        ident = request.id
        if ident not in self.obstacles:
            known = ", ".join(self.obstacles) or "none"
            response.success = False
            response.message = f"id: unknown obstacle {ident!r}; known ids: {known}"
            self.get_logger().warning(f"remove refused: {response.message}")
            return response
        del self.obstacles[ident]
        response.success = True
        response.message = f"removed {ident}"
        self.get_logger().info(f"removed obstacle {ident} ({len(self.obstacles)} obstacles)")
        self._changed()
        return response

    def on_list(self, request: ListObstacles.Request, response: ListObstacles.Response) -> ListObstacles.Response:
        del request
        t = self.run_time()
        response.obstacles = [obstacle_to_msg(o, t) for o in self.obstacles.values()]
        return response


def main(args: list[str] | None = None) -> int:
    return spin_node(ObstacleServer, "obstacle_server", args)


if __name__ == "__main__":
    sys.exit(main())
