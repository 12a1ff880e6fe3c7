"""Write a flight's report: metrics.json, trajectory.npz and figures, and print the metrics table.

``formation simulate``, ``formation launch`` and ``formation analyze`` all report through here,
so a batch run, a distributed run and a bag give identical files.
"""

from __future__ import annotations

import json
import sys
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


def format_metrics(metrics: dict[str, Any]) -> str:
    rows = [(k, metrics[k]) for k in sorted(metrics)]
    width = max(len(k) for k, _ in rows)
    lines = []
    for k, v in rows:
        shown = f"{v:.4f}" if isinstance(v, float) else str(v)
        lines.append(f"  {k:<{width}}  {shown}")
    return "\n".join(lines)


def write_outputs(
    record: FlightRecord, out_dir: Path, figures: bool = True, extra: dict[str, Any] | None = None, quiet: bool = False
) -> dict[str, Any]:
    """Write metrics.json, trajectory.npz and (optionally) the figures; print the table."""
    from formation_core.record_io import save_trajectory

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = metrics_with_context(record, extra)
    (out_dir / "metrics.json").write_text(metrics_json(metrics) + "\n")
    save_trajectory(record, out_dir / "trajectory.npz")
    if figures:
        from formation_core.figures import write_figures

        write_figures(record, out_dir)
    if not quiet:
        print(f"{record.meta.get('scenario')} [{record.meta.get('method')}] -> {out_dir}/metrics.json")
        print(format_metrics(metrics))
        sys.stdout.flush()
    return json.loads(metrics_json(metrics))
