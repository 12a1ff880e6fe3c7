"""The view's channels and its Foxglove WebSocket server.

Channels (``docs/view.md``):

* every formation topic under its own name, schema encoding ``ros2msg`` (the complete ``.msg``
  text with its dependencies, as rosbag2 records it: ``bag_reader.message_definition``) and
  message encoding ``cdr``: the bytes exactly as the publisher serialized them;
* :data:`SCENE` -- ``foxglove.SceneUpdate`` (protobuf), the 3-D scene of :mod:`.scene`;
* :data:`TRANSFORMS` -- ``foxglove.FrameTransforms`` (protobuf), ``map`` -> ``uav<i>``;
* :data:`METRICS` -- JSON with the JSON schema :data:`.metrics.METRICS_SCHEMA`.

The SDK queues at most ``backlog`` messages per client and drops the oldest data messages of a
client that does not keep up (a client whose control queue also fills is disconnected); the
producer -- the flight's subscriptions here -- never waits. The SDK reports each episode in its
log (``outbox for client ... full``); :class:`ViewServer` counts them (``slow_client_episodes``).
"""

from __future__ import annotations

import errno
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import foxglove
from foxglove import Channel, Context, Schema
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from foxglove.websocket import Capability

from formation_bringup.view import DEFAULT_PORT
from formation_bringup.view.metrics import METRICS_SCHEMA, MetricsAccumulator
from formation_bringup.view.model import Frame
from formation_bringup.view.scene import SceneBuilder

SCENE = "/view/scene"
TRANSFORMS = "/view/transforms"
METRICS = "/view/metrics"
DEFAULT_BACKLOG = 1024
STOP_GRACE = 0.2  # [s] see ViewServer.stop
#: types whose last message a late subscriber gets (the publishers' QoS is transient-local, keep-last 1)
LATCHED_TYPES = frozenset(
    {
        "formation_msgs/msg/NominalFormation",
        "formation_msgs/msg/ManeuverPlan",
        "formation_msgs/msg/ObstacleArray",
        "visualization_msgs/msg/MarkerArray",
    }
)


class ViewError(ValueError):
    """The view cannot start or serve (port in use, bad TLS files, ...); the message says why."""


def ros2msg_schema(msgtype: str) -> Schema:
    """The ``ros2msg`` schema of an installed type: complete definition with dependencies."""
    from formation_bringup.bag_reader import message_definition

    text, _ = message_definition(msgtype)
    return Schema(name=msgtype, encoding="ros2msg", data=text.encode())


class _SlowClientCounter(logging.Handler):
    """Counts the SDK's 'client outbox full' (messages dropped) and disconnection reports."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.episodes = 0
        self.last = ""

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage()
        if ("outbox" in text and "full" in text) or "slow client" in text.lower():
            self.episodes += 1
            self.last = text


@dataclass
class ViewStats:
    forwarded: int = 0
    frames: int = 0
    frames_skipped: int = 0
    topics: set[str] = field(default_factory=set)
    subscriptions: int = 0


class ViewServer:
    """A Foxglove WebSocket server with the formation channels.

    ``playback_range`` (first, last log time [ns]) enables Foxglove's playback controls; the
    ``on_playback`` callback then receives the client's ``PlaybackControlRequest`` and returns
    the ``PlaybackState``. ``max_frame_rate`` [Hz, wall clock] caps the scene / metrics rate (a
    lockstep flight may step faster than a client renders); 0 = every frame.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        *,
        tls_cert: bytes | None = None,
        tls_key: bytes | None = None,
        playback_range: tuple[int, int] | None = None,
        on_playback: Callable | None = None,
        max_frame_rate: float = 0.0,
        backlog: int = DEFAULT_BACKLOG,
        name: str = "formation view",
        definitions: dict[str, str] | None = None,
    ) -> None:
        self.context = Context()
        self.lock = threading.Lock()
        self.stats = ViewStats()
        self.scene_builder = SceneBuilder()
        self.metrics = MetricsAccumulator()
        self.max_frame_rate = max_frame_rate
        self._last_frame_wall = 0.0
        self._held: tuple | None = None  # (frame, log time, metrics message) held back by max_frame_rate
        self._ros_channels: dict[str, Channel] = {}
        self._on_playback = on_playback
        self.definitions = dict(definitions or {})  # topic -> recorded ros2msg text (bags)
        self._latched: dict[str, tuple[bytes, int]] = {}
        self._new_subscriptions: set[str] = set()
        self._watchers: dict[str, int] = {}  # topic -> client subscriptions
        self.slow = _SlowClientCounter()
        _enable_sdk_logging()
        logging.getLogger("foxglove").addHandler(self.slow)
        capabilities = [Capability.Time] if playback_range else []
        try:
            self.server = foxglove.start_server(
                name=name,
                host=host,
                port=port,
                capabilities=capabilities,
                server_listener=_Listener(self),
                context=self.context,
                playback_time_range=playback_range,
                message_backlog_size=backlog,
                tls_cert=tls_cert,
                tls_key=tls_key,
            )
        except Exception as exc:  # the SDK raises a RuntimeError-like error with the OS reason
            logging.getLogger("foxglove").removeHandler(self.slow)
            text = str(exc)
            if "in use" in text.lower() or str(errno.EADDRINUSE) in text:
                raise ViewError(f"--port {port}: address {host}:{port} is already in use ({text})") from None
            raise ViewError(f"cannot start the WebSocket server on {host}:{port}: {text}") from None
        self.scheme = "wss" if tls_cert else "ws"
        self.host = host
        self.scene = SceneUpdateChannel(SCENE, context=self.context)
        self.transforms = FrameTransformsChannel(TRANSFORMS, context=self.context)
        self.metrics_channel = Channel(METRICS, schema=METRICS_SCHEMA, context=self.context)

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def address(self) -> str:
        return f"{self.scheme}://{self.host}:{self.port}"

    # ------------------------------------------------------------------ serving
    def add_topic(self, topic: str, msgtype: str) -> Channel:
        """The channel of a formation topic (advertised to the clients from now on)."""
        channel = self._ros_channels.get(topic)
        if channel is None:
            recorded = self.definitions.get(topic)
            schema = Schema(name=msgtype, encoding="ros2msg", data=recorded.encode()) if recorded else None
            channel = Channel(
                topic, schema=schema or ros2msg_schema(msgtype), message_encoding="cdr", context=self.context
            )
            self._ros_channels[topic] = channel
            self.stats.topics.add(topic)
        return channel

    def forward(self, topic: str, msgtype: str, raw: bytes, log_time: int) -> None:
        """Re-serve one message of a formation topic as received (creates its channel once).

        The last message of a latched type is kept and sent again when a client subscribes
        (:meth:`resend_latched`), as a transient-local topic gives it to a late subscriber."""
        channel = self._ros_channels.get(topic) or self.add_topic(topic, msgtype)
        channel.base.log(raw, log_time, None)  # bytes as they are: the SDK's own call, no Python type dispatch
        self.stats.forwarded += 1
        if msgtype in LATCHED_TYPES:
            with self.lock:
                self._latched[topic] = (raw, log_time)

    def watched(self, topic: str) -> bool:
        """Whether a client is subscribed to the topic's channel."""
        with self.lock:
            return self._watchers.get(topic, 0) > 0

    def resend_latched(self) -> None:
        """Send the kept latched messages of the topics clients subscribed to since the last call."""
        with self.lock:
            topics, self._new_subscriptions = self._new_subscriptions, set()
            again = [(t, self._latched[t]) for t in sorted(topics) if t in self._latched]
        for topic, (raw, log_time) in again:
            self._ros_channels[topic].log(raw, log_time=log_time)

    def has_topic(self, topic: str) -> bool:
        return topic in self._ros_channels

    def publish_frame(self, frame: Frame, log_time: int, force: bool = False) -> bool:
        """Scene, transforms and metrics of a frame (metrics accumulate every frame, published or not).

        Over ``max_frame_rate`` the frame is held, not dropped: a newer frame replaces it (the
        replaced one is counted as skipped), and :meth:`flush_held` publishes it once the rate
        allows, so the newest step of a burst (the end of a flight) is always shown."""
        message = self.metrics.update(frame, message=self.metrics_channel.has_sinks())
        now = time.monotonic()
        if not force and self.max_frame_rate > 0 and now - self._last_frame_wall < 1.0 / self.max_frame_rate:
            if self._held is not None:
                self.stats.frames_skipped += 1
            self._held = (frame, log_time, message)
            return False
        if self._held is not None:
            self.stats.frames_skipped += 1  # superseded by this frame
        self._send_frame(frame, log_time, message, now)
        return True

    def flush_held(self, force: bool = False) -> bool:
        """Publish the frame held back by ``max_frame_rate`` once the rate allows (or now, when
        ``force``: the view is stopping). Returns whether one was published."""
        if self._held is None:
            return False
        now = time.monotonic()
        if not force and now - self._last_frame_wall < 1.0 / self.max_frame_rate:
            return False
        self._send_frame(*self._held, now)
        return True

    def _send_frame(self, frame: Frame, log_time: int, message, now: float) -> None:
        self._held = None
        self._last_frame_wall = now
        # a channel nobody subscribes to is not built (the SDK would drop it): the scene's
        # obstacle deletions then count from the last scene sent, which is what clients saw
        if self.scene.has_sinks():
            self.scene.log(self.scene_builder.update(frame), log_time=log_time)
        if self.transforms.has_sinks():
            self.transforms.log(self.scene_builder.transforms(frame), log_time=log_time)
        if message is not None and self.metrics_channel.has_sinks():
            self.metrics_channel.log(message, log_time=log_time)
        self.stats.frames += 1

    def reset_derived(self, log_time: int) -> None:
        """Forget what the scene, the metrics and the latched topics held, and clear the clients'
        scene (a seek in a bag); ``log_time`` stamps the clearing update."""
        self.scene_builder.reset()
        self.metrics.reset()
        self._held = None
        with self.lock:
            self._latched.clear()
        everything = foxglove.messages.SceneEntityDeletion(type=foxglove.messages.SceneEntityDeletionType.All)
        self.scene.log(foxglove.messages.SceneUpdate(deletions=[everything]), log_time=log_time)

    def status(self, text: str, level: str = "info") -> None:
        """A status line in the Foxglove app (``Problems``)."""
        lvl = {"info": foxglove.StatusLevel.Info, "warning": foxglove.StatusLevel.Warning}.get(
            level, foxglove.StatusLevel.Error
        )
        self.server.publish_status(text, lvl)

    def stop(self) -> None:
        """Stop serving, ``STOP_GRACE`` seconds after the last message: the SDK writes each
        client's outbox from its own threads, and an immediate stop would cut the tail off."""
        threading.Event().wait(STOP_GRACE)  # real seconds (not the module's clock, which tests replace)
        self.server.stop()
        logging.getLogger("foxglove").removeHandler(self.slow)


class _Listener:
    """ServerListener: counts subscriptions, forwards playback control to the bag source."""

    def __init__(self, view: ViewServer) -> None:
        self.view = view

    def on_subscribe(self, client, channel) -> None:
        self.view.stats.subscriptions += 1
        with self.view.lock:  # never log from the SDK's callback: the serving loop re-sends
            self.view._new_subscriptions.add(channel.topic)
            self.view._watchers[channel.topic] = self.view._watchers.get(channel.topic, 0) + 1

    def on_unsubscribe(self, client, channel) -> None:
        self.view.stats.subscriptions -= 1
        with self.view.lock:
            self.view._watchers[channel.topic] = max(0, self.view._watchers.get(channel.topic, 0) - 1)

    def on_playback_control_request(self, request):
        if self.view._on_playback is None:
            return None
        return self.view._on_playback(request)


_SDK_LOGGING = {"on": False}


def _enable_sdk_logging() -> None:
    """Route the SDK's log to Python logging once (INFO: its slow-client reports included)."""
    if not _SDK_LOGGING["on"]:
        _SDK_LOGGING["on"] = True
        sdk = logging.getLogger("foxglove")
        sdk.setLevel(logging.INFO)
        sdk.propagate = False  # its own handler: warnings to stderr, INFO only counted
        handler = logging.StreamHandler()
        handler.setLevel(logging.WARNING)
        handler.setFormatter(logging.Formatter("formation view: %(levelname)s: %(message)s"))
        sdk.addHandler(handler)
        if not logging.getLogger().handlers:  # set_log_level calls logging.basicConfig otherwise
            logging.getLogger().addHandler(logging.NullHandler())
        foxglove.set_log_level("INFO")
