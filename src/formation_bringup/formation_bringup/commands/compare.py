"""``formation compare``: the paper's contrast test (section 5.4, Table 1, Fig. 10).

Flies the same scenario with the affine-based maneuvering baseline and the proposed
method, writes each one's outputs (as ``formation simulate``) under ``DIR/<method>/``,
the trajectory errors of both on one axis in ``DIR/compare.png`` (Fig. 10b) and the
evaluation table in ``DIR/table.md`` (Table 1, with the paper's values for reference).
Default DIR: ``runs/<scenario-name>-compare``.

The paper's "Speed" column is the wall time of its MATLAB runs; ours is the wall time
of the batch simulator, so only the ratio between the methods is comparable.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Mapping, Sequence
from typing import Any

from formation_bringup.commands.simulate import default_out_dir, plain_doc, run_scenario

COMPARE_METHODS: tuple[str, ...] = ("affine", "proposed")

# Table 1 of the paper (mean values): "Speed (s)" and "Track Accuracy (%)".
PAPER_TABLE1: dict[str, dict[str, float]] = {
    "affine": {"wall_time_s": 40.0, "track_accuracy_pct": 67.34},
    "proposed": {"wall_time_s": 450.0, "track_accuracy_pct": 89.51},
}

#: The scenario Table 1 of the paper was measured on (section 5.4); other scenarios get no paper columns.
PAPER_TABLE1_SCENARIO = "contrast"

# (header, row key, format) of the markdown table
TABLE_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("method", "method", "{}"),
    ("wall time [s]", "wall_time_s", "{:.3f}"),
    ("track accuracy [%]", "track_accuracy_pct", "{:.2f}"),
    ("RMS error [m]", "rms_tracking_error_m", "{:.3f}"),
    ("collisions", "collisions", "{:d}"),
    ("min distance [m]", "min_interagent_distance_m", "{:.3f}"),
    ("min clearance [m]", "min_obstacle_clearance_m", "{:.3f}"),
    ("paper wall time [s]", "paper_wall_time_s", "{:g}"),
    ("paper track accuracy [%]", "paper_track_accuracy_pct", "{:.2f}"),
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="fly a scenario with both methods; write Table 1 and the Fig. 10b error comparison",
        description=plain_doc(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", metavar="SCENARIO", help="scenario YAML file (docs/scenarios.md)")
    p.add_argument("--out", metavar="DIR", default=None, help="output directory (default runs/<scenario>-compare)")
    p.add_argument("--no-figures", action="store_true", help="skip the per-method figures (compare.png is kept)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def table_row(method: str, metrics: Mapping[str, Any]) -> dict[str, Any]:
    """A :func:`format_table` row: the run's metrics plus the paper's Table 1 values for ``method``."""
    paper = PAPER_TABLE1.get(method, {})
    row = {"method": method, **{key: metrics.get(key) for _, key, _ in TABLE_COLUMNS if key in metrics}}
    row["paper_wall_time_s"] = paper.get("wall_time_s")
    row["paper_track_accuracy_pct"] = paper.get("track_accuracy_pct")
    return row


def _cell(value: Any, fmt: str) -> str:
    if value is None:
        return "-"
    try:
        return fmt.format(value)
    except (TypeError, ValueError):
        return str(value)


def table_columns(scenario_name: str) -> tuple[tuple[str, str, str], ...]:
    """:data:`TABLE_COLUMNS`, without the paper's columns unless the scenario is the contrast test
    (the paper's Table 1 values belong to that experiment only)."""
    if scenario_name == PAPER_TABLE1_SCENARIO:
        return TABLE_COLUMNS
    return tuple(c for c in TABLE_COLUMNS if not c[1].startswith("paper_"))


def format_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[tuple[str, str, str]] = TABLE_COLUMNS) -> str:
    """Markdown table in the layout of the paper's Table 1 (columns :data:`TABLE_COLUMNS`).

    Each row maps column keys (``method``, ``wall_time_s``, ``track_accuracy_pct``,
    ``rms_tracking_error_m``, ``collisions``, ``min_interagent_distance_m``,
    ``min_obstacle_clearance_m``, ``paper_wall_time_s``, ``paper_track_accuracy_pct``) to
    values; missing or None values print as ``-``.  Use :func:`table_row` to build rows
    from a metrics dict.
    """
    header = "| " + " | ".join(h for h, _, _ in columns) + " |"
    rule = "|" + "|".join("---" if k == "method" else "---:" for _, k, _ in columns) + "|"
    body = ["| " + " | ".join(_cell(row.get(k), fmt) for _, k, fmt in columns) + " |" for row in rows]
    return "\n".join([header, rule, *body]) + "\n"


def run(args: argparse.Namespace) -> int:
    from formation_core.figures import compare_figure
    from formation_core.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    out_dir = args.out if args.out is not None else default_out_dir(scenario.name, "compare")
    os.makedirs(out_dir, exist_ok=True)
    records: dict[str, Any] = {}
    rows: list[dict[str, Any]] = []
    for method in COMPARE_METHODS:
        result = run_scenario(
            scenario, method, os.path.join(out_dir, method), figures=not args.no_figures, quiet=args.quiet
        )
        records[method] = result.record
        rows.append(table_row(method, result.metrics))
    fig = compare_figure(records)
    fig.savefig(os.path.join(out_dir, "compare.png"), dpi=120)
    columns = table_columns(scenario.name)
    table = format_table(rows, columns)
    note = f"Scenario `{scenario.name}`, {scenario.num_agents} agents, {scenario.duration:g} s simulated."
    if columns is TABLE_COLUMNS:
        note += " Paper columns: Table 1 of the paper (MATLAB wall time, not comparable in absolute terms)."
    note += "\n"
    with open(os.path.join(out_dir, "table.md"), "w", encoding="utf-8") as handle:
        handle.write(table + "\n" + note)
    print(table, end="")
    print(f"wrote {out_dir}/ (affine/, proposed/, compare.png, table.md)")
    return 0
