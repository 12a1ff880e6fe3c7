"""``formation topics | nodes | echo TOPIC | hz TOPIC``: introspection without ros2cli.

Enough to debug a running swarm where only the rclpy wheels exist. On a full ROS install
``ros2 topic list/echo/hz`` and ``ros2 node list`` show the same graph.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import sys
import time
from collections import deque

from formation_bringup.isolation import add_domain_option

#: QoS used to listen: latched topics need transient-local to get the current value.
LATCHED_TOPICS = ("/formation/nominal", "/formation/maneuver", "/formation/obstacles", "/formation/markers")


def add_parser(sub: argparse._SubParsersAction) -> None:
    common = argparse.ArgumentParser(add_help=False)
    add_domain_option(common, "look at")
    common.add_argument("--wait", type=float, default=3.0, help="seconds to let discovery settle")

    p = sub.add_parser("topics", parents=[common], help="list topics and their types (ros2 topic list -t)")
    p.add_argument("-v", "--verbose", action="store_true", help="also publishers/subscribers and their QoS")
    p.set_defaults(func=run_topics)

    p = sub.add_parser("nodes", parents=[common], help="list nodes (ros2 node list)")
    p.set_defaults(func=run_nodes)

    p = sub.add_parser("echo", parents=[common], help="print the messages of a topic (ros2 topic echo)")
    p.add_argument("topic")
    p.add_argument("--count", type=int, default=0, help="stop after this many messages (0 = never)")
    p.add_argument("--once", action="store_true", help="same as --count 1")
    p.set_defaults(func=run_echo)

    p = sub.add_parser("hz", parents=[common], help="measure the publishing rate of a topic (ros2 topic hz)")
    p.add_argument("topic")
    p.add_argument("--window", type=int, default=100, help="messages in the moving window")
    p.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0 = never)")
    p.set_defaults(func=run_hz)


def _node(args: argparse.Namespace):
    import rclpy

    from formation_bringup.isolation import isolate_this_process

    isolate_this_process(args.domain)  # loopback discovery as the launcher's runs, no shared memory
    rclpy.init()
    node = rclpy.create_node(f"formation_cli_{os.getpid()}")
    deadline = time.monotonic() + args.wait
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    return rclpy, node


def message_class(type_name: str):
    """``pkg/msg/Type`` -> the generated Python class."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _qos_for(topic: str, realtime: bool = False):
    from formation_ros import qos

    return qos.LATCHED if topic in LATCHED_TOPICS else qos.STREAM_FRESHEST if realtime else qos.STREAM


def _resolve(node, rclpy, topic: str, wait: float) -> str:
    deadline = time.monotonic() + max(wait, 5.0)
    while time.monotonic() < deadline:
        types = dict(node.get_topic_names_and_types())
        if topic in types:
            return types[topic][0]
        rclpy.spin_once(node, timeout_sec=0.1)
    raise ValueError(f"topic {topic}: not in the graph (is the swarm running on this ROS_DOMAIN_ID?)")


#: Topics every ROS 2 domain with a node in it has: seeing only these, nothing of a swarm is there.
ROS_DEFAULT_TOPICS = frozenset({"/parameter_events", "/rosout"})


def empty_domain_hint(topics: list[str]) -> str | None:
    """The hint ``formation topics`` prints when only the ROS 2 defaults are on the domain."""
    if set(topics) - ROS_DEFAULT_TOPICS:
        return None
    domain = os.environ.get("ROS_DOMAIN_ID", "0")
    return (
        f"formation topics: nothing of a swarm on ROS_DOMAIN_ID={domain} (only the ROS 2 defaults): "
        "`formation launch` prints the domain it flies on; pass it with --domain N or export ROS_DOMAIN_ID=N"
    )


def run_topics(args: argparse.Namespace) -> int:
    rclpy, node = _node(args)
    try:
        topics = sorted(node.get_topic_names_and_types())
        hint = empty_domain_hint([name for name, _ in topics])
        if hint:
            print(hint, file=sys.stderr)
        for name, types in topics:
            print(f"{name} [{', '.join(types)}]")
            if args.verbose:
                for label, infos in (
                    ("publisher", node.get_publishers_info_by_topic(name)),
                    ("subscriber", node.get_subscriptions_info_by_topic(name)),
                ):
                    for info in infos:
                        q = info.qos_profile
                        print(
                            f"    {label} {info.node_namespace.rstrip('/')}/{info.node_name}: "
                            f"{q.reliability.name.lower()}, {q.durability.name.lower()}, depth {q.depth}"
                        )
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def run_nodes(args: argparse.Namespace) -> int:
    rclpy, node = _node(args)
    try:
        for name, ns in sorted(node.get_node_names_and_namespaces()):
            if name != node.get_name():
                print(f"{ns.rstrip('/')}/{name}")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def to_yaml(msg, indent: int = 0) -> str:
    """A message as YAML-like text (nested messages indented, sequences inline when short)."""
    pad = "  " * indent
    lines = []
    for field in msg.get_fields_and_field_types():
        value = getattr(msg, field)
        if hasattr(value, "get_fields_and_field_types"):
            lines.append(f"{pad}{field}:")
            lines.append(to_yaml(value, indent + 1))
        elif isinstance(value, list | tuple) and value and hasattr(value[0], "get_fields_and_field_types"):
            lines.append(f"{pad}{field}:")
            for item in value:
                inner = to_yaml(item, indent + 2).lstrip()
                lines.append(f"{pad}- {inner}")
        else:
            if hasattr(value, "tolist"):
                value = value.tolist()
            lines.append(f"{pad}{field}: {list(value) if isinstance(value, list | tuple) else value}")
    return "\n".join(lines)


def run_echo(args: argparse.Namespace) -> int:
    rclpy, node = _node(args)
    count = 1 if args.once else args.count
    seen = 0
    try:
        cls = message_class(_resolve(node, rclpy, args.topic, args.wait))

        def show(msg) -> None:
            nonlocal seen
            seen += 1
            print(to_yaml(msg))
            print("---", flush=True)

        node.create_subscription(cls, args.topic, show, _qos_for(args.topic))
        while not count or seen < count:
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def run_hz(args: argparse.Namespace) -> int:
    rclpy, node = _node(args)
    stamps: deque[float] = deque(maxlen=args.window)
    started = time.monotonic()
    last_print = started
    try:
        cls = message_class(_resolve(node, rclpy, args.topic, args.wait))
        node.create_subscription(
            cls, args.topic, lambda _m: stamps.append(time.monotonic()), _qos_for(args.topic, True), raw=True
        )
        while not args.duration or time.monotonic() - started < args.duration:
            rclpy.spin_once(node, timeout_sec=0.05)
            if time.monotonic() - last_print >= 1.0 and len(stamps) > 1:
                last_print = time.monotonic()
                gaps = [b - a for a, b in zip(list(stamps)[:-1], list(stamps)[1:], strict=True)]
                mean = sum(gaps) / len(gaps)
                std = math.sqrt(sum((g - mean) ** 2 for g in gaps) / len(gaps))
                print(
                    f"average rate: {1.0 / mean:.3f}\n\tmin: {min(gaps):.3f}s max: {max(gaps):.3f}s "
                    f"std dev: {std:.5f}s window: {len(stamps)}",
                    flush=True,
                )
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if len(stamps) < 2:
        print(f"{args.topic}: fewer than two messages received", file=sys.stderr)
        return 1
    return 0
