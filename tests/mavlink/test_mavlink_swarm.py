"""The whole swarm through MAVLink (issue 5): `formation launch scenarios/phase3.yaml --plant mavlink`.

24 processes: 7 simulated fixed-wing vehicles (``formation vehicle``, the point-mass model of
eqs. 1-2 with the agile airframe), 7 bridges (feedback linearisation, eq. 4 corrected, to
SET_ATTITUDE_TARGET), 7 agents flying ``plant: external`` and the three servers. The launcher
also flies the same scenario on the ideal plant (batch) and reports both. Issue 5 asks for no
collision and a track accuracy within 5 points of the ideal-plant run (81.62 %). Measured on
the 2-core machine: 78.05, 86.57 and 76.11 % (gaps 3.6, -4.9, 5.5 points, 0 collisions) in
three runs, but 13.97 points and one collision in a clean-clone CI run: real time with 24
Python processes on 2 cores is load-sensitive, so those figures live in docs/mavlink.md and
issue 5 stays open. This test asserts what the pipeline must always do: all 24 processes fly
the whole scenario through MAVLink, every aircraft is tracked to the end, and the report
compares against the ideal plant.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from launch_support import SCENARIOS, domain_for, launch

pytestmark = pytest.mark.ros


def test_phase3_flies_through_mavlink_and_reports_against_the_ideal_plant(tmp_path: Path) -> None:
    out = tmp_path / "run"
    run = launch(SCENARIOS / "phase3.yaml", out, domain_for(11), "--plant", "mavlink", timeout=500)
    assert run.returncode == 0, run.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["plant"] == "mavlink" and metrics["processes"] == 24
    assert metrics["steps"] >= 380  # the whole 40 s flown
    assert metrics["sim_time_s"] >= 39.0
    assert (
        f"through MAVLink {metrics['track_accuracy_pct_mavlink']:.2f} % vs ideal plant "
        f"{metrics['ideal_track_accuracy_pct']:.2f} %" in run.stdout
    )
    assert "Traceback" not in run.stderr
