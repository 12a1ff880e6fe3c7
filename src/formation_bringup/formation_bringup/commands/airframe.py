"""``formation airframe``: the bridge's point-mass airframe from a JSBSim aircraft.

``formation airframe identify --aircraft c172x -o scenarios/airframes/c172x.yaml`` flies
JSBSim's own trims (level, climbs, descents, steady turns) at one altitude, fits the
point-mass model the MAVLink bridge inverts (paper eqs. 1-2: mass, wing area, lift slope,
zero-lift coefficient, CD0, induced-drag factor, thrust) and the limits a scenario should use
(stall speed, v_min = 1.3 x stall, v_max, sustained load factor -> u_max), prints the fit and
its residuals, and writes the airframe file (``mavlink_bridge.airframe_id``).

``formation airframe check AIRFRAME.yaml --aircraft c172x`` warns (exit 1) when an airframe
file's mass or wing area is far (> 20 %) from the JSBSim aircraft's.

Equations are those of "Affine Formation Maneuver Control for Multi-Agent Based on Optimal
Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0.0 or value != value or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return value


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "airframe",
        help="identify the bridge's airframe from a JSBSim aircraft, or check an airframe file against one",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    ident = actions.add_parser(
        "identify",
        help="fly JSBSim trims and fit the point-mass airframe (prints residuals, writes YAML)",
        description="Fly JSBSim's trims of AIRCRAFT at one altitude and fit the point-mass airframe "
        "the MAVLink bridge inverts (paper eqs. 1-2) and the scenario limits; print the fit and its "
        "residuals; write the airframe file with -o.",
    )
    ident.add_argument("--aircraft", required=True, help="JSBSim aircraft name (e.g. c172x, J3Cub)")
    ident.add_argument("-o", "--output", help="airframe YAML file to write (default: print only)")
    ident.add_argument(
        "--altitude",
        type=float,
        default=None,
        help="identification altitude [m AMSL] (default 300: where vehicles fly)",
    )
    ident.add_argument("--points", type=int, default=None, help="grid speeds from v_min to v_max (default 8; 3..40)")
    ident.add_argument(
        "--cruise-speed",
        type=_positive,
        default=None,
        help="speed the limits refer to [m/s] (default: the level speed at 75 %% of the thrust available)",
    )
    ident.add_argument(
        "--bank-max-deg",
        type=_positive,
        default=None,
        help="the airframe's bank limit [deg] (default 45, ArduPlane's); u_max respects it",
    )
    ident.set_defaults(func=run_identify)
    check = actions.add_parser(
        "check",
        help="warn when an airframe file's mass or wing area is far from a JSBSim aircraft's",
        description="Compare an airframe YAML file with a JSBSim aircraft: warn (exit 1) when its mass or "
        "wing area is more than 20 %% off.",
    )
    check.add_argument("airframe", help="airframe YAML file")
    check.add_argument("--aircraft", required=True, help="JSBSim aircraft name")
    check.set_defaults(func=run_check)


def _import():
    try:
        from mavlink_bridge import airframe_id
    except ImportError as exc:
        print(
            f"formation airframe: mavlink_bridge is not importable ({exc}); run bash ros2_ws/setup.sh "
            "and source ros2_ws/activate.sh",
            file=sys.stderr,
        )
        return None
    return airframe_id


def _command(args: argparse.Namespace) -> str:
    """The command line that reproduces ``args`` (written into the file's header)."""
    parts = ["formation", "airframe", "identify", "--aircraft", args.aircraft]
    if args.output:
        parts += ["-o", args.output]
    if args.altitude is not None:
        parts += ["--altitude", f"{args.altitude:g}"]
    if args.points is not None:
        parts += ["--points", str(args.points)]
    if args.cruise_speed is not None:
        parts += ["--cruise-speed", f"{args.cruise_speed:g}"]
    if args.bank_max_deg is not None:
        parts += ["--bank-max-deg", f"{args.bank_max_deg:g}"]
    return shlex.join(parts)


def run_identify(args: argparse.Namespace) -> int:
    airframe_id = _import()
    if airframe_id is None:
        return 2
    kwargs = {}
    if args.points is not None:
        kwargs["points"] = args.points
    if args.cruise_speed is not None:
        kwargs["cruise_speed"] = args.cruise_speed
    if args.bank_max_deg is not None:
        kwargs["bank_max"] = math.radians(args.bank_max_deg)
    altitude = airframe_id.DEFAULT_ALTITUDE if args.altitude is None else args.altitude
    result = airframe_id.identify(args.aircraft, altitude, **kwargs)  # ValueErrors: cli.main -> exit 2
    print(airframe_id.summary(result))
    if args.output:
        path = airframe_id.write_yaml(result, args.output, _command(args))
        print(f"\nwrote {path}")
    return 0


def run_check(args: argparse.Namespace) -> int:
    airframe_id = _import()
    if airframe_id is None:
        return 2
    from formation_core.flight import Airframe

    airframe = Airframe.from_yaml(args.airframe)
    warnings = airframe_id.check_airframe_matches(airframe, args.aircraft)
    for w in warnings:
        print(f"formation airframe check: warning: {w}", file=sys.stderr)
    if not warnings:
        print(f"{args.airframe}: mass and wing area match the JSBSim {args.aircraft} (within 20 %)")
    return 1 if warnings else 0
