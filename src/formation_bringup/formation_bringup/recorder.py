"""The formation recorder: every formation topic into a rosbag2 bag, flushed as it arrives.

    python -m formation_bringup.recorder -o BAG [--topics T ...] [--storage mcap|sqlite3]
        [--duration S] [--flush-period S] [--meta KEY=VALUE ...]

(``formation record`` is the same command.) One rclpy node that

* discovers topics with ``get_topic_names_and_types()`` every ``--discovery-period`` seconds;
  by default it records every topic whose type is a formation_msgs type or
  geometry_msgs/Vector3Stamped, visualization_msgs/MarkerArray, rosgraph_msgs/Clock;
  ``--topics`` names the topics instead (exact names or fnmatch patterns, any type);
* subscribes to a topic once it has a publisher, with ``raw=True`` (the serialized CDR bytes
  are written untouched) and a QoS matching every publisher: reliable if all are, transient-local
  if all are (latched topics and the stream topics' 100-sample history reach it even when it
  joins late), keep-last with at least the publishers' depths summed (one history holds all
  their samples);
* writes a rosbag2 bag (format version 9) with ``rosbags``: MCAP by default, SQLite 3 optionally;
  each connection carries the complete ``ros2msg`` definition built from the installed ``.msg``
  files and the RIHS01 type hash, and the publishers' QoS, as ``ros2 bag record`` writes them,
  so ``ros2 bag info/play`` and Foxglove open it;
* flushes every ``--flush-period`` (0.2 s): the pending MCAP chunk is closed and written out
  (rosbags' own writer only closes a chunk at 1 MiB), the SQLite transaction is committed. A
  recorder killed with SIGKILL therefore loses at most the last flush period; its bag lacks
  ``metadata.yaml`` (and the MCAP summary), which ``formation record --repair BAG`` rebuilds
  (``formation analyze`` reads such a bag as it is).

While recording, ``BAG/formation_recording.json`` holds the storage plugin and the ``--meta``
pairs (written to ``metadata.yaml`` as ``custom_data`` on a clean stop, when the marker is
removed). SIGINT or SIGTERM stop the recorder cleanly; so does ``--duration``.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import signal
import sys
import time
from pathlib import Path
from typing import ClassVar

from formation_bringup.bag_reader import (
    RECORDING_MARKER,
    BagError,
    adapted_qos,
    is_default_type,
    message_class,
    message_definition,
    qos_to_rosbags,
)
from formation_bringup.spin_drain import drain

DEFAULT_FLUSH_PERIOD = 0.2
DEFAULT_DISCOVERY_PERIOD = 0.25


def _flushing_writer_class():
    """rosbags' Writer with storage plugins that can flush what they hold (built lazily)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.storage_mcap import McapWriter
    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

    class FlushingMcapWriter(McapWriter):
        def flush(self) -> None:
            if self.chunk.msgs:  # a chunk holding only schema/channel records waits for a message
                self.close_chunk()
            self.bio.flush()

    class FlushingSqlite3Writer(Sqlite3Writer):
        def flush(self) -> None:
            self.conn.commit()

    class FlushingWriter(Writer):
        STORAGE_PLUGINS: ClassVar = {
            StoragePlugin.MCAP: FlushingMcapWriter,
            StoragePlugin.SQLITE3: FlushingSqlite3Writer,
        }

        def flush(self) -> None:
            if self.storage is not None:
                self.storage.flush()

    return FlushingWriter


class BagRecorder:
    """A rosbags writer that flushes on demand and writes the recording marker."""

    def __init__(self, path: str | os.PathLike[str], storage: str = "mcap", custom: dict[str, str] | None = None):
        from rosbags.rosbag2 import StoragePlugin

        if storage not in ("mcap", "sqlite3"):
            raise BagError(f"--storage: must be mcap or sqlite3, got {storage!r}")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path}: exists already; the recorder never overwrites a bag")
        self.storage = storage
        self.custom = dict(custom or {})
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self.writer = _flushing_writer_class()(self.path, version=9, storage_plugin=plugin)
        for k, v in self.custom.items():
            self.writer.set_custom_data(k, str(v))
        self.writer.open()
        self.marker = self.path / RECORDING_MARKER
        self.connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}

    def write_marker(self) -> None:
        """BAG/formation_recording.json: storage and metadata of a recording in progress (also: "ready")."""
        tmp = self.marker.with_suffix(".tmp")
        info = {"storage": self.storage, "custom_data": self.custom, "pid": os.getpid(), "started_ns": time.time_ns()}
        tmp.write_text(json.dumps(info, indent=1))
        tmp.replace(self.marker)

    def add_topic(self, topic: str, msgtype: str, offered_qos: list) -> None:
        """Open a connection for ``topic`` of ``msgtype`` with its complete definition and type hash
        (rosbag2's, :func:`message_definition`) and the QoS its publishers offered.
        """
        msgdef, digest = message_definition(msgtype)
        self.connections[topic] = self.writer.add_connection(
            topic, msgtype, msgdef=msgdef, rihs01=digest, serialization_format="cdr", offered_qos_profiles=offered_qos
        )
        self.counts[topic] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Append one serialized message of ``topic`` received at ``timestamp_ns`` (buffered until :meth:`flush`)."""
        self.writer.write(self.connections[topic], timestamp_ns, data)
        self.counts[topic] += 1

    def flush(self) -> None:
        """Write the buffered messages to the storage file (the most a killed recorder loses is what is buffered)."""
        self.writer.flush()

    def close(self) -> None:
        """Finish the bag (metadata.yaml, MCAP summary) and remove the recording marker: a complete bag."""
        self.writer.close()
        self.marker.unlink(missing_ok=True)


def _wanted(topic: str, msgtype: str, patterns: list[str] | None) -> bool:
    if patterns:
        return any(topic == p or fnmatch.fnmatchcase(topic, p) for p in patterns)
    return is_default_type(msgtype)


def make_recorder_node(bag: BagRecorder, patterns: list[str] | None, discovery_period: float, flush_period: float):
    """The recorder's rclpy node (built here so that importing this module needs no rclpy)."""
    from rclpy.node import Node

    class RecorderNode(Node):
        def __init__(self) -> None:
            super().__init__("formation_recorder")
            self.bag = bag
            self.patterns = patterns
            self.subscriptions_by_topic: dict[str, object] = {}
            self.qos_by_topic: dict[str, object] = {}
            self.skipped: set[str] = set()
            self.warned: set[str] = set()
            self.rounds = 0
            self.create_timer(discovery_period, self.discover)
            self.create_timer(flush_period, self.bag.flush)
            self.discover()

        def discover(self) -> None:
            self.rounds += 1
            if self.rounds % 8 == 0:
                self.check_late_publishers()
            for topic, types in self.get_topic_names_and_types():
                if topic in self.subscriptions_by_topic or topic in self.skipped:
                    continue
                matching = [t for t in types if _wanted(topic, t, self.patterns)]
                if not matching:
                    continue
                msgtype = matching[0]
                infos = [i for i in self.get_publishers_info_by_topic(topic) if i.topic_type == msgtype]
                if not infos:
                    continue  # only subscribers so far: wait for a publisher to adapt to its QoS
                try:
                    cls = message_class(msgtype)
                    self.bag.add_topic(topic, msgtype, [qos_to_rosbags(i.qos_profile) for i in infos])
                except BagError as exc:
                    self.get_logger().warning(f"not recording {topic}: {exc}")
                    self.skipped.add(topic)
                    continue
                qos = adapted_qos([i.qos_profile for i in infos])
                self.qos_by_topic[topic] = qos
                self.subscriptions_by_topic[topic] = self.create_subscription(
                    cls, topic, self._callback(topic), qos, raw=True
                )
                self.get_logger().info(
                    f"recording {topic} [{msgtype}] ({qos.reliability.name.lower()}, {qos.durability.name.lower()})"
                )

        def check_late_publishers(self) -> None:
            """Warn (once per topic) about a publisher that joined later with a QoS we cannot match."""
            from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

            for topic, qos in self.qos_by_topic.items():
                if topic in self.warned:
                    continue
                for info in self.get_publishers_info_by_topic(topic):
                    offered = info.qos_profile
                    if (
                        qos.reliability == ReliabilityPolicy.RELIABLE
                        and offered.reliability == ReliabilityPolicy.BEST_EFFORT
                    ) or (
                        qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
                        and offered.durability == DurabilityPolicy.VOLATILE
                    ):
                        self.warned.add(topic)
                        self.get_logger().warning(
                            f"{topic}: a publisher ({info.node_namespace.rstrip('/')}/{info.node_name}) offers "
                            f"{offered.reliability.name.lower()} {offered.durability.name.lower()}, incompatible with "
                            "the subscription made for the first publishers: its messages are not recorded"
                        )
                        break

        def _callback(self, topic: str):
            write = self.bag.write

            def on_message(data: bytes) -> None:
                write(topic, time.time_ns(), data)

            return on_message

    return RecorderNode()


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The recorder's command-line options (``formation record``, ``python -m formation_bringup.recorder``)."""
    p.add_argument("-o", "--output", metavar="BAG", help="bag directory to create (must not exist)")
    p.add_argument(
        "--topics",
        nargs="+",
        metavar="T",
        default=None,
        help="topics to record (names or fnmatch patterns); default: every formation_msgs topic and "
        "geometry_msgs/Vector3Stamped, visualization_msgs/MarkerArray, rosgraph_msgs/Clock topics",
    )
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="storage plugin (default mcap)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds (wall clock)")
    p.add_argument(
        "--flush-period",
        type=float,
        default=DEFAULT_FLUSH_PERIOD,
        metavar="S",
        help=f"write buffered messages to disk this often (default {DEFAULT_FLUSH_PERIOD} s): the most a killed "
        "recorder loses",
    )
    p.add_argument(
        "--discovery-period",
        type=float,
        default=DEFAULT_DISCOVERY_PERIOD,
        metavar="S",
        help=f"look for new topics this often (default {DEFAULT_DISCOVERY_PERIOD} s)",
    )
    p.add_argument(
        "--meta",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="store KEY=VALUE in the bag's custom_data (formation launch --record writes mode, processes, ...)",
    )


def parse_meta(items: list[str]) -> dict[str, str]:
    """``--meta KEY=VALUE`` items as a dict (the bag's custom_data); ValueError naming a malformed item."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--meta: expected KEY=VALUE, got {item!r}")
        out[key] = value
    return out


def record(args: argparse.Namespace) -> int:
    """Record until SIGINT/SIGTERM or --duration; the bag is closed cleanly either way."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    if not args.output:
        raise ValueError("-o/--output: the bag to write is required")
    for name in ("flush_period", "discovery_period"):
        if not getattr(args, name) > 0:
            raise ValueError(f"--{name.replace('_', '-')}: must be > 0")
    custom = parse_meta(args.meta)
    stop = {"why": None}

    def on_signal(signum, frame) -> None:
        stop["why"] = signal.Signals(signum).name

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    bag = BagRecorder(args.output, args.storage, custom)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = make_recorder_node(bag, args.topics, args.discovery_period, args.flush_period)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    bag.write_marker()  # from here on the node discovers and records (formation launch waits for it)
    print(f"formation record: recording to {bag.path} ({args.storage})", file=sys.stderr, flush=True)
    started = time.monotonic()
    try:
        while stop["why"] is None:
            executor.spin_once(timeout_sec=0.05)
            if args.duration is not None and time.monotonic() - started >= args.duration:
                stop["why"] = "duration"
        drain(executor, lambda: sum(bag.counts.values()))  # what is already in the readers is recorded
    finally:
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
        bag.close()
    total = sum(bag.counts.values())
    print(
        f"formation record: {total} messages on {len(bag.counts)} topics -> {bag.path} (stopped: {stop['why']})",
        file=sys.stderr,
        flush=True,
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m formation_bringup.recorder``: record with the options of :func:`add_arguments`;
    exit status 2 on a bag or option error."""
    parser = argparse.ArgumentParser(prog="python -m formation_bringup.recorder", description=__doc__.split("\n")[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return record(args)
    except (BagError, ValueError) as exc:
        print(f"formation record: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
