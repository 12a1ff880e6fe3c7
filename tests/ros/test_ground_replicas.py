"""Issue 17, items 1-2: replicated planner and virtual leader, a deterministic takeover in lockstep.

``formation launch --replicas 2`` starts ``planner``, ``planner_b``, ``virtual_leader`` and
``virtual_leader_b``; the first of each is active, the ``_b`` ones shadow it unpublished. One
lockstep flight kills the active planner and, later, pauses the active virtual leader (the
clock) for 3 s (SIGSTOP, then SIGCONT: a hung active that comes back). Each standby takes over
(a ``takeover`` log line from ``planner_b`` and from ``virtual_leader_b``, in term 1); the paused
virtual leader, resumed, hears the newer term and stands down (no split brain: what it sent in
its stale term 0 is ignored by every receiver). The flight covers the scenario's whole duration,
exits 0, and its track is the no-fault batch simulator's (``formation simulate``) to 1e-6 m at
every step: the standbys continued from the last completed step with the active's state.

contrast.yaml cut to 8 s, one process for the seven agents, as tests/ros/test_ground_faults.py.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from launch_support import SCENARIOS, domain_for, launch, write_scenario

pytestmark = pytest.mark.ros


def _short_contrast(tmp_path: Path) -> Path:
    mapping = yaml.safe_load((SCENARIOS / "contrast.yaml").read_text())
    mapping["duration"] = 8.0
    return write_scenario(tmp_path, "contrast_short", mapping)


def test_killed_planner_and_paused_virtual_leader_are_replaced_without_split_brain_batch_track(
    tmp_path: Path,
) -> None:
    from formation_core.record_io import load_trajectory
    from formation_core.scenario import load_scenario
    from formation_core.simulator import simulate

    path = _short_contrast(tmp_path)
    out = tmp_path / "run"
    extra = ("--max-rate", "10", "--agents-per-process", "7", "--replicas", "2")
    kills = ("--kill", "planner@2", "--pause", "virtual_leader@4+3")
    run = launch(path, out, domain_for(71), *extra, *kills, timeout=240)
    assert run.returncode == 0, run.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())

    assert metrics["complete"] is True and metrics["cut_short"] is None
    assert metrics["samples_reported"] == metrics["samples_expected"] == 81
    died = {f["who"] for f in metrics["faults"] if f["kind"] == "process_exited"}
    assert died == {"planner"}, metrics["faults"]
    # a node's line may follow the progress bar on the same line: search for its prefix, not startswith
    lines = run.stderr.splitlines()
    took_over = [line for line in lines if "takeover:" in line and "active in term 1" in line]
    assert any("[planner_b] [" in line for line in took_over), run.stderr[-3000:]
    assert any("[virtual_leader_b] [" in line for line in took_over), run.stderr[-3000:]
    stood_down = [line for line in lines if "[virtual_leader] [" in line and "standing down" in line]
    assert stood_down and "replica term 1 is active" in stood_down[0], run.stderr[-3000:]

    record = load_trajectory(out / "trajectory.npz")
    batch = simulate(load_scenario(path), "proposed")
    assert record.p.shape == batch.p.shape
    np.testing.assert_allclose(record.p, batch.p, rtol=0, atol=1e-6)


def test_replicas_need_lockstep(tmp_path: Path) -> None:
    path = _short_contrast(tmp_path)
    run = launch(path, tmp_path / "run", domain_for(72), "--mode", "realtime", "--replicas", "2", timeout=60)
    assert run.returncode == 2 and "--replicas: replicated ground nodes run in lockstep only" in run.stderr
