"""``formation play``: republish a bag's messages at their recorded timing.

    formation play BAG [--rate R] [--loop] [--topics T ...] [--delay S]

One rclpy node with one publisher per recorded topic, of the recorded type and with a QoS that
matches what the original publishers offered (stored in the bag): transient-local where they
all were (latched topics reach late subscribers, as live), reliable where they all were,
keep-last with at least their depth. Messages go out as the recorded serialized bytes
(``Publisher.publish(bytes)``, no decoding), spaced by their log times divided by ``--rate``
(``--rate 0``: as fast as possible). ``--delay`` waits before the first message so that
subscribers can match (DDS discovery on loopback usually takes milliseconds but, when the first
announcements are missed, up to the 3 s announcement period); ``--wait-subscribers`` first waits
until every played topic has a subscriber (for recording a playback); ``--loop`` repeats until
Ctrl-C.
"""

from __future__ import annotations

import argparse
import fnmatch
import sys
import time

from formation_bringup.isolation import add_domain_option, isolate_this_process


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "play",
        help="republish a bag's messages at their recorded timing",
        description="Republish a bag on a ROS domain: --domain N or export ROS_DOMAIN_ID=N (default 0), e.g. the "
        "one `formation analyze`, a recorder or a viewer listens on.",
    )
    add_domain_option(p, "play into")
    p.add_argument("bag", help="bag directory (or its .mcap / .db3 file)")
    p.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1; 0 = as fast as possible)")
    p.add_argument("--loop", action="store_true", help="start over at the end, until Ctrl-C")
    p.add_argument("--topics", nargs="+", metavar="T", default=None, help="only these topics (names or patterns)")
    p.add_argument("--delay", type=float, default=1.0, metavar="S", help="wait S seconds before playing (default 1)")
    p.add_argument(
        "--wait-subscribers",
        type=float,
        default=None,
        metavar="S",
        help="before the delay, wait up to S seconds until every played topic has a subscriber",
    )
    p.add_argument(
        "--linger", type=float, default=1.0, metavar="S", help="keep the publishers S seconds after the end (default 1)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _selected(topic: str, patterns: list[str] | None) -> bool:
    return not patterns or any(topic == p or fnmatch.fnmatchcase(topic, p) for p in patterns)


def _sleep_until(deadline: float, stop: dict) -> None:
    while not stop["now"]:
        left = deadline - time.monotonic()
        if left <= 0:
            return
        time.sleep(min(left, 0.05))


def run(args: argparse.Namespace) -> int:
    import signal

    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from tqdm import tqdm

    from formation_bringup.bag_reader import BagError, adapted_qos, message_class, open_bag

    if args.rate < 0:
        raise ValueError(f"--rate: must be >= 0, got {args.rate}")
    try:
        bag = open_bag(args.bag, warn=lambda text: print(f"formation play: warning: {text}", file=sys.stderr))
        topics = {name: t for name, t in bag.topics.items() if _selected(name, args.topics)}
        classes = {name: message_class(t.msgtype) for name, t in topics.items()}
    except BagError as exc:
        print(f"formation play: error: {exc}", file=sys.stderr)
        return 2
    if not topics:
        print("formation play: error: no topic of the bag selected", file=sys.stderr)
        return 2
    messages = list(bag.messages(topics))
    stop = {"now": False}

    def on_signal(signum, frame) -> None:
        stop["now"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    isolate_this_process(args.domain)  # the domain, loopback UDP, no shared memory
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("formation_player")
    publishers = {}
    for name, t in topics.items():
        # without recorded QoS: the ROS default (reliable, volatile)
        qos = adapted_qos(t.qos, min_depth=10) if t.qos else 10
        publishers[name] = node.create_publisher(classes[name], name, qos)
    print(
        f"formation play: {len(messages)} messages on {len(topics)} topics from {args.bag} at rate {args.rate:g}",
        file=sys.stderr,
    )
    played = 0
    try:
        if args.wait_subscribers is not None:
            deadline = time.monotonic() + args.wait_subscribers
            while not stop["now"] and any(p.get_subscription_count() == 0 for p in publishers.values()):
                if time.monotonic() > deadline:
                    lonely = sorted(t for t, p in publishers.items() if p.get_subscription_count() == 0)
                    print(f"formation play: no subscriber yet on {', '.join(lonely)}; playing anyway", file=sys.stderr)
                    break
                time.sleep(0.05)
        _sleep_until(time.monotonic() + args.delay, stop)
        while not stop["now"] and messages:
            t0 = messages[0][1]
            start = time.monotonic()
            with tqdm(
                total=len(messages), desc="playing", unit="msg", file=sys.stderr, disable=args.no_progress
            ) as bar:
                for topic, ts, raw in messages:
                    if args.rate > 0:
                        _sleep_until(start + (ts - t0) * 1e-9 / args.rate, stop)
                    if stop["now"]:
                        break
                    publishers[topic].publish(raw)
                    played += 1
                    bar.update()
            if not args.loop:
                break
        _sleep_until(time.monotonic() + args.linger, stop)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(f"formation play: published {played} messages", file=sys.stderr)
    return 130 if stop["now"] and args.loop is False and played < len(messages) else 0
