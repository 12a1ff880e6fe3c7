"""Write a flight's report: metrics.json, trajectory.npz and figures, and print the metrics table.

``formation simulate``, ``formation launch`` and ``formation analyze`` all report through here,
so a batch run, a distributed run and a bag give identical files.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from formation_core.metrics import compute_metrics, metrics_json
from formation_core.result import FlightRecord


def metrics_with_context(record: FlightRecord, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    metrics = compute_metrics(record)
    metrics.update(
        {
            "scenario": record.meta.get("scenario"),
            "method": record.meta.get("method"),
            "agents": record.num_agents,
        }
    )
    metrics.update(extra or {})
    return metrics


#: (metric key, label, format) of the table every command prints after a flight
SUMMARY_ROWS: tuple[tuple[str, str, str], ...] = (
    ("track_accuracy_pct", "track accuracy [%]", "{:.2f}"),
    ("rms_tracking_error_m", "RMS tracking error [m]", "{:.3f}"),
    ("max_tracking_error_m", "max tracking error [m]", "{:.3f}"),
    ("min_interagent_distance_m", "min inter-agent distance [m]", "{:.3f}"),
    ("min_obstacle_clearance_m", "min obstacle clearance [m]", "{:.3f}"),
    ("collisions", "collisions", "{:d}"),
    ("steps", "steps", "{:d}"),
    ("sim_time_s", "simulated time [s]", "{:.2f}"),
    ("wall_time_s", "wall time [s]", "{:.3f}"),
)


def _shown(value: Any, fmt: str = "") -> str:
    if value is None:
        return "-"
    try:
        return fmt.format(value) if fmt else (f"{value:.4f}" if isinstance(value, float) else str(value))
    except (ValueError, TypeError):
        return str(value)


def format_metrics(metrics: Mapping[str, Any], extra_keys: Iterable[str] = ()) -> str:
    """Aligned ``label  value`` lines of :data:`SUMMARY_ROWS` (``-`` for undefined values), then
    ``key  value`` of each of ``extra_keys`` in ``metrics`` (a command's own additions)."""
    rows = [(label, _shown(metrics.get(key), fmt)) for key, label, fmt in SUMMARY_ROWS]
    known = {key for key, _, _ in SUMMARY_ROWS}
    rows += [(key, _shown(metrics[key])) for key in extra_keys if key in metrics and key not in known]
    width = max(len(label) for label, _ in rows)
    return "\n".join(f"  {label:<{width}}  {text}" for label, text in rows)


def write_outputs(
    record: FlightRecord,
    out_dir: Path,
    figures: bool = True,
    extra: dict[str, Any] | None = None,
    quiet: bool = False,
    truth: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Write metrics.json, trajectory.npz and (optionally) the figures; print the table.

    ``truth`` (``formation launch``, :mod:`formation_bringup.faults`): whether the flight covered
    the scenario, the window of the metrics, the faults seen; written into metrics.json and
    printed below the table."""
    from formation_core.record_io import save_trajectory

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = metrics_with_context(record, extra)
    metrics.update(truth or {})
    (out_dir / "metrics.json").write_text(metrics_json(metrics) + "\n")
    save_trajectory(record, out_dir / "trajectory.npz")
    if figures:
        from formation_core.figures import write_figures

        write_figures(record, out_dir)
    if not quiet:
        print(f"{record.meta.get('scenario')} [{record.meta.get('method')}] -> {out_dir}/metrics.json")
        print(format_metrics(metrics, extra_keys=sorted(extra or {})))
        if truth is not None:
            from formation_bringup.faults import report_lines

            print("\n".join(report_lines(truth)))
        sys.stdout.flush()
    return json.loads(metrics_json(metrics))
