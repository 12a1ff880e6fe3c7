"""Sets of UAV ids on a command line, and the per-UAV part of a node's arguments.

Processes that host several UAVs' nodes (``agent_node.host``, ``mavlink_bridge.host``) take
their ids as ``--agents 1-3,7`` and give every node its namespace ``/uav<id>`` and id.
"""

from __future__ import annotations

import argparse


def parse_ids(text: str) -> list[int]:
    """``"1-3,7"`` -> ``[1, 2, 3, 7]`` (1-based ids, ranges inclusive, no duplicates)."""
    ids: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        first, sep, last = part.partition("-")
        try:
            lo, hi = int(first), int(last) if sep else int(first)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected ids like 1-3,7, got {text!r}") from None
        if lo < 1 or hi < lo:
            raise argparse.ArgumentTypeError(f"bad id range {part!r} (ids are 1-based, ranges ascending)")
        ids.extend(range(lo, hi + 1))
    if not ids or len(set(ids)) != len(ids):
        raise argparse.ArgumentTypeError(f"need at least one id and no duplicates, got {text!r}")
    return ids


def format_ids(ids: list[int]) -> str:
    """Inverse of :func:`parse_ids` for a sorted list: ``[1, 2, 3, 7]`` -> ``"1-3,7"``."""
    parts: list[str] = []
    start = prev = None
    for i in [*sorted(ids), None]:
        if start is not None and (i is None or i != prev + 1):
            parts.append(str(start) if start == prev else f"{start}-{prev}")
            start = None
        if i is not None and start is None:
            start = i
        prev = i
    return ",".join(parts)


def uav_cli_args(agent_id: int) -> list[str]:
    """The per-UAV part of a node's command line: namespace ``/uav<id>`` and parameter ``agent_id``."""
    return ["--ros-args", "-r", f"__ns:=/uav{agent_id}", "-p", f"agent_id:={agent_id}"]
