"""The truth report (formation_bringup.faults) on a synthetic FlightLog with missing steps.

The flight: 2 agents, dt 0.1 s, a scenario of 20 steps. The virtual leader publishes steps
0-10 and then dies; the planner publishes no affine sample for steps 5-7 while the leaders fly
on the sample of step 4; the virtual leader stops listing uav2 at step 6; uav2 reports the
leader role from step 8. The oracle is counted by hand from the maneuver itself.
"""

from __future__ import annotations

import numpy as np
import pytest
from formation_bringup.faults import FaultWatch, coverage, report_lines, truth_report
from formation_core.maneuver import Keyframe, Maneuver
from formation_core.metrics import compute_metrics
from formation_ros.convert import AffineMsgSample, AgentSample, NominalPlan, VirtualLeaderMsgSample
from formation_ros.flight_log import FlightLog

DT, LAST_STEP, VL_LAST, SILENT = 0.1, 20, 10, (5, 6, 7)
NOMINAL = np.array([[1.0, 0.0], [-1.0, 0.0]])
TOL = 6.0
FOLLOWER, LEADER = 1, 0  # formation_msgs/AgentState ROLE_FOLLOWER, ROLE_LEADER


def _maneuver() -> Maneuver:
    start, end = Keyframe(t=0.0, A=np.eye(2), b=np.zeros(2)), Keyframe(t=2.0, A=np.eye(2), b=np.array([80.0, 0.0]))
    return Maneuver([start, end])


def _targets(maneuver: Maneuver, t: float) -> np.ndarray:
    s = maneuver.evaluate(t)
    return NOMINAL @ s.A.T + s.b


def _log(maneuver: Maneuver) -> tuple[FlightLog, dict[int, list[int]]]:
    log = FlightLog(realtime=False)
    log.add_plan(
        NominalPlan(
            scenario="synthetic", method="proposed", agent_ids=[1, 2], nominal=NOMINAL, edges=[(0, 1)], leaders=[0],
            stress=np.zeros((2, 2)), agent_radius=0.5, tracking_tolerance=TOL, dt=DT,
        )
    )  # fmt: skip
    vl_agents = {}
    for k in range(VL_LAST + 1):
        t = k * DT
        log.add_virtual_leader(
            VirtualLeaderMsgSample(step=k, t=t, tau=t, speed_scale=1.0, p=np.zeros(2), v=np.zeros(2), a=np.zeros(2))
        )
        vl_agents[k] = [1, 2] if k < 6 else [1]
        if k not in SILENT:
            s = maneuver.time_warped(t, 1.0)
            log.add_affine(AffineMsgSample(k, t, t, 1.0, s.A, s.b, s.dA, s.db, s.ddA, s.ddb))
    for k in range(VL_LAST + 2):  # the agents' states, one step past the virtual leader's last
        flown = _targets(maneuver, (4 if k in SILENT else k) * DT)  # frozen on step 4's sample
        for i in (1, 2):
            role = LEADER if i == 1 or k >= 8 else FOLLOWER
            log.add_state(AgentSample(i, role, 0, k, k * DT, flown[i - 1], np.zeros(2), np.zeros(2), 0.0))
    return log, vl_agents


def test_a_flight_cut_short_is_reported_with_its_window_missing_steps_and_faults() -> None:
    maneuver = _maneuver()
    log, vl_agents = _log(maneuver)
    watch = FaultWatch()
    watch.kill("virtual_leader")
    watch.process_exited("virtual_leader", -9, 1.0, 1.3)

    truth, filled = truth_report(log, vl_agents, watch, LAST_STEP, DT, maneuver, None)
    assert filled == list(SILENT)
    record = log.record()
    accuracy = compute_metrics(record)["track_accuracy_pct"]
    truth.update(coverage(log.steps(), LAST_STEP, DT, accuracy, filled))

    # Oracle: the scenario's targets at every reported step against where the agents were.
    errors = [
        np.linalg.norm(_targets(maneuver, (4 if k in SILENT else k) * DT) - _targets(maneuver, k * DT), axis=1)
        for k in range(VL_LAST + 1)
    ]
    within = sum(int((e <= TOL).sum()) for e in errors)
    assert within < 2 * (VL_LAST + 1), "the frozen steps must leave some samples out of tolerance"
    assert accuracy == pytest.approx(100.0 * within / (2 * (VL_LAST + 1)))
    assert truth["track_accuracy_pct_of_scenario"] == pytest.approx(100.0 * within / (2 * (LAST_STEP + 1)))

    assert truth["complete"] is False
    assert truth["cut_short"]["t_s"] == pytest.approx(1.0)
    assert "step 10 of 20" in truth["cut_short"]["reason"]
    assert truth["samples_expected"] == 21 and truth["samples_reported"] == 11 and truth["missing_samples"] == 10
    assert truth["missing_steps"] == "11-20" and truth["accuracy_window_s"] == pytest.approx([0.0, 1.0])
    assert truth["affine_from_scenario_steps"] == "5-7"

    faults = {(f["kind"], f["who"]): f for f in truth["faults"]}
    died = faults[("process_exited", "virtual_leader")]
    assert died["t_s"] == 1.0 and "signal 9 (--kill)" in died["detail"]
    vl = faults[("virtual_leader_silent", "virtual_leader")]
    assert vl["t_s"] == pytest.approx(1.1) and vl["until_s"] is None
    planner = faults[("planner_silent", "planner")]
    assert planner["t_s"] == pytest.approx(0.5) and planner["until_s"] == pytest.approx(0.8)
    assert faults[("agent_dropped", "uav2")]["t_s"] == pytest.approx(0.6)
    assert faults[("leader_promoted", "uav2")]["t_s"] == pytest.approx(0.8)
    assert ("leader_promoted", "uav1") not in faults  # a leader from the start is no promotion
    times = [f["t_s"] for f in truth["faults"]]
    assert times == sorted(times)

    text = "\n".join(report_lines(truth))
    assert "FLIGHT CUT SHORT at t = 1.00 s" in text
    assert "11 of 21 samples (missing steps 11-20)" in text
    assert "virtual_leader exited with signal 9 (--kill)" in text


def test_a_complete_flight_says_so() -> None:
    maneuver = _maneuver()
    log, _ = _log(maneuver)
    truth, filled = truth_report(log, {}, FaultWatch(), VL_LAST, DT, maneuver, None)
    truth.update(coverage(log.steps(), VL_LAST, DT, 100.0, filled))
    assert truth["complete"] is True and truth["cut_short"] is None and truth["missing_samples"] == 0
    assert [f["kind"] for f in truth["faults"]] == ["planner_silent", "leader_promoted"]
    assert "CUT SHORT" not in "\n".join(report_lines(truth))


def test_virtual_leader_samples_past_the_last_step_ask_no_answer_of_the_planner() -> None:
    """Real time: the virtual leader ticks on while the launcher ends the flight. Its samples
    past the scenario's last step (here 11 and 12 of a 10-step flight), which the planner has no
    reason to answer, are no planner silence (a suite run failed on "step 402" of 400)."""
    maneuver = _maneuver()
    log, _ = _log(maneuver)
    for k in (VL_LAST + 1, VL_LAST + 2):
        t = k * DT
        log.add_virtual_leader(
            VirtualLeaderMsgSample(step=k, t=t, tau=t, speed_scale=1.0, p=np.zeros(2), v=np.zeros(2), a=np.zeros(2))
        )
    truth, filled = truth_report(log, {}, FaultWatch(), VL_LAST, DT, maneuver, None)
    planner = [f for f in truth["faults"] if f["kind"] == "planner_silent"]
    assert len(planner) == 1 and planner[0]["until_s"] == pytest.approx(0.8)  # only the real gap, steps 5-7
    # nor are they the flight's: the log, the filled steps and so the record end at its last step
    assert max(log.vl) == VL_LAST and max(filled) <= VL_LAST and max(log.steps()) == VL_LAST


def test_a_flight_whose_virtual_leader_skipped_the_last_step_but_ticked_past_it_is_complete() -> None:
    """Real time: a late tick of the virtual leader publishes only its own step, so the last one
    may be missing while a later one (past the end) arrives: the flight reached its end."""
    maneuver = _maneuver()
    log, _ = _log(maneuver)
    del log.vl[VL_LAST]
    k, zero = VL_LAST + 1, np.zeros(2)
    vl = VirtualLeaderMsgSample(step=k, t=k * DT, tau=k * DT, speed_scale=1.0, p=zero, v=zero, a=zero)
    log.add_virtual_leader(vl)
    truth, _ = truth_report(log, {}, FaultWatch(), VL_LAST, DT, maneuver, None)
    assert truth["complete"] is True and truth["cut_short"] is None, truth["cut_short"]
    assert max(log.vl) < VL_LAST  # the step past the end is still not the flight's


def test_kill_names_must_be_processes_of_the_run() -> None:
    from formation_bringup.commands.launch import _parse_kills

    known = ["planner", "virtual_leader", "obstacles", "uav1"]
    assert _parse_kills(["planner@15", "virtual_leader@2.5"], known) == [("planner", 15.0), ("virtual_leader", 2.5)]
    with pytest.raises(ValueError, match="no process 'uav9' in this run"):
        _parse_kills(["uav9@3"], known)
    with pytest.raises(ValueError, match="NAME@SECONDS"):
        _parse_kills(["planner"], known)


def test_leaderless_flight_reports_what_the_agents_flew_after_the_last_sample() -> None:
    """Steps 12-15 flown without the virtual leader, degraded: uav2 comes within 0.6 m of uav1 at
    step 14 (2 agent radii of 0.5 m is 1 m: one collision), the smallest gap by hand."""
    from formation_bringup.faults import leaderless_flight

    log, vl_agents = _log(_maneuver())
    for k in range(VL_LAST + 2, 16):
        gap = {12: 5.0, 13: 3.0, 14: 0.6, 15: 1.5}[k]
        for i, x in ((1, 0.0), (2, gap)):
            log.add_state(AgentSample(i, LEADER, 1, k, k * DT, np.array([x, 7.0]), np.zeros(2), np.zeros(2), 0.0))
    flown = leaderless_flight(log, DT, agent_radius=0.5)
    assert flown is not None
    assert flown["from_s"] == pytest.approx(VL_LAST * DT) and flown["to_s"] == pytest.approx(1.5)
    assert flown["steps"] == 16 - (VL_LAST + 1) and flown["agents_degraded"] == [1, 2]
    assert flown["closest_approach_m"] == pytest.approx(0.6) and flown["collisions"] == 1
    truth, _ = truth_report(log, vl_agents, FaultWatch(), LAST_STEP, DT, _maneuver(), "virtual leader silent", 0.5)
    assert truth["leaderless"] == flown
    line = [f for f in truth["faults"] if f["kind"] == "leaderless"]
    assert line and "1 collision(s)" in line[0]["detail"] and "closest approach 0.60 m" in line[0]["detail"]
    # a flight that ended normally reports no leaderless part; nor one a step past its last sample
    assert truth_report(log, vl_agents, FaultWatch(), VL_LAST, DT, _maneuver(), None, 0.5)[0]["leaderless"] is None
    short, _ = _log(_maneuver())
    assert leaderless_flight(short, DT, agent_radius=0.5) is None
