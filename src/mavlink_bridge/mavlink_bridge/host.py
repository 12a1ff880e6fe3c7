"""``bridge_host``: the MAVLink bridges of several UAVs in one process.

Runs one :class:`mavlink_bridge.node.BridgeNode` per id given with ``--agents`` — node
``bridge`` in namespace ``/uav<id>``, the same parameters, topics, QoS and MAVLink behaviour as
``python -m mavlink_bridge.node`` — in one executor (each bridge keeps its own MAVLink I/O
thread). Bridge ``i`` talks to ``udpout:ADDRESS:(PORT_BASE + i)``; the ``--ros-args``
parameters (airframe, rate, limits, signing_key, ...) apply to every bridge of the process.
In real time the host hears the swarm's clock start once, for all its bridges
(:mod:`mavlink_bridge.clock_start`), so its aircraft leave their start points together.
``formation launch --plant mavlink`` starts its bridges this way, so 7 aircraft cost one
interpreter, not seven; the host claims the CPU share of as many processes
(:func:`formation_core.priority.claim_shares`), so that on a contended machine its bridges are
not served as one process among a dozen::

    python -m mavlink_bridge.host --agents 1-7 --port-base 14550 --ros-args -p rate:=20.0
"""

from __future__ import annotations

import argparse
import sys

from formation_core.priority import claim_shares
from formation_ros.ids import format_ids, parse_ids, uav_cli_args
from rclpy.utilities import remove_ros_args


def _port_base(text: str) -> int:
    value = int(text)
    if not 0 < value < 65535:
        raise argparse.ArgumentTypeError(f"must be in 1..65534, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="bridge_host", description=__doc__.split("\n\n")[0])
    ap.add_argument("--agents", type=parse_ids, required=True, metavar="IDS", help="UAV ids, e.g. 1-7")
    ap.add_argument(
        "--port-base", type=_port_base, default=14550, help="bridge i sends to PORT_BASE + i (default 14550)"
    )
    ap.add_argument("--address", default="127.0.0.1", help="the vehicles' host (default 127.0.0.1)")
    return ap


def connection_args(opts: argparse.Namespace, agent_id: int) -> list[str]:
    """Per-bridge arguments: namespace, id and the vehicle's UDP address."""
    port = opts.port_base + agent_id
    if port > 65535:
        raise ValueError(f"--port-base {opts.port_base}: uav{agent_id}'s port {port} is above 65535")
    return [*uav_cli_args(agent_id), "-p", f"connection:=udpout:{opts.address}:{port}"]


def main(args: list[str] | None = None) -> int:
    from formation_ros.run import spin_nodes

    from mavlink_bridge.clock_start import ClockStart
    from mavlink_bridge.node import BridgeNode

    argv = list(sys.argv if args is None else args)
    opts = build_parser().parse_args(remove_ros_args(argv)[1:])
    name = f"bridge_host [{format_ids(opts.agents)}]"
    why = claim_shares(len(opts.agents), name)  # the CPU share of as many bridge processes
    if why is not None:
        print(why, flush=True)

    def build() -> list[BridgeNode]:
        nodes = [BridgeNode(clock_subscription=False, cli_args=connection_args(opts, i)) for i in opts.agents]
        if nodes[0].hears_clock_start:  # one subscription releases every aircraft of the host at once
            nodes[0].clock_start = ClockStart(nodes[0], [node.on_clock_start for node in nodes])
        return nodes

    return spin_nodes(build, name, argv)


if __name__ == "__main__":
    sys.exit(main())
