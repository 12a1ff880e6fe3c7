"""``formation view``: a Foxglove WebSocket view of a running swarm, or of a recorded bag.

    formation view [--domain D] [--host 127.0.0.1] [--port 8765] [--tls-cert PEM --tls-key PEM]
    formation view BAG [--host ...] [--port ...]
    formation view --write-layout FILE

Open the printed address in Foxglove (``Open connection`` -> ``Foxglove WebSocket``) and import
``docs/foxglove/formation_layout.json`` (``Layouts`` -> ``Import from file``). Live: every
formation topic of the domain is re-served as it is (ros2msg schema, CDR bytes), plus the 3-D
scene ``/view/scene``, ``/view/transforms`` and the metrics ``/view/metrics``
(:mod:`formation_bringup.view`). With a BAG: the same channels from the bag, with the app's
playback controls (play, pause, speed, seek). See docs/view.md.

The server binds to loopback unless ``--host`` says otherwise (a warning for a non-loopback
address: anyone on that network can watch); ``--tls-cert/--tls-key`` serve ``wss://``.
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import signal
import sys
import threading
from pathlib import Path

from formation_bringup.view import DEFAULT_PORT  # the package's __init__ only: no SDK import for --help


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("view", help="Foxglove WebSocket view of a running swarm (or of a recorded bag)")
    add_arguments(p)
    p.set_defaults(func=run)


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be in 0..65535 (0 = any free port), got {value}")
    return value


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", nargs="?", default=None, help="serve this recorded bag instead of a live domain")
    p.add_argument("--domain", type=int, default=None, help="ROS_DOMAIN_ID to join (default: $ROS_DOMAIN_ID or 0)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=_port, default=DEFAULT_PORT, help=f"TCP port (default {DEFAULT_PORT}; 0 = any free)")
    p.add_argument("--tls-cert", metavar="PEM", default=None, help="certificate: serve wss:// (with --tls-key)")
    p.add_argument("--tls-key", metavar="PEM", default=None, help="PKCS#8 private key of --tls-cert")
    p.add_argument("--trail", type=float, default=5.0, metavar="S", help="trail length in the scene [s] (default 5)")
    p.add_argument(
        "--max-frame-rate",
        type=float,
        default=30.0,
        metavar="HZ",
        help="live: at most this many scene/metrics messages per wall second (default 30; 0 = every step)",
    )
    p.add_argument(
        "--backlog",
        type=int,
        default=1024,
        metavar="N",
        help="messages queued per client; a slower client loses the oldest (default 1024)",
    )
    p.add_argument(
        "--no-topics-warning",
        type=float,
        default=10.0,
        metavar="S",
        help="live: say so when no formation topic has appeared after S seconds (default 10), then every 30 s",
    )
    p.add_argument("--write-layout", metavar="FILE", default=None, help="write the Foxglove layout JSON and exit")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds (testing)")


def _read_pem(path: str | None, option: str) -> bytes | None:
    if path is None:
        return None
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise ValueError(f"{option}: cannot read {path}: {exc.strerror}") from None
    if b"-----BEGIN" not in data:
        raise ValueError(f"{option}: {path} is not a PEM file")
    return data


def _warn_host(host: str) -> None:
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = host == "localhost"
    if not loopback:
        print(
            f"formation view: warning: --host {host} accepts connections from other machines: anyone who can reach "
            "this port can watch the swarm (use --tls-cert/--tls-key, or keep the default 127.0.0.1)",
            file=sys.stderr,
            flush=True,
        )


def run(args: argparse.Namespace) -> int:
    from formation_bringup.bag_reader import BagError
    from formation_bringup.view.channels import ViewError, ViewServer

    if args.write_layout:
        from formation_bringup.view.layout import write_layout

        write_layout(args.write_layout)
        print(f"formation view: layout written to {args.write_layout}")
        return 0
    if (args.tls_cert is None) != (args.tls_key is None):
        raise ValueError("--tls-cert/--tls-key: give both (the certificate and its private key) or neither")
    if args.trail < 0:
        raise ValueError(f"--trail: must be >= 0, got {args.trail}")
    if args.max_frame_rate < 0:
        raise ValueError(f"--max-frame-rate: must be >= 0 (0 = every step), got {args.max_frame_rate}")
    if args.no_topics_warning <= 0:
        raise ValueError(f"--no-topics-warning: must be > 0, got {args.no_topics_warning}")
    if args.backlog < 1:
        raise ValueError(f"--backlog: must be >= 1, got {args.backlog}")
    cert, key = _read_pem(args.tls_cert, "--tls-cert"), _read_pem(args.tls_key, "--tls-key")
    _warn_host(args.host)
    stop: dict = {"why": None}
    signal.signal(signal.SIGINT, lambda s, f: stop.update(why="SIGINT"))
    signal.signal(signal.SIGTERM, lambda s, f: stop.update(why="SIGTERM"))
    if args.duration is not None:
        timer = threading.Timer(args.duration, lambda: stop.update(why="duration"))
        timer.daemon = True
        timer.start()
    common = {"tls_cert": cert, "tls_key": key, "backlog": args.backlog}
    try:
        if args.bag is not None:
            return _serve_bag(args, stop, common)
        domain = args.domain if args.domain is not None else int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
        if not 0 <= domain <= 232:
            raise ValueError(f"--domain: a ROS domain id is 0..232, got {domain}")
        view = ViewServer(args.host, args.port, max_frame_rate=args.max_frame_rate, **common)
    except (ViewError, BagError) as exc:
        print(f"formation view: error: {exc}", file=sys.stderr)
        return 2
    from formation_bringup.isolation import isolate_this_process
    from formation_bringup.view.ros_source import serve_live

    isolate_this_process(domain)  # before rclpy.init: as the launcher's runs, loopback UDP, no shared memory
    print(f"formation view: serving ROS_DOMAIN_ID={domain} at {view.address}", file=sys.stderr, flush=True)
    try:
        serve_live(view, domain, stop, trail_seconds=args.trail, no_topics_warning=args.no_topics_warning)
    finally:
        _report(view)
        view.stop()
    return 0


def _serve_bag(args: argparse.Namespace, stop: dict, common: dict) -> int:
    import time

    from formation_bringup.view.bag_source import BagPlayer, load_bag
    from formation_bringup.view.channels import ViewServer

    messages, types, definitions = load_bag(
        args.bag, warn=lambda text: print(f"formation view: warning: {text}", file=sys.stderr, flush=True)
    )
    player = BagPlayer(messages, types, trail_seconds=args.trail)
    view = ViewServer(
        args.host,
        args.port,
        playback_range=(player.start, player.end),
        on_playback=player.on_playback,
        definitions=definitions,
        **common,
    )
    thread = threading.Thread(target=player.run, args=(view,), name="bag-player", daemon=True)
    thread.start()
    span = (player.end - player.start) * 1e-9
    print(
        f"formation view: serving {args.bag} ({len(messages)} messages on {len(types)} topics, {span:.1f} s) at "
        f"{view.address}; paused at the start: press play in Foxglove",
        file=sys.stderr,
        flush=True,
    )
    try:
        while stop["why"] is None:
            time.sleep(0.1)
            if not thread.is_alive():
                print("formation view: error: the bag player stopped (see above)", file=sys.stderr, flush=True)
                return 1
    finally:
        player.stop()
        thread.join(timeout=5)
        _report(view)
        view.stop()
    return 0


def _report(view) -> None:
    s = view.stats
    print(
        f"formation view: served {s.forwarded} messages on {len(s.topics)} topics and {s.frames} scene frames "
        f"({s.frames_skipped} skipped by --max-frame-rate); slow-client episodes (oldest messages dropped): "
        f"{view.slow.episodes}",
        file=sys.stderr,
        flush=True,
    )
