"""The live source of ``formation view``: one rclpy node that re-serves every formation topic.

The node discovers topics every ``discovery_period`` seconds (``get_topic_names_and_types``)
and, once a topic has a publisher, serves every topic ``formation record`` records by default
(formation_msgs types, Vector3Stamped, MarkerArray, Clock): it advertises the topic's Foxglove
channel at once and subscribes to the topic once a client has subscribed to the channel (or
``CLIENT_WAIT`` seconds later), so that the clients connected at that moment are subscribed to
the channel when the publishers' history arrives. The virtual leader's topic is subscribed only
once the plan is known and every agent-state topic is read (or ``2 CLIENT_WAIT`` after its
advertisement): in lockstep that
subscription lets the clock start, and the view then sees the flight step by step. Subscriptions are
``raw=True``: the callback gets the serialized CDR bytes, which go out on the topic's Foxglove
channel untouched (``ViewServer.forward``). The topics the scene decodes (agent states, virtual
leader, affine transform, plan, obstacles) and the latched ones are always read; the others
(commands, ``/formation/metrics``, ``/clock``, ...) only while a client is subscribed to their
channel (as ``foxglove_bridge`` does): subscribed at the next discovery round after the first
client subscribes, dropped at the round after the last one leaves. The QoS of the latched topics, and of every topic in
lockstep (``/clock`` exists), is the recorder's (``bag_reader.adapted_qos``): reliable only if
every publisher is, transient-local only if every publisher is (the plan, the obstacles and the
stream topics' 100-step history reach a view started late), keep-last with the stream topics'
depth (100: the whole history a publisher sends when the view matches). In real time the stream
topics are read best effort, volatile, keep-last 10, as the swarm's own real-time readers do:
the freshest samples, and no publisher ever retransmits for the view. A keep-last reader never
makes a DDS writer wait, and the SDK drops instead of queueing without bound for a slow
WebSocket client, so the swarm never waits on the view in flight (``formation launch --view``
has the lockstep clock wait for the view's subscription before step 0 only). The executor is rclpy's EventsExecutor when
installed (less than half the CPU of the SingleThreadedExecutor per message, measured).

The few types the scene needs are also decoded (:class:`..model.SwarmModel`); each completed
step becomes a scene, transforms and metrics message (``ViewServer.publish_frame``). Log times
are the receive times (wall clock, ns), as ``foxglove_bridge`` stamps live data.
"""

from __future__ import annotations

import sys
import time

from formation_bringup.spin_drain import drain
from formation_bringup.view.channels import ViewServer
from formation_bringup.view.model import AGENT_STATE_TOPIC, SwarmModel
from formation_ros import names

DISCOVERY_PERIOD = 0.5  # [s]
#: [s] how long a new channel waits for a first client subscription before the view subscribes
#: to its topic anyway (a client on a loaded machine may take seconds to subscribe; the history
#: forwarded before it does is not sent to it again)
CLIENT_WAIT = 5.0


def _realtime_stream_qos():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=10,
        reliability=ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
    )


NO_TOPICS_WARNING = 10.0  # [s] without any formation topic before saying so (then every 30 s)


def make_view_node(
    view: ViewServer,
    model: SwarmModel,
    domain: int,
    discovery_period: float = DISCOVERY_PERIOD,
    no_topics_warning: float = NO_TOPICS_WARNING,
):
    """The view's rclpy node (built here so that importing this module needs no rclpy)."""
    from formation_ros.qos import STREAM
    from rclpy.node import Node

    from formation_bringup.bag_reader import BagError, adapted_qos, is_default_type, message_class
    from formation_bringup.view.channels import LATCHED_TYPES

    REALTIME_STREAM = _realtime_stream_qos()

    class ViewNode(Node):
        def __init__(self) -> None:
            super().__init__("formation_view")
            self.view = view
            self.model = model
            self.subscribed: dict[str, object] = {}
            self.skipped: set[str] = set()
            self.advertised: set[str] = set()
            self.advertised_at: dict[str, float] = {}  # topic -> monotonic time of its advertisement
            self.types: dict[str, str] = {}
            self.started = time.monotonic()
            self.next_warning = self.started + no_topics_warning
            self.create_timer(discovery_period, self.discover)

        def always(self, topic: str) -> bool:
            """Topics read whether or not a client watches them: what the scene decodes, and the
            latched ones (their last value goes to a client that subscribes later)."""
            return self.model.wants(topic) or self.types.get(topic) in LATCHED_TYPES

        def discover(self) -> None:
            for topic in [t for t in self.subscribed if not self.always(t) and not self.view.watched(t)]:
                self.destroy_subscription(self.subscribed.pop(topic))  # its last client left
            graph = self.get_topic_names_and_types()
            lockstep = any(topic == "/clock" for topic, _ in graph)
            if lockstep:  # known from the graph before /clock's first sample: the first frames wait
                self.model.lockstep = True  # for their step's states, as they do replayed from a bag
            for topic, types in graph:
                if topic in self.subscribed or topic in self.skipped:
                    continue
                if topic in self.advertised and not self.always(topic) and not self.view.watched(topic):
                    continue  # on demand: subscribed once a client subscribes to its channel
                matching = [t for t in types if is_default_type(t)]
                if not matching:
                    continue
                msgtype = matching[0]
                infos = [i for i in self.get_publishers_info_by_topic(topic) if i.topic_type == msgtype]
                if not infos:
                    continue
                try:
                    cls = message_class(msgtype)
                except BagError as exc:
                    self.get_logger().warning(f"not serving {topic}: {exc}")
                    self.skipped.add(topic)
                    continue
                if topic not in self.advertised:
                    # advertise now, subscribe once a client subscribed to the channel (or after
                    # CLIENT_WAIT): the clients connected now get the publishers' transient-local
                    # history, which arrives at once when the subscription matches
                    self.view.add_topic(topic, msgtype)
                    self.advertised.add(topic)
                    self.advertised_at[topic] = time.monotonic()
                    self.types[topic] = msgtype
                    continue
                if not self.view.watched(topic) and time.monotonic() - self.advertised_at[topic] < CLIENT_WAIT:
                    continue
                waited = time.monotonic() - self.advertised_at[topic]
                if topic == names.VIRTUAL_LEADER and waited < 2 * CLIENT_WAIT and not self.states_subscribed(graph):
                    continue  # the clock's start signal last (see states_subscribed)
                # the reader holds a whole history: discovery does not carry a writer's depth
                # (the graph reports 0), and a keep-last 10 reader kept only the newest 10 of the
                # transient-local burst a lockstep publisher sends when the view matches
                qos = adapted_qos([i.qos_profile for i in infos], min_depth=STREAM.depth)
                if not lockstep and msgtype not in LATCHED_TYPES:
                    qos = REALTIME_STREAM  # real time: the freshest samples, no retransmission for the view
                self.subscribed[topic] = self.create_subscription(
                    cls, topic, self._callback(topic, msgtype), qos, raw=True
                )
            if not self.advertised and time.monotonic() >= self.next_warning:
                waited = time.monotonic() - self.started
                text = (
                    f"no formation topics on ROS_DOMAIN_ID={domain} after {waited:.0f} s "
                    "(is a swarm running in this domain? --domain D); still waiting"
                )
                print(f"formation view: {text}", file=sys.stderr, flush=True)
                self.view.status(text, "warning")  # the Foxglove app shows it too
                self.next_warning = time.monotonic() + 30.0

        def states_subscribed(self, graph) -> bool:
            """Whether the plan is known and every agent-state topic of the graph and of the plan
            is read (the aggregated states topic stands for the agents' own).

            In lockstep the virtual leader starts the clock once its topic has the subscribers it
            waits for, the view among them: subscribed to it before the states, the view got the
            flight's first steps as one history burst, and the frame-rate cap skipped their scenes
            (an agent's topic may also reach the view's graph after the leader heard the agent)."""
            if self.model.plan is None:
                return False
            states = {t for t, _ in graph if AGENT_STATE_TOPIC.match(t) or t == names.AGENT_STATES}
            if names.AGENT_STATES not in states:
                states |= {f"/uav{i}/state" for i in self.model.plan.agent_ids}
            return all(t in self.subscribed for t in states)

        def _callback(self, topic: str, msgtype: str):
            forward, ingest, publish = self.view.forward, self.model.ingest, self.view.publish_frame
            decoded = self.model.wants(topic)

            def on_message(raw: bytes) -> None:
                now = time.time_ns()
                forward(topic, msgtype, raw, now)
                if decoded:
                    for frame in ingest(topic, raw):
                        publish(frame, now)

            return on_message

    return ViewNode()


def _executor():
    """The process's executor (``formation_ros.executor``: the EventsExecutor when rclpy has it);
    ``FORMATION_VIEW_EXECUTOR=single`` forces the SingleThreadedExecutor for the view alone."""
    import os

    from formation_ros.executor import make_executor

    return make_executor("single" if os.environ.get("FORMATION_VIEW_EXECUTOR") == "single" else "events")


def serve_live(
    view: ViewServer,
    domain: int,
    stop: dict,
    trail_seconds: float = 5.0,
    no_topics_warning: float = NO_TOPICS_WARNING,
) -> int:
    """Spin the view node until ``stop['why']`` is set (signal handler); returns the exit status."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    model = SwarmModel(trail_seconds=trail_seconds)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO, domain_id=domain)
    node = make_view_node(view, model, domain, no_topics_warning=no_topics_warning)
    executor = _executor()
    executor.add_node(node)
    reported_bad = 0
    try:
        while stop["why"] is None:
            executor.spin_once(timeout_sec=0.1)
            view.flush_held()
            view.resend_latched()
            if model.bad_messages > reported_bad:
                if reported_bad < 5:
                    print(
                        f"formation view: ignored a malformed message: {model.last_error}", file=sys.stderr, flush=True
                    )
                reported_bad = model.bad_messages
        drain(executor, lambda: view.stats.forwarded)  # the swarm's last messages are served too
    finally:
        view.flush_held(force=True)  # the newest step (the end of a flight) is shown
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
