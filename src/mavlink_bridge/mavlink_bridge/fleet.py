"""``python -m mavlink_bridge.fleet``: several simulated fixed-wing MAVLink vehicles in one process.

Every ``--vehicle`` is one aircraft, given by the options of ``formation vehicle`` in one
quoted string; each gets its own UDP port, system id, model and clocks
(:class:`mavlink_bridge.vehicle.VehicleServer`), served from one loop
(:func:`mavlink_bridge.vehicle.run_fleet`). On the wire nothing differs from one process per
vehicle; on a small machine the swarm's simulated aircraft then cost one Python interpreter
instead of one each (``formation launch --plant mavlink`` starts its vehicles this way)::

    python -m mavlink_bridge.fleet \\
        --vehicle "--sysid 1 --listen udp:127.0.0.1:14551 --initial 0,0,300,40,0" \\
        --vehicle "--sysid 2 --listen udp:127.0.0.1:14552 --initial 0,30,300,40,0"

A vehicle whose options are invalid stops the fleet before any starts, naming the vehicle.
"""

from __future__ import annotations

import argparse
import shlex
import signal
import sys
from collections.abc import Sequence

from mavlink_bridge.vehicle import VehicleServer, build_parser, claim_priority, requested_nice, run_fleet


class _VehicleOptionsError(Exception):
    pass


class _RaisingParser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse would print the usage and exit
        raise _VehicleOptionsError(message)


def parse_vehicle(text: str) -> argparse.Namespace:
    """One ``--vehicle`` string -> the vehicle's parsed options (argparse errors as exceptions)."""
    parser = build_parser(prog="--vehicle")
    parser.__class__ = _RaisingParser
    return parser.parse_args(shlex.split(text))


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mavlink_bridge.fleet", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--vehicle",
        action="append",
        required=True,
        metavar="OPTIONS",
        help="one vehicle's `formation vehicle` options, quoted (repeatable)",
    )
    args = ap.parse_args(argv)
    servers: list[VehicleServer] = []
    nices: list[int | None] = []  # what each vehicle asks for (vehicle.requested_nice)
    for k, text in enumerate(args.vehicle, start=1):
        try:
            options = parse_vehicle(text)
            nices.append(requested_nice(options))
            if nices[-1] != nices[0]:  # one process has one priority
                raise _VehicleOptionsError(
                    f"asks for nice {nices[-1]}, vehicle 1 for {nices[0]}: one fleet, one priority"
                )
            servers.append(VehicleServer(options))
        except (_VehicleOptionsError, ValueError, OSError) as exc:
            print(f"fleet: error: vehicle {k} ({text!r}): {exc}", file=sys.stderr)
            for server in servers:
                server.sock.close()
            return 2
    ids = [server.sysid for server in servers]
    if len(set(ids)) != len(ids):
        print(f"fleet: error: duplicate system ids {sorted(ids)}", file=sys.stderr)
        return 2

    def stop(*_: object) -> None:
        for server in servers:
            server.stop()

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    claim_priority(nices[0])  # the fleet's vehicles share one process, and asked for one priority
    return run_fleet(servers)


if __name__ == "__main__":
    sys.exit(main())
