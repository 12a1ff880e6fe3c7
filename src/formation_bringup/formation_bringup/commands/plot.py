"""``formation plot``: one figure of a flight, from a bag or a run directory.

    formation plot BAG|RUN_DIR --figure NAME [--out FILE] [--dpi N]

NAME is one of :data:`formation_core.figures.FIGURES` (``paths``: trajectories with obstacles
and formation snapshots; ``velocities``; ``velocity_error``; ``tracking_error``;
``min_distance``; ``acceleration``; ``speed_scale``) or an alias (``trajectories`` = paths,
``errors`` = tracking_error). The figure is the one ``formation simulate`` / ``launch`` /
``analyze`` write, built by the same code from the same FlightRecord.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ALIASES = {"trajectories": "paths", "trajectory": "paths", "errors": "tracking_error", "distance": "min_distance"}


#: formation_core.figures.FIGURES' names, written out: the parser must not import matplotlib
#: (every `formation` command builds every subcommand's parser; test_cli_usage keeps them equal)
FIGURE_NAMES = (
    "paths", "velocities", "velocity_error", "tracking_error", "min_distance", "acceleration", "speed_scale",
)  # fmt: skip


def figure_names() -> list[str]:
    return [*FIGURE_NAMES, *ALIASES]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="draw one figure of a flight (bag or run directory)")
    p.add_argument("source", help="bag directory / .mcap / .db3, run directory or trajectory.npz")
    p.add_argument("--figure", required=True, metavar="NAME", help="figure name: " + ", ".join(figure_names()))
    p.add_argument(
        "--out", default=None, metavar="FILE", help="image file (default <NAME>.png; the suffix picks the format)"
    )
    p.add_argument("--dpi", type=int, default=120, help="resolution (default 120)")
    p.add_argument(
        "--mode", choices=("lockstep", "realtime"), default=None, help="bag time mode (default: from the bag)"
    )
    p.set_defaults(func=run)


def resolve(name: str) -> str:
    from formation_core.figures import FIGURES

    name = ALIASES.get(name, name)
    if name not in FIGURES:
        raise ValueError(f"--figure: unknown name {name!r}; known: {', '.join(figure_names())}")
    return name


def render(record, name: str):
    """The matplotlib Figure ``name`` of ``record`` (alias names accepted)."""
    from formation_core.figures import make_figure

    return make_figure(resolve(name), record)


def run(args: argparse.Namespace) -> int:
    from formation_bringup.bag_reader import BagError, load_flight

    name = resolve(args.figure)
    try:
        record = load_flight(args.source, mode=args.mode)
    except BagError as exc:
        print(f"formation plot: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out or f"{name}.png")
    out.parent.mkdir(parents=True, exist_ok=True)
    render(record, name).savefig(out, dpi=args.dpi)
    print(f"formation plot: {name} of {args.source} ({record.t.size} samples) -> {out}")
    return 0
