"""affine_planner node, in process: the latched plan out at start-up, virtual-leader samples in and
AffineTransform out, a dropped agent in and a re-planned NominalFormation out.

Oracles: formation_core.affine.check_formation (stress matrix, eqs. 7-11), Maneuver.time_warped
(A, b and their derivatives scaled by the speed scale, eq. 22) and formation_core.replan.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from formation_core.affine import check_formation
from formation_core.maneuver import Maneuver
from formation_core.replan import ContingencyPlans
from formation_core.scenario import load_scenario
from formation_ros.convert import affine_from_msg, nominal_from_msg, to_time
from formation_ros.testing import node_under_test

from formation_msgs.msg import AffineKeyframe, AffineTransform, ManeuverPlan, NominalFormation, VirtualLeaderState
from formation_ros import names, qos

SCENARIO = Path(__file__).resolve().parents[3] / "scenarios" / "phase1.yaml"


def _vl(step: int, t: float, tau: float, scale: float, agents: list[int]) -> VirtualLeaderState:
    msg = VirtualLeaderState()
    msg.step, msg.maneuver_time, msg.speed_scale, msg.agents = step, tau, scale, agents
    msg.header.stamp = to_time(t)
    return msg


@pytest.mark.ros
def test_plan_out_affine_per_sample_and_a_replan_without_a_dropped_agent() -> None:
    from affine_planner_node.node import AffinePlannerNode

    sc = load_scenario(SCENARIO)
    params = {"scenario": str(SCENARIO), "mode": "lockstep", "contingency_max_agents": 0}
    with node_under_test(AffinePlannerNode, params) as (node, probe, spin_until):
        plans: list[NominalFormation] = []
        maneuvers: list[ManeuverPlan] = []
        affine: dict[int, AffineTransform] = {}
        probe.create_subscription(NominalFormation, names.NOMINAL, plans.append, qos.LATCHED)
        probe.create_subscription(ManeuverPlan, names.MANEUVER, maneuvers.append, qos.LATCHED)
        probe.create_subscription(AffineTransform, names.AFFINE, lambda m: affine.setdefault(m.step, m), qos.STREAM)
        vl = probe.create_publisher(VirtualLeaderState, names.VIRTUAL_LEADER, qos.STREAM)
        assert spin_until(lambda: plans and maneuvers and node.pub_affine.get_subscription_count() >= 1)
        assert spin_until(lambda: vl.get_subscription_count() >= 1)
        vl.publish(_vl(0, 0.0, 0.0, 1.0, list(range(1, 8))))
        vl.publish(_vl(3, 0.3, 0.25, 0.8, list(range(1, 8))))
        assert spin_until(lambda: 0 in affine and 3 in affine)
        vl.publish(_vl(4, 0.4, 0.33, 0.8, list(range(1, 7))))  # uav7 dropped by the virtual leader
        assert spin_until(lambda: len(plans) >= 2 and 4 in affine)

    plan = nominal_from_msg(plans[0])
    report = check_formation(sc.nominal, sc.edges, sc.leaders)
    np.testing.assert_allclose(plan.nominal, sc.nominal)
    np.testing.assert_allclose(plan.stress, report.stress, atol=1e-12)
    assert plan.leaders == list(sc.leaders) and sorted(plan.edges) == sorted(tuple(e) for e in sc.edges)
    assert len(maneuvers[0].keyframes) == len(sc.keyframes)

    maneuver = Maneuver(sc.keyframes)
    for step, tau, scale in ((0, 0.0, 1.0), (3, 0.25, 0.8), (4, 0.33, 0.8)):
        got = affine_from_msg(affine[step], sc.dim)
        want = maneuver.time_warped(tau, scale)
        np.testing.assert_allclose(got.A, want.A, atol=1e-12)
        np.testing.assert_allclose(got.b, want.b, atol=1e-12)
        np.testing.assert_allclose(got.dA, want.dA, atol=1e-12)
        np.testing.assert_allclose(got.db, want.db, atol=1e-12)
        assert got.speed_scale == scale and got.tau == tau

    replanned = nominal_from_msg(plans[-1])
    alive = np.ones(sc.num_agents, dtype=bool)
    alive[6] = False
    want = ContingencyPlans(sc.nominal, sc.edges).replan(list(sc.leaders), alive)
    assert all(6 not in edge for edge in replanned.edges), "no edge to the dropped uav7"
    np.testing.assert_allclose(replanned.stress, want.stress, atol=1e-9)
    assert replanned.leaders == list(want.leaders)


@pytest.mark.ros
@pytest.mark.ros
def test_real_time_the_start_transform_goes_out_before_the_flight_and_stops_at_the_first_sample() -> None:
    """Real time: until the virtual leader's first sample the planner publishes the start's
    A(0), b(0) as step 0, twice a second (a leader waits to hear the stream before the flight:
    agent_node's ready_to_fly); from the first sample on it only answers samples."""
    import time

    from affine_planner_node.node import PREFLIGHT_PERIOD, AffinePlannerNode

    sc = load_scenario(SCENARIO)
    params = {"scenario": str(SCENARIO), "mode": "realtime", "contingency_max_agents": 0}
    with node_under_test(AffinePlannerNode, params) as (_node, probe, spin_until):
        got: list[tuple[float, AffineTransform]] = []
        probe.create_subscription(
            AffineTransform, names.AFFINE, lambda m: got.append((time.monotonic(), m)), qos.STREAM_FRESHEST
        )
        vl = probe.create_publisher(VirtualLeaderState, names.VIRTUAL_LEADER, qos.STREAM)
        assert spin_until(lambda: len(got) >= 3, 20.0)
        gaps = np.diff([t for t, _ in got])
        assert np.all(gaps > 0.5 * PREFLIGHT_PERIOD), gaps  # periodic, not a burst
        want = Maneuver(sc.keyframes).time_warped(0.0, 1.0)
        for _, msg in got:
            sample = affine_from_msg(msg, sc.dim)
            assert msg.step == 0 and msg.header.stamp.sec == 0 and msg.header.stamp.nanosec == 0
            np.testing.assert_allclose(sample.A, want.A, atol=1e-12)
            np.testing.assert_allclose(sample.b, want.b, atol=1e-12)
        assert spin_until(lambda: vl.get_subscription_count() >= 1)

        def answered() -> bool:
            vl.publish(_vl(5, 0.5, 0.5, 1.0, list(range(1, 8))))  # (best effort: until one arrives)
            return any(m.step == 5 for _, m in got)

        assert spin_until(answered)
        first_answer = next(t for t, m in got if m.step == 5)
        end = time.monotonic() + 3 * PREFLIGHT_PERIOD
        spin_until(lambda: time.monotonic() > end)
    assert not [m.step for t, m in got if t > first_answer and m.step == 0], "pre-flight samples after the flight began"


@pytest.mark.parametrize("method", ["proposed", "affine"])
def test_the_latched_plan_is_the_batch_simulators_detoured_plan(method: str) -> None:
    """phase2 (``vl_detour``, D23): the planner latches the keyframes of the centroid path round the
    wall, the very keyframes the batch simulator flies (make_plan), so the virtual-leader node, which
    builds its maneuver from this message, flies them too; the affine baseline keeps the scenario's."""
    from affine_planner_node.node import AffinePlannerNode
    from formation_core.simulator import make_plan

    path = SCENARIO.parent / "phase2.yaml"
    sc = load_scenario(path)
    params = {"scenario": str(path), "mode": "lockstep", "method": method, "contingency_max_agents": 0}
    with node_under_test(AffinePlannerNode, params) as (_node, probe, spin_until):
        maneuvers: list[ManeuverPlan] = []
        probe.create_subscription(ManeuverPlan, names.MANEUVER, maneuvers.append, qos.LATCHED)
        assert spin_until(lambda: maneuvers)
    want = make_plan(sc, method).maneuver.keyframes
    got = maneuvers[0].keyframes
    assert len(got) == len(want)
    assert (len(want) > len(sc.keyframes)) == (method == "proposed")
    for frame, kf in zip(got, want, strict=True):
        assert frame.t == kf.t
        assert list(frame.a) == np.asarray(kf.A).ravel().tolist() and list(frame.b) == np.asarray(kf.b).tolist()


@pytest.mark.ros
def test_a_standby_takes_over_when_the_re_sent_step_it_saw_answered_goes_unanswered() -> None:
    """Lockstep, two replicas: the active answered step 5 (this standby heard it), then died
    before the leaders got that answer. The virtual leader re-sends step 5; while the active
    answers each re-send the standby stays one, once the re-sends go unanswered for
    ``takeover_timeout`` it takes over and publishes step 5's sample in a newer term."""
    from affine_planner_node.node import AffinePlannerNode

    params = {
        "scenario": str(SCENARIO), "mode": "lockstep", "contingency_max_agents": 0,
        "replicas": 2, "replica": 1, "takeover_timeout": 0.3,
    }  # fmt: skip
    with node_under_test(AffinePlannerNode, params) as (node, probe, spin_until):
        mine: list[AffineTransform] = []
        probe.create_subscription(
            AffineTransform, names.AFFINE, lambda m: mine.append(m) if m.epoch > 0 else None, qos.STREAM
        )
        vl = probe.create_publisher(VirtualLeaderState, names.VIRTUAL_LEADER, qos.STREAM)
        active = probe.create_publisher(AffineTransform, names.AFFINE, qos.STREAM)
        assert spin_until(lambda: vl.get_subscription_count() >= 1 and active.get_subscription_count() >= 1)

        def answer(step: int) -> None:
            msg = AffineTransform()
            msg.step, msg.epoch = step, 0
            active.publish(msg)

        sample = _vl(5, 0.5, 0.5, 1.0, list(range(1, 8)))
        vl.publish(sample)
        answer(5)
        assert spin_until(lambda: node.answered == 5)
        for _ in range(6):  # 1.2 s of re-sends, each answered: the active is alive
            vl.publish(sample)
            spin_until(lambda: False, timeout=0.1)
            answer(5)
            spin_until(lambda: False, timeout=0.1)
        assert not node.active and not mine
        for _ in range(8):  # re-sends nobody answers: the active is gone
            vl.publish(sample)
            spin_until(lambda: bool(mine), timeout=0.25)
        assert node.active and mine, "the standby never took over"
        assert mine[0].step == 5 and mine[0].epoch > 0


@pytest.mark.ros
def test_a_stale_replicas_latched_plan_and_maneuver_are_ignored_by_a_late_joiner() -> None:
    """Terms on the latched topics (message level, no flight): a replica that took over latched
    its plan (uav7 lost) and maneuver in term 1; the stale replica of term 0 still holds its own
    latched copies, which a late joiner receives too, in any order. A standby keeps the newest
    term's: the term-0 plan (uav7 alive) and its higher maneuver revision are ignored and counted."""
    from affine_planner_node.node import AffinePlannerNode
    from formation_ros.convert import nominal_to_msg

    sc = load_scenario(SCENARIO)
    params = {"scenario": str(SCENARIO), "mode": "lockstep", "contingency_max_agents": 0, "replicas": 2, "replica": 1}
    alive = np.ones(sc.num_agents, dtype=bool)
    alive[6] = False
    replanned = ContingencyPlans(sc.nominal, sc.edges).replan(list(sc.leaders), alive)
    start = check_formation(sc.nominal, sc.edges, sc.leaders)

    def plan(epoch: int, stress, leaders, edges) -> NominalFormation:
        msg = nominal_to_msg(
            NominalFormation(), scenario=sc.name, method="proposed", agent_ids=range(1, sc.num_agents + 1),
            nominal=sc.nominal, edges=edges, leaders=leaders, stress=stress, agent_radius=sc.agent_radius,
            tracking_tolerance=sc.tracking_tolerance, dt=sc.dt, t=1.0,
        )  # fmt: skip
        msg.epoch = epoch
        return msg

    def maneuver(epoch: int, revision: int, shift: float) -> ManeuverPlan:
        msg = ManeuverPlan()
        msg.epoch, msg.revision, msg.dimension = epoch, revision, sc.dim
        frames = []
        for kf in sc.keyframes:
            frame = AffineKeyframe()
            frame.t, frame.a = float(kf.t), np.asarray(kf.A, dtype=float).ravel().tolist()
            frame.b = (np.asarray(kf.b, dtype=float) + shift).tolist()
            frames.append(frame)
        msg.keyframes = frames
        return msg

    with node_under_test(AffinePlannerNode, params) as (node, probe, spin_until):
        current = probe.create_publisher(NominalFormation, names.NOMINAL, qos.LATCHED)
        stale = probe.create_publisher(NominalFormation, names.NOMINAL, qos.LATCHED)  # a second writer
        current_m = probe.create_publisher(ManeuverPlan, names.MANEUVER, qos.LATCHED)
        stale_m = probe.create_publisher(ManeuverPlan, names.MANEUVER, qos.LATCHED)
        current.publish(plan(1, replanned.stress, replanned.leaders, replanned.edges))
        current_m.publish(maneuver(1, 1, 5.0))
        assert spin_until(lambda: not node.alive[6] and node.revision == 1)
        stale.publish(plan(0, start.stress, list(sc.leaders), list(sc.edges)))
        stale_m.publish(maneuver(0, 7, -5.0))
        assert spin_until(lambda: node.nominal_gate.stale >= 1 and node.maneuver_gate.stale >= 1)
        # the stale copies changed nothing
        assert not node.alive[6] and node.leaders == list(replanned.leaders)
        np.testing.assert_allclose(node.stress, replanned.stress, atol=1e-12)
        assert node.revision == 1
        np.testing.assert_allclose(node.maneuver.keyframes[0].b, np.asarray(sc.keyframes[0].b) + 5.0)
