"""Leader loss in flight (issue 7): a leader's process is killed during the Phase I maneuver.

The paper (section 4.2) says any UAV can be promoted when a leader is destroyed. In real time
the planner declares an agent lost once it is unheard for ``loss_timeout`` (1 s), takes the
re-plan of that loss from the contingency plans it solved at start-up (formation_core.replan:
survivors' stress, a follower promoted so the leaders still span the plane, Lemma 3), and
re-latches /formation/nominal; the promoted agent switches to the leader law on that message.

Checked here, from the processes' own logs and the recorded flight:

* a new leader is chosen, and flying as one, within 1 s of the loss being detected;
* the new leaders affinely span R^2 (Lemma 3) and do not include the dead agent;
* the survivors reach the keyframes that remain after the loss (error at the end of every
  later hold below the tracking tolerance) with no collision.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from launch_support import SCENARIOS, domain_for, launch

pytestmark = pytest.mark.ros

# "[planner] [WARN] [1797063258.103835946] [affine_planner]: uav[1] silent for more than 1 s:
#  re-planned over 6 agents in 4 ms, leaders [2, 3, 7], promoted uav[7] to leader"
REPLAN = re.compile(
    r"\[WARN\] \[(?P<stamp>[\d.]+)\] \[affine_planner\]: uav\[(?P<lost>[\d, ]+)\] silent for more than [\d.]+ s: "
    r"re-planned over (?P<alive>\d+) agents in (?P<ms>\d+) ms, leaders \[(?P<leaders>[\d, ]+)\]"
    r"(?:, promoted uav\[(?P<promoted>[\d, ]+)\] to leader)?"
)
PROMOTED = re.compile(r"\[WARN\] \[(?P<stamp>[\d.]+)\] \[uav(?P<id>\d+)\.agent\]: uav\d+: now a leader")

# Ends of the holds of Phase I after the kill at ~15 s (formation_core.maneuver.phase1_keyframes).
HOLD_ENDS = (19.0, 24.0, 36.0, 39.8)


def _ids(text: str) -> list[int]:
    return [int(x) for x in text.split(",")]


def test_killed_leader_is_replaced_and_the_maneuver_goes_on(tmp_path: Path) -> None:
    from formation_core.record_io import load_trajectory

    out = tmp_path / "run"
    run = launch(SCENARIOS / "phase1.yaml", out, domain_for(5), "--mode", "realtime", "--kill", "uav1@15", timeout=400)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "uav1 exited with status -9" in run.stderr

    replans = [m for m in REPLAN.finditer(run.stderr) if _ids(m["lost"]) == [1]]
    assert len(replans) == 1, f"expected one re-plan for uav1: {REPLAN.findall(run.stderr)}\n{run.stderr[-3000:]}"
    replan = replans[0]
    leaders = _ids(replan["leaders"])
    promoted = _ids(replan["promoted"] or "")
    assert 1 not in leaders and len(promoted) == 1 and promoted[0] in leaders
    detected = float(replan["stamp"]) - int(replan["ms"]) / 1e3  # the planner logs once it has re-planned

    switches = [m for m in PROMOTED.finditer(run.stderr) if int(m["id"]) == promoted[0]]
    assert switches, f"uav{promoted[0]} never switched to the leader law:\n{run.stderr[-3000:]}"
    assert float(switches[0]["stamp"]) - detected < 1.0

    record = load_trajectory(out / "trajectory.npz")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["collisions"] == 0
    # Lemma 3 for the new leaders: their nominal positions affinely span the plane.
    span = np.hstack((record.nominal[[i - 1 for i in leaders]], np.ones((len(leaders), 1))))
    assert np.linalg.matrix_rank(span) == 3
    # The survivors reach the remaining keyframes.
    survivors = [i for i in range(7) if i != 0]
    assert record.crashed[-1, 0] and not record.crashed[-1, survivors].any()
    error = np.linalg.norm(record.p - record.p_star, axis=2)[:, survivors]
    for t_end in HOLD_ENDS:
        k = int(np.argmin(np.abs(record.t - t_end)))
        assert error[k].max() < record.tracking_tolerance, f"t = {t_end} s: errors {np.round(error[k], 1)}"
