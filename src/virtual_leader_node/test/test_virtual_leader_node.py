"""virtual_leader node, in process: maneuver and agent states in, VirtualLeaderState and /clock out.

Oracle: formation_core.virtual_leader.VirtualLeader (eq. 12 and the adaptive speed scale) fed
the same maneuver, start and forces; in lockstep the node publishes step k only once every
expected agent reported its state of step k.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from formation_core.maneuver import Maneuver
from formation_core.scenario import load_scenario
from formation_core.virtual_leader import VirtualLeader
from formation_ros.convert import agent_state_to_msg, to_time
from formation_ros.testing import node_under_test
from rosgraph_msgs.msg import Clock

from formation_msgs.msg import AffineKeyframe, AgentState, ManeuverPlan, VirtualLeaderState
from formation_ros import names, qos

SCENARIO = Path(__file__).resolve().parents[3] / "scenarios" / "phase1.yaml"
FORCES = [0.0, 0.5, 0.0, 2.0, 0.0, 0.0, 1.0]  # |f_i^p| reported by uav1..7 [m/s^2]


def _maneuver_msg(sc) -> ManeuverPlan:
    msg = ManeuverPlan()
    msg.revision = 0
    msg.dimension = sc.dim
    for kf in sc.keyframes:
        frame = AffineKeyframe()
        frame.t, frame.a, frame.b = float(kf.t), np.ravel(kf.A).tolist(), np.ravel(kf.b).tolist()
        msg.keyframes.append(frame)
    return msg


def _state(sc, i: int, step: int) -> AgentState:
    role = AgentState.ROLE_LEADER if (i - 1) in sc.leaders else AgentState.ROLE_FOLLOWER
    return agent_state_to_msg(
        AgentState(), agent_id=i, role=role, status=AgentState.STATUS_OK, step=step, t=step * sc.dt,
        p=sc.p0[i - 1], v=sc.v0[i - 1], a=np.zeros(sc.dim), apf_force=FORCES[i - 1],
    )  # fmt: skip


@pytest.mark.ros
def test_lockstep_ticks_once_every_agent_reported_and_matches_the_core() -> None:
    from virtual_leader_node.node import VirtualLeaderNode

    sc = load_scenario(SCENARIO)
    params = {"scenario": str(SCENARIO), "mode": "lockstep", "method": "proposed", "resend_period": 0.05}
    with node_under_test(VirtualLeaderNode, params) as (node, probe, spin_until):
        samples: dict[int, VirtualLeaderState] = {}
        clocks: list[float] = []
        probe.create_subscription(
            VirtualLeaderState, names.VIRTUAL_LEADER, lambda m: samples.setdefault(m.step, m), qos.STREAM
        )
        probe.create_subscription(
            Clock, names.CLOCK, lambda m: clocks.append(m.clock.sec + 1e-9 * m.clock.nanosec), qos.CLOCK
        )
        probe.create_publisher(ManeuverPlan, names.MANEUVER, qos.LATCHED).publish(_maneuver_msg(sc))
        states = {i: probe.create_publisher(AgentState, names.agent_state(i), qos.STREAM) for i in range(1, 8)}
        assert spin_until(lambda: node.maneuver is not None and node.pub.get_subscription_count() >= 1)
        for i in range(1, 7):  # six of seven: the clock must not start
            states[i].publish(_state(sc, i, 0))
        assert spin_until(lambda: len(node.states.at(0)) == 6)
        assert not samples and node.step_k == 0
        states[7].publish(_state(sc, 7, 0))
        assert spin_until(lambda: 0 in samples)
        for i in range(1, 8):
            states[i].publish(_state(sc, i, 1))
        assert spin_until(lambda: 1 in samples and max(clocks, default=-1.0) >= sc.dt - 1e-9)  # /clock after the sample

    leaders = np.mean([sc.p0[i] for i in sc.leaders], axis=0)
    core = VirtualLeader(Maneuver(sc.keyframes), sc.nominal, sc.gains, leaders, adaptive=sc.virtual_leader)
    for k in (0, 1):
        want = core.tick(k * sc.dt, sc.dt, np.array(FORCES))
        got = samples[k]
        assert list(got.agents) == list(range(1, 8))
        np.testing.assert_allclose([got.position.x, got.position.y], want.p[:2], atol=1e-9)
        np.testing.assert_allclose([got.velocity.x, got.velocity.y], want.v[:2], atol=1e-9)
        assert got.maneuver_time == pytest.approx(want.tau, abs=1e-12)
        assert got.speed_scale == pytest.approx(want.speed_scale, abs=1e-12)
    assert samples[1].speed_scale < 1.0, "a 2 m/s^2 force slows the proposed method's clock"
    assert clocks[0] == pytest.approx(0.0) and max(clocks) == pytest.approx(sc.dt)


@pytest.mark.ros
def test_real_time_late_tick_publishes_the_due_step_on_the_wall_clock(monkeypatch) -> None:
    """Real time: scenario time is wall time since step 0. A tick that comes 0.32 s after step 0
    (three periods: the loaded machine skipped two ticks) publishes step 3, with the maneuver
    advanced through steps 1 and 2 as the core does tick by tick; an early tick publishes nothing."""
    import virtual_leader_node.node as vl_module
    from virtual_leader_node.node import VirtualLeaderNode

    sc = load_scenario(SCENARIO)
    params = {"scenario": str(SCENARIO), "mode": "realtime", "method": "proposed"}
    with node_under_test(VirtualLeaderNode, params) as (node, probe, spin_until):
        published: list = []
        node._publish = lambda sample, step, agents: published.append((step, sample))
        probe.create_publisher(ManeuverPlan, names.MANEUVER, qos.LATCHED).publish(_maneuver_msg(sc))
        states = {i: probe.create_publisher(AgentState, names.agent_state(i), qos.STREAM) for i in range(1, 8)}
        for i in range(1, 8):
            states[i].publish(_state(sc, i, 0))
        assert spin_until(lambda: published)  # the node's own timer started the clock: step 0
        assert published[0][0] == 0
        start = node.started_at
        monkeypatch.setattr(vl_module.time, "monotonic", lambda: start + 0.32)
        node.realtime_tick()
        monkeypatch.setattr(vl_module.time, "monotonic", lambda: start + 0.31)
        node.realtime_tick()  # early for step 4 (due: 3, published): nothing
        steps = [k for k, _ in published]

    assert steps[-1] == 3 and steps.count(3) == 1 and node.step_k == 4
    leaders = np.mean([sc.p0[i] for i in sc.leaders], axis=0)
    core = VirtualLeader(Maneuver(sc.keyframes), sc.nominal, sc.gains, leaders, adaptive=sc.virtual_leader)
    for k in range(4):
        want = core.tick(k * sc.dt, sc.dt, np.array(FORCES))
    got = published[-1][1]
    assert got.t == pytest.approx(3 * sc.dt, abs=1e-12) and got.tau == pytest.approx(want.tau, abs=1e-12)
    np.testing.assert_allclose(got.p, want.p, atol=1e-9)


@pytest.mark.ros
def test_a_stale_planner_replicas_latched_maneuver_is_ignored() -> None:
    """Terms on the latched maneuver (message level, no flight): a planner replica that took over
    latched its maneuver in term 1; a stale replica's term-0 copy (another writer, a higher
    revision, other keyframes) reaches the virtual leader after it, as it may reach a late joiner.
    The virtual leader keeps the term-1 maneuver and counts the stale copy."""
    from virtual_leader_node.node import VirtualLeaderNode

    sc = load_scenario(SCENARIO)

    def maneuver(epoch: int, revision: int, shift: float) -> ManeuverPlan:
        msg = _maneuver_msg(sc)
        msg.epoch, msg.revision = epoch, revision
        for frame in msg.keyframes:
            frame.b = (np.asarray(frame.b) + shift).tolist()
        return msg

    params = {"scenario": str(SCENARIO), "mode": "lockstep", "method": "proposed"}
    with node_under_test(VirtualLeaderNode, params) as (node, probe, spin_until):
        current = probe.create_publisher(ManeuverPlan, names.MANEUVER, qos.LATCHED)
        stale = probe.create_publisher(ManeuverPlan, names.MANEUVER, qos.LATCHED)  # a second writer
        current.publish(maneuver(1, 1, 5.0))
        assert spin_until(lambda: node.revision == 1)
        stale.publish(maneuver(0, 7, -5.0))
        assert spin_until(lambda: node.maneuver_gate.stale >= 1)
        assert node.revision == 1 and node.maneuver_gate.newest == 1
        np.testing.assert_allclose(node.maneuver.keyframes[0].b, np.ravel(sc.keyframes[0].b) + 5.0)


@pytest.mark.ros
def test_a_real_time_standby_is_not_woken_while_the_active_publishes_and_takes_over_when_it_stops(
    monkeypatch,
) -> None:
    """What a standby costs (message level, no flight): a real-time standby's tick timer is reset
    by every sample of the active, so while the active publishes every dt it does not fire (a
    free-running timer fired once per sample); once the samples stop it fires every
    takeover_timeout / 10 (the largest fraction not above 2 dt) and takes over in the next term,
    then ticks at dt as an active. takeover_timeout is 2 s, not the launcher's real-time 0.3 s,
    so that this process stalling on a loaded machine is not a dead active to the standby."""
    from virtual_leader_node.node import VirtualLeaderNode

    ticks: list[float] = []
    tick = VirtualLeaderNode.realtime_tick

    def counted(self) -> None:
        ticks.append(time.monotonic())
        tick(self)

    monkeypatch.setattr(VirtualLeaderNode, "realtime_tick", counted)
    sc = load_scenario(SCENARIO)
    params = {
        "scenario": str(SCENARIO), "mode": "realtime", "method": "proposed",
        "replicas": 2, "replica": 1, "takeover_timeout": 2.0,
    }  # fmt: skip
    with node_under_test(VirtualLeaderNode, params) as (node, probe, spin_until):
        assert node.tick_timer.timer_period_ns == round(0.2e9)  # 2.0 s / 10: the largest not above 2 dt
        probe.create_publisher(ManeuverPlan, names.MANEUVER, qos.LATCHED).publish(_maneuver_msg(sc))
        assert spin_until(lambda: node.maneuver is not None)
        active = probe.create_publisher(VirtualLeaderState, names.VIRTUAL_LEADER, qos.STREAM)
        assert spin_until(lambda: node.count_publishers(names.VIRTUAL_LEADER) >= 2)
        samples = 20
        first = None
        for k in range(samples):
            msg = VirtualLeaderState()
            msg.header.stamp = to_time(k * sc.dt)
            msg.step, msg.maneuver_time, msg.speed_scale, msg.epoch = k, k * sc.dt, 1.0, 0
            msg.agents = list(range(1, sc.num_agents + 1))
            active.publish(msg)
            assert spin_until(lambda k=k: node._newest is not None and node._newest[0].step == k)
            first = len(ticks) if first is None else first
            deadline = time.monotonic() + sc.dt
            while time.monotonic() < deadline:
                spin_until(lambda: False, timeout=deadline - time.monotonic())
        following = len(ticks) - first
        assert not node.active
        assert spin_until(lambda: node.active, timeout=10.0), "the standby never took over"
        silent = ticks[-1] - node.heard_at
        period = node.tick_timer.timer_period_ns

    assert following <= samples // 4, f"the standby's timer fired {following} times in {samples} samples"
    assert node.epoch == 1 and node.step_k >= samples
    assert silent >= 2.0 - 1e-6  # its turn (rank 1 after rank 0's term 0) x takeover_timeout
    assert period == round(sc.dt * 1e9)  # an active ticks every dt
