"""``formation``: the project's one user-facing command.

Each subcommand lives in its own module with ``add_parser(subparsers)`` and ``run(args)``;
this file only wires them together, so ``formation --help`` lists everything.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

# modules in formation_bringup.commands, one per subcommand, in --help order
SUBCOMMANDS: tuple[str, ...] = (
    "info",
    "simulate",
    "compare",
    "sweep",
    "tune",
    "launch",
    "keys",
    "obstacle",
    "vehicle",
    "airframe",
    "record",
    "analyze",
    "plot",
    "animate",
    "play",
    "introspect",
    "view",
)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The ``formation`` parser with every subcommand, or with subcommand ``only`` alone: each
    subcommand module imports what its parser needs (numpy, scipy, rclpy, ...), and a command
    run pays only for its own (``formation launch`` does not import matplotlib)."""
    parser = argparse.ArgumentParser(
        prog="formation",
        description="Affine formation maneuver stack for fixed-wing UAV swarms (ROS 2 Jazzy).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in SUBCOMMANDS if only is None else (only,):
        mod = importlib.import_module(f"formation_bringup.commands.{module}")
        mod.add_parser(sub)
    return parser


def parse(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> argparse.Namespace:
    """``parser.parse_args``, but an unknown option after a subcommand (``launch X --mdoe``) is
    reported with that subcommand's usage, not the top-level one (exit status 2)."""
    args, unknown = parser.parse_known_args(argv)
    if unknown:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        sub.choices[args.command].error(f"unrecognized arguments: {' '.join(unknown)}")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv[0] if argv and argv[0] in SUBCOMMANDS else None)
    args = parse(parser, argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except ValueError as exc:  # formation_core errors are ValueErrors naming the field
        print(f"formation {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
