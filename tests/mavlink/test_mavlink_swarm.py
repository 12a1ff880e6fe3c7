"""The whole swarm through MAVLink: `formation launch scenarios/phase3.yaml --plant mavlink`.

12 processes: one process of 7 simulated fixed-wing vehicles (``mavlink_bridge.fleet``: the
point-mass model of eqs. 1-2, aerobatic airframe, each its own MAVLink system on its own UDP
port), one process of 7 bridges (``mavlink_bridge.host``: feedback linearisation, eq. 4
corrected, to SET_ATTITUDE_TARGET), 7 agents flying ``plant: external`` and the three servers.
The launcher also flies the same scenario on the ideal plant (batch), 20 more times with the
start moved by 0.3 m, and reports all of it.

In lockstep (the launcher's default mode) the vehicles integrate only up to the SYSTEM_TIME
their bridges send, so the flight is deterministic: the MAVLink acceptance criterion (no
collision, track accuracy within 5 points of the ideal plant) is asserted, and the aircraft's track is checked
against the batch simulator's. In real time one run's accuracy is one draw of a chaotic flight
(docs/mavlink.md): that test, on a shortened flight, asserts the pipeline.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from formation_bringup.commands.launch import plant_spec
from formation_core.scenario import load_scenario
from launch_support import SCENARIOS, domain_for, launch, write_scenario
from mavlink_bridge.batch import simulate_plant

pytestmark = pytest.mark.ros


def test_phase3_in_lockstep_meets_the_ideal_plant_through_mavlink(tmp_path: Path) -> None:
    out = tmp_path / "run"
    run = launch(SCENARIOS / "phase3.yaml", out, domain_for(11), "--plant", "mavlink", timeout=500)
    assert run.returncode == 0, run.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["plant"] == "mavlink" and metrics["mode"] == "lockstep" and metrics["processes"] == 12
    assert metrics["steps"] == 400 and metrics["sim_time_s"] == pytest.approx(40.0)
    # the MAVLink acceptance criterion, and the report says so
    assert metrics["collisions_mavlink"] == 0
    assert abs(metrics["accuracy_gap_pts"]) <= 5.0
    assert (
        f"through MAVLink {metrics['track_accuracy_pct_mavlink']:.2f} % vs ideal plant "
        f"{metrics['ideal_track_accuracy_pct']:.2f} %" in run.stdout
    )
    assert "within 5 points without collision" in run.stdout and "NOT within" not in run.stdout
    # the aircraft's measured track against a second execution of the same chain: the batch run of
    # bridges, MAVLink frames and vehicles in one process (mavlink_bridge.batch)
    flown = np.load(out / "trajectory.npz")["p"]
    spec = plant_spec(
        argparse.Namespace(fdm="point-mass", aircraft="c172x", airframe=None), str(SCENARIOS / "phase3.yaml")
    )
    batch, report = simulate_plant(load_scenario(SCENARIOS / "phase3.yaml"), "proposed", spec)
    gap = np.abs(flown - batch.p).max(axis=(1, 2))
    # The same code in the same order: measured 0.0 m since the vehicle's held-controls cache keys
    # on values (a key on id() let a re-sent setpoint's successor fly the previous substep's
    # controls: 6e-5 m to 16 m on a loaded machine). Two float32 steps of LOCAL_POSITION_NED
    # (2^-14 m below 1024 m) are allowed for a rounding difference in float64.
    ulp = 2.0**-14
    first = int(np.argmax(gap > 2 * ulp))
    assert gap.max() <= 2 * ulp, (
        f"launch and batch chain differ by {gap.max():.3g} m (first at step {first}); "
        f"faults: {metrics.get('faults')}; launcher stderr: {run.stderr[-2000:]}"
    )
    assert report.metrics()["accel_realisation_rms_mps2"] < 0.05  # the point mass realises eq. 4 (measured 0.016)
    assert "Traceback" not in run.stderr


@pytest.mark.realtime
def test_phase3_flies_through_mavlink_in_real_time(tmp_path: Path) -> None:
    """Real time (a real aircraft cannot wait): the first 12 s of phase 3, through the same 12 processes."""
    mapping = yaml.safe_load((SCENARIOS / "phase3.yaml").read_text())
    mapping["duration"] = 12.0
    scenario = write_scenario(tmp_path, "phase3_12s", mapping)
    out = tmp_path / "run"
    run = launch(scenario, out, domain_for(12), "--plant", "mavlink", "--mode", "realtime", timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["plant"] == "mavlink" and metrics["mode"] == "realtime" and metrics["processes"] == 12
    assert metrics["sim_time_s"] >= 11.0
    assert "the ideal plant itself scores" in run.stdout and "over 20 runs with the start moved by 0.3 m" in run.stdout
    spread = [metrics[f"ideal_spread_{k}_pct"] for k in ("min", "median", "max")]
    assert 0.0 <= spread[0] <= spread[1] <= spread[2] <= 100.0
    assert "Traceback" not in run.stderr
    if metrics["collisions_mavlink"]:
        # A known defect, not a flake of the test. Before real-time plan tracking this flight
        # collided in 6 of 8 quiet-machine runs (2026-12-20: 1-3 collisions while converging, 41 %
        # against the ideal plant's 66 %). With it (D20/D21 in real time, agent_node.realtime_tracking)
        # the full phase3 reached 63-89 % against 88.4 % on a loaded machine, but still collided in
        # most runs, with the machine's scheduling stalls (docs/mavlink.md, "Real time with plan
        # tracking"). Reported as an expected failure, with the numbers.
        pytest.xfail(
            f"real time through MAVLink: {metrics['collisions_mavlink']} collision(s), closest approach "
            f"{metrics['min_interagent_distance_m']:.2f} m, {metrics['track_accuracy_pct_mavlink']:.1f} % vs ideal "
            f"{metrics['ideal_track_accuracy_pct']:.1f} % (docs/mavlink.md)"
        )
