"""``agent_host``: several UAVs of the formation in one process (``formation launch --agents-per-process K``).

Runs one :class:`agent_node.node.AgentNode` per id given with ``--agents`` — node ``agent`` in
namespace ``/uav<id>``, the same parameters, topics and QoS as ``python -m agent_node.node`` —
in one executor, with one :class:`agent_node.shared_inputs.SharedInputs` for the process: each
input topic is subscribed and each message converted once for all local agents, and the local
agents' own states are passed in-process. The ``--ros-args`` parameters (scenario, method,
mode, plant, use_sim_time, ...) apply to every agent of the process; namespace and ``agent_id``
are set per agent.

Usage::

    python -m agent_node.host --agents 1-3,7 --ros-args -p scenario:=S.yaml -p mode:=realtime
"""

from __future__ import annotations

import argparse
import sys

from rclpy.utilities import remove_ros_args

from agent_node.shared_inputs import STEPPING, TIMERS, SharedInputs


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


def agent_cli_args(agent_id: int) -> list[str]:
    """The per-agent part of a standalone agent's command line: its namespace and id."""
    return ["--ros-args", "-r", f"__ns:=/uav{agent_id}", "-p", f"agent_id:={agent_id}"]


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="agent_host", description=__doc__.split("\n\n")[0])
    ap.add_argument("--agents", type=parse_ids, required=True, metavar="IDS", help="agent ids, e.g. 1-3,7")
    ap.add_argument(
        "--timers",
        choices=TIMERS,
        default="shared",
        help="shared (default): one timer ticks the local agents; per-agent: one timer each",
    )
    ap.add_argument(
        "--stepping",
        choices=STEPPING,
        default="together",
        help="real time, shared timer: together (default): agents with the same law and step in one vectorised "
        "call; in-turn: one after the other",
    )
    return ap


def main(args: list[str] | None = None) -> int:
    from formation_ros.run import spin_nodes

    from agent_node.node import AgentNode

    argv = list(sys.argv if args is None else args)
    opts = build_parser().parse_args(remove_ros_args(argv)[1:])
    ids: list[int] = opts.agents

    inputs = SharedInputs(ids, timers=opts.timers, stepping=opts.stepping)

    def build() -> list[AgentNode]:
        return [AgentNode(inputs, cli_args=agent_cli_args(i)) for i in ids]

    return spin_nodes(build, f"agent_host [{format_ids(ids)}]", argv, quiet=inputs.is_quiet)


if __name__ == "__main__":
    sys.exit(main())
