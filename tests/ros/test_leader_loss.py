"""Leader loss in flight: a leader's process is killed during the Phase I maneuver.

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

# Every re-plan the planner logs, successful (WARN) or refused (ERROR), e.g.
# "[planner] [WARN] [1797063258.103835946] [affine_planner]: uav[1] silent for more than 1 s:
#  re-planned over 6 agents in 4 ms, leaders [2, 3, 7], promoted uav[7] to leader"
# "[planner] [ERROR] [...] [affine_planner]: uav[1, 2] silent for more than 1 s: survivors cannot be re-planned: ..."
# "[planner] [WARN] [...] [affine_planner]: uav[2] heard again: re-planned over 6 agents in 4 ms, leaders [2, 3, 7]"
REPLAN = re.compile(
    r"\[(?P<level>WARN|ERROR)\] \[(?P<stamp>[\d.]+)\] \[affine_planner\]: uav\[(?P<ids>[\d, ]+)\] "
    r"(?P<why>silent for more than [\d.]+ s|heard again): "
    r"(?:re-planned over (?P<alive>\d+) agents in (?P<ms>\d+) ms, leaders \[(?P<leaders>[\d, ]+)\]"
    r"(?:, promoted uav\[(?P<promoted>[\d, ]+)\] to leader)?|survivors cannot be re-planned)"
)
PROMOTED = re.compile(r"\[WARN\] \[(?P<stamp>[\d.]+)\] \[uav(?P<id>\d+)\.agent\]: uav\d+: now a leader")

# Ends of the holds of Phase I after the kill at ~15 s (formation_core.maneuver.phase1_keyframes).
HOLD_ENDS = (19.0, 24.0, 36.0, 39.8)
ORIGINAL_LEADERS = [1, 2, 3]  # scenarios/phase1.yaml


def _ids(text: str | None) -> list[int]:
    return [int(x) for x in text.split(",")] if text else []


@pytest.mark.realtime
def test_killed_leader_is_replaced_and_the_maneuver_goes_on(tmp_path: Path) -> None:
    from formation_core.record_io import load_trajectory

    out = tmp_path / "run"
    run = launch(SCENARIOS / "phase1.yaml", out, domain_for(5), "--mode", "realtime", "--kill", "uav1@15", timeout=400)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "uav1 exited with status -9" in run.stderr

    events = list(REPLAN.finditer(run.stderr))
    log = f"{[m.group(0) for m in events]}\n{run.stderr[-3000:]}"
    assert events and events[0]["why"].startswith("silent") and 1 in _ids(events[0]["ids"]), log
    # uav1 is lost for good. A live agent may be declared silent too when the machine stalls
    # the processes for more than loss_timeout at once (seen once in CI: uav[1, 2, 4, 6], a
    # plan the survivors could not form): it must be planned back in when heard again.
    assert not any(m["why"] == "heard again" and 1 in _ids(m["ids"]) for m in events), log
    falsely_lost = {i for m in events if m["why"].startswith("silent") for i in _ids(m["ids"])} - {1}
    rejoined = {i for m in events if m["why"] == "heard again" for i in _ids(m["ids"])}
    assert falsely_lost <= rejoined, log

    # The plan in force at the end flies the six survivors with leaders that exclude uav1.
    final = [m for m in events if m["level"] == "WARN"][-1]
    assert int(final["alive"]) == 6, log
    leaders = _ids(final["leaders"])
    assert 1 not in leaders and len(leaders) == 3, log
    # The follower promoted in place of uav1 switches to the leader law within 1 s of the re-plan.
    (promoted,) = set(leaders) - set(ORIGINAL_LEADERS)
    planned = min(float(m["stamp"]) for m in events if m["level"] == "WARN" and promoted in _ids(m["promoted"]))
    detected = planned - int(next(m for m in events if float(m["stamp"]) == planned)["ms"]) / 1e3
    switches = [m for m in PROMOTED.finditer(run.stderr) if int(m["id"]) == promoted]
    assert switches, f"uav{promoted} never switched to the leader law:\n{run.stderr[-3000:]}"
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
