"""``agent_host``: several UAVs of the formation in one process (``formation launch --agents-per-process K``).

Runs one :class:`agent_node.node.AgentNode` per id given with ``--agents`` — node ``agent`` in
namespace ``/uav<id>``, the same parameters, topics and QoS as ``python -m agent_node.node`` —
in one executor, with one :class:`agent_node.shared_inputs.SharedInputs` for the process: each
input topic is subscribed and each message converted once for all local agents, and the local
agents' own states are passed in-process. The ``--ros-args`` parameters (scenario, method,
mode, plant, use_sim_time, ...) apply to every agent of the process; namespace and ``agent_id``
are set per agent. The host claims the CPU share of as many processes
(:func:`formation_core.priority.claim_shares`): on a contended machine K agents in one process
would otherwise get what one agent process gets.

Usage::

    python -m agent_node.host --agents 1-3,7 [--aggregate-states] --ros-args -p scenario:=S.yaml -p mode:=realtime
"""

from __future__ import annotations

import argparse
import sys

from formation_core.priority import claim_shares
from formation_ros.ids import format_ids, parse_ids
from formation_ros.ids import uav_cli_args as agent_cli_args
from rclpy.utilities import remove_ros_args

from agent_node.shared_inputs import STEPPING, TIMERS, SharedInputs

__all__ = ["agent_cli_args", "build_parser", "format_ids", "main", "parse_ids"]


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
    ap.add_argument(
        "--aggregate-states",
        action="store_true",
        help="real time: also publish the local agents' states of each tick as one /formation/agent_states "
        "message, and read the other processes' agents from theirs instead of every /uav<j>/state",
    )
    return ap


def main(args: list[str] | None = None) -> int:
    from formation_ros.run import spin_nodes

    from agent_node.node import AgentNode

    argv = list(sys.argv if args is None else args)
    opts = build_parser().parse_args(remove_ros_args(argv)[1:])
    ids: list[int] = opts.agents

    name = f"agent_host [{format_ids(ids)}]"
    why = claim_shares(len(ids), name)  # the CPU share of as many agent processes
    if why is not None:
        print(why, flush=True)
    inputs = SharedInputs(ids, timers=opts.timers, stepping=opts.stepping, aggregate=opts.aggregate_states)

    def build() -> list[AgentNode]:
        return [AgentNode(inputs, cli_args=agent_cli_args(i)) for i in ids]

    return spin_nodes(build, name, argv, quiet=inputs.is_quiet)


if __name__ == "__main__":
    sys.exit(main())
