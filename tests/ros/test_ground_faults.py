"""A ground process killed in flight, and a report that tells the truth.

* ``--kill virtual_leader@T`` (lockstep): the launcher ends the flight once the virtual leader
  has been silent for ``--vl-silence`` seconds, exits 1, and metrics.json says the flight was
  cut short, when and why; the window it reports is the batch simulator's (to 1e-6 m), and the
  steps after it are reported as missing, not left out. Killed before its first sample
  (``--kill-at-start virtual_leader@0``) with no replica, the flight cannot start: it ends at once,
  cut short with that reason, exit 1.
* ``--kill planner@T`` (real time): the flight goes on to the scenario's end on the last affine
  sample; metrics.json lists the planner's death near T and its silence, and scores the steps
  it never published against the batch simulator's reference.

contrast.yaml cut to 8 s, one process for the seven agents (``--agents-per-process 7``) to keep
the machine's share small.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from launch_support import SCENARIOS, domain_for, launch, write_scenario

pytestmark = pytest.mark.ros

KILL_AT = 3.0  # [s] wall time into the flight
SILENCE = 2.0  # [s] --vl-silence


def _short_contrast(tmp_path: Path) -> Path:
    mapping = yaml.safe_load((SCENARIOS / "contrast.yaml").read_text())
    mapping["duration"] = 8.0  # before the sudden obstacle (13 s): a straight, obstacle-free flight
    return write_scenario(tmp_path, "contrast_short", mapping)


def _batch(path: Path):
    from formation_core.scenario import load_scenario
    from formation_core.simulator import simulate

    return simulate(load_scenario(path), "proposed")


def _faults(metrics: dict, kind: str, who: str) -> list[dict]:
    return [f for f in metrics["faults"] if f["kind"] == kind and f["who"] == who]


def test_killed_virtual_leader_cuts_the_flight_short_and_says_so(tmp_path: Path) -> None:
    from formation_core.record_io import load_trajectory

    path = _short_contrast(tmp_path)
    out = tmp_path / "run"
    extra = ("--max-rate", "10", "--agents-per-process", "7", "--vl-silence", str(SILENCE))
    run = launch(path, out, domain_for(61), *extra, "--kill", f"virtual_leader@{KILL_AT:g}", timeout=240)
    assert run.returncode == 1, run.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())

    assert metrics["complete"] is False
    cut = metrics["cut_short"]
    assert f"virtual leader silent for more than {SILENCE:g} s" in cut["reason"]
    (died,) = _faults(metrics, "process_exited", "virtual_leader")
    assert "signal 9 (--kill)" in died["detail"]
    wall = float(re.search(r"([\d.]+) s wall time", died["detail"])[1])
    assert KILL_AT <= wall < KILL_AT + 2.0, died  # seen at the launcher's next poll (loaded machine)
    # ended by the silence bound, not by the wall-clock limit (a loaded machine: 3 s of slack)
    assert metrics["wall_time_s"] < KILL_AT + SILENCE + 3.0, metrics["wall_time_s"]
    assert cut["t_s"] > 0.0 and abs(cut["t_s"] - died["t_s"]) <= 0.3, (cut, died)
    (silent,) = _faults(metrics, "virtual_leader_silent", "virtual_leader")
    assert silent["until_s"] is None and silent["t_s"] == pytest.approx(cut["t_s"] + 0.1)

    # The window is said, the rest is missing, and what is reported is the true flight.
    k = metrics["samples_reported"]
    assert metrics["samples_expected"] == 81 and metrics["missing_samples"] == 81 - k
    assert metrics["missing_steps"] == f"{k}-80"
    assert metrics["accuracy_window_s"] == pytest.approx([0.0, cut["t_s"]])
    expected = metrics["track_accuracy_pct"] * k / 81
    assert metrics["track_accuracy_pct_of_scenario"] == pytest.approx(expected)
    record = load_trajectory(out / "trajectory.npz")
    batch = _batch(path)
    np.testing.assert_allclose(record.p, batch.p[:k], rtol=0, atol=1e-6)
    assert "FLIGHT CUT SHORT" in run.stdout and f"{k} of 81 samples" in run.stdout

    # Killed before its first sample, with no replica (--replicas 1): the flight cannot start; the
    # launcher ends it at once, cut short with the reason and the death, not at the wall-clock limit.
    early_kill = ("--kill-at-start", "virtual_leader@0")
    early = launch(path, tmp_path / "early", domain_for(61), *extra[:4], *early_kill, timeout=240)
    said = early.stdout + early.stderr
    assert early.returncode == 1, said[-3000:]
    cut = "FLIGHT CUT SHORT at t = 0.00 s: no virtual-leader replica left before the first sample"
    assert cut in said, said[-3000:]
    assert "virtual_leader exited with signal 9 (--kill)" in said and "wall-clock limit" not in said


@pytest.mark.realtime
def test_killed_planner_is_a_reported_fault_and_the_flight_goes_on(tmp_path: Path) -> None:
    from formation_core.record_io import load_trajectory

    path = _short_contrast(tmp_path)
    out = tmp_path / "run"
    extra = ("--mode", "realtime", "--agents-per-process", "7", "--kill", f"planner@{KILL_AT:g}")
    run = launch(path, out, domain_for(62), *extra, timeout=240)
    assert run.returncode == 0, run.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())

    assert metrics["complete"] is True and metrics["cut_short"] is None
    assert metrics["sim_time_s"] >= 7.9 and metrics["collisions"] == 0
    (died,) = _faults(metrics, "process_exited", "planner")
    assert abs(died["t_s"] - KILL_AT) <= 1.0 and "(--kill)" in died["detail"], died
    (silent,) = _faults(metrics, "planner_silent", "planner")
    assert silent["until_s"] is None and abs(silent["t_s"] - KILL_AT) <= 1.0, silent
    filled = metrics["affine_from_scenario_steps"]
    # the launcher waits for the agents' states to reach the end; the steps the virtual leader
    # ticks past it (one to a few, as the processes are scheduled) are not the flight's
    assert filled.endswith("-80"), filled
    assert "planner silent: steps" in run.stdout

    # Every step is scored, the planner's and the filled ones alike, against the batch
    # simulator's reference (the straight first 8 s: speed scale 1, tau = t).
    record = load_trajectory(out / "trajectory.npz")
    batch = _batch(path)
    steps = np.rint(record.t / 0.1).astype(int)
    # the record ends with the scenario's 8 s (FlightLog.end_at): every step has the batch's reference
    past = steps >= len(batch.p_star)
    assert not past.any(), steps[past]
    np.testing.assert_allclose(record.p_star, batch.p_star[steps], rtol=0, atol=1e-6)
