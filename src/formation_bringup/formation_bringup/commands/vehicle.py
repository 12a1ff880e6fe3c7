"""``formation vehicle``: a point-mass fixed-wing MAVLink 2 vehicle (eqs. 1-2) for the MAVLink bridge.

The options are those of ``python -m mavlink_bridge.vehicle`` (one definition,
:func:`mavlink_bridge.vehicle.add_arguments`), e.g.::

    formation vehicle --sysid 1 --listen udp:127.0.0.1:14551 --initial 0,0,100,40,90deg

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

import argparse
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    description = "Point-mass fixed-wing MAVLink 2 vehicle (paper eqs. 1-2), ArduPilot Plane style, on UDP."
    try:
        from mavlink_bridge.vehicle import add_arguments
    except ImportError as exc:  # keep `formation --help` working without the package
        p = sub.add_parser("vehicle", help="simulated fixed-wing MAVLink vehicle (needs mavlink_bridge)")
        p.set_defaults(func=lambda _args, _exc=exc: _missing(_exc))
        return
    p = sub.add_parser("vehicle", help="simulated fixed-wing MAVLink vehicle", description=description)
    add_arguments(p)
    p.set_defaults(func=run)


def _missing(exc: ImportError) -> int:
    print(
        f"formation vehicle: mavlink_bridge is not importable ({exc}); run bash ros2_ws/setup.sh "
        "and source ros2_ws/activate.sh",
        file=sys.stderr,
    )
    return 2


def run(args: argparse.Namespace) -> int:
    from mavlink_bridge.vehicle import run as run_vehicle

    return run_vehicle(args)
