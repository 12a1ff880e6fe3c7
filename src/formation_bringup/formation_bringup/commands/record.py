"""``formation record``: record the formation topics into a rosbag2 bag, or repair a killed one.

    formation record -o BAG [--topics T ...] [--storage mcap|sqlite3] [--duration S]
    formation record --repair BAG

See :mod:`formation_bringup.recorder` for what is recorded and how (the recorder flushes every
0.2 s, so a killed recorder loses at most that much). ``--repair`` rewrites a bag whose recorder
was killed (no ``metadata.yaml``, no MCAP summary) into a complete one, keeping the damaged
storage file as ``<file>.damaged``.
"""

from __future__ import annotations

import argparse
import sys

from formation_bringup.isolation import add_domain_option, isolate_this_process
from formation_bringup.recorder import add_arguments


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "record",
        help="record the formation topics into a rosbag2 bag (MCAP or SQLite 3)",
        description="Record a running swarm's topics. The swarm runs on its own ROS domain (`formation launch` "
        "prints it): pass --domain N or export ROS_DOMAIN_ID=N first.",
    )
    add_arguments(p)
    add_domain_option(p, "record from")
    p.add_argument(
        "--repair",
        metavar="BAG",
        default=None,
        help="instead of recording: rebuild metadata.yaml / the MCAP summary of a bag whose recorder was killed",
    )
    p.add_argument("--no-backup", action="store_true", help="with --repair: do not keep <file>.damaged")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from formation_bringup.bag_reader import BagError, repair_bag

    if args.repair:
        try:
            report = repair_bag(args.repair, keep_damaged=not args.no_backup)
        except BagError as exc:
            print(f"formation record: error: {exc}", file=sys.stderr)
            return 2
        if not report.repaired:
            print(f"{report.path}: {report.note}: {report.messages} messages on {report.topics} topics, nothing to do")
            return 0
        kept = f"; damaged file kept as {report.backup.name}" if report.backup else ""
        note = f" ({report.note})" if report.note else ""
        print(
            f"{report.path}: repaired ({report.storage}): {report.messages} messages on {report.topics} topics{note}"
            f"{kept}"
        )
        return 0
    from formation_bringup.recorder import record

    isolate_this_process(args.domain)  # before rclpy.init: the domain, loopback UDP, no shared memory
    try:
        return record(args)
    except BagError as exc:
        print(f"formation record: error: {exc}", file=sys.stderr)
        return 2
