"""The launcher's FlightMonitor and process layout with /formation/agent_states (K agents per process)."""

from __future__ import annotations

import os

import numpy as np
import pytest
from formation_ros.convert import agent_state_to_msg, agent_states_to_msg

from formation_msgs.msg import AgentState, AgentStateArray


@pytest.fixture
def default_context():
    import rclpy

    rclpy.init(domain_id=int(os.environ.get("ROS_DOMAIN_ID", "0")))
    try:
        yield
    finally:
        rclpy.try_shutdown()


def _state(i: int, step: int) -> AgentState:
    return agent_state_to_msg(
        AgentState(), agent_id=i, role=AgentState.ROLE_FOLLOWER, status=AgentState.STATUS_OK, step=step,
        t=0.1 * step, p=np.array([float(i), 0.0]), v=np.array([30.0, 0.0]), a=np.zeros(2), apf_force=0.0,
    )  # fmt: skip


def _states(ids, step: int) -> AgentStateArray:
    return agent_states_to_msg(AgentStateArray(), [_state(i, step) for i in ids])


@pytest.mark.parametrize(("realtime", "aggregate"), [(True, True), (True, False), (False, True)])
def test_monitor_reads_the_aggregate_in_real_time_only(default_context, realtime: bool, aggregate: bool) -> None:
    from formation_bringup.monitor import FlightMonitor

    from formation_ros import qos

    monitor = FlightMonitor(4, 2, realtime, aggregate)
    try:
        states = [s for s in monitor.subscriptions if "state" in s.topic_name]
        if realtime and aggregate:
            assert [s.topic_name for s in states] == ["/formation/agent_states"]
            assert states[0].qos_profile == qos.STREAM_OBSERVED  # the monitor wants every message, as per agent
            states[0].callback(_states([1, 2, 3, 4], 3))
            bad = _states([2], 4)
            bad.states[0].position.x = float("nan")
            states[0].callback(bad)
            assert sorted(monitor.log.states[3]) == [1, 2, 3, 4] and 4 not in monitor.log.states
            assert monitor.bad == 1
        else:
            assert [s.topic_name for s in states] == [f"/uav{i}/state" for i in range(1, 5)]
    finally:
        monitor.destroy_node()


def test_launch_aggregates_in_real_time_with_several_agents_per_process() -> None:
    from formation_bringup.commands.launch import aggregates_states, node_specs

    assert aggregates_states("realtime", 25) and not aggregates_states("realtime", 1)
    assert not aggregates_states("lockstep", 25)
    specs = {s.name: s.argv for s in node_specs("s.yaml", 50, "proposed", "realtime", agents_per_process=25)}
    for name in ("planner", "virtual_leader", "obstacles"):
        assert "aggregate_states:=true" in specs[name], name
    for name in ("agents1-25", "agents26-50"):
        assert "--aggregate-states" in specs[name] and "aggregate_states:=true" not in specs[name]
    for mode, k in (("lockstep", 25), ("realtime", 1)):
        argv = [a for s in node_specs("s.yaml", 50, "proposed", mode, agents_per_process=k) for a in s.argv]
        assert "aggregate_states:=true" not in argv and "--aggregate-states" not in argv


def test_states_behind_names_the_flying_agents_whose_last_states_are_still_on_their_way(default_context) -> None:
    from formation_bringup.monitor import FlightMonitor
    from formation_ros.convert import AgentSample

    def sample(i: int, t: float, status: int = AgentState.STATUS_OK) -> AgentSample:
        zero = np.zeros(2)
        return AgentSample(i, AgentState.ROLE_FOLLOWER, status, round(t / 0.1), t, zero, zero, zero, 0.0)

    monitor = FlightMonitor(5, 2, True, False)
    try:
        monitor.log.add_state(sample(1, 40.0))  # reached the end
        monitor.log.add_state(sample(2, 38.2))  # flying, its last samples held back by a lost one
        monitor.log.add_state(sample(3, 39.9))
        monitor.log.add_state(sample(4, 20.0))  # silent since t = 20 s: dead or lost, not waited for
        monitor.log.add_state(sample(5, 39.0, AgentState.STATUS_CRASHED))  # crashed: nothing more comes
        assert monitor.states_behind(40.0, silent_after=3.0) == [2, 3]
        monitor.log.add_state(sample(2, 38.1))  # a repaired older sample does not count as news
        monitor.log.add_state(sample(3, 40.1))
        assert monitor.states_behind(40.0, silent_after=3.0) == [2]
    finally:
        monitor.destroy_node()


def test_drain_backlog_takes_the_alarms_a_stopped_swarm_left_queued(default_context) -> None:
    """A swarm that stops before the monitor took its alarms (a reader one take per wait behind
    the others, the attack suite's missing alarm) still has every alarm in the report."""
    import time

    import rclpy
    from formation_bringup.monitor import FlightMonitor

    from formation_msgs.msg import Alarm
    from formation_ros import names, qos

    monitor = FlightMonitor(2, 2, realtime=False)
    receiver = rclpy.create_node("alarm_raiser")
    try:
        pub = receiver.create_publisher(Alarm, names.ALARMS, qos.ALARMS)
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert pub.get_subscription_count() == 1, "the monitor never matched the alarm writer"
        kinds = 40
        for k in range(kinds):  # 40 distinct alarm keys, never taken by the monitor while published
            msg = Alarm(receiver="/uav1", topic=f"/uav{k}/state", sender=f"uav{k}", reason=1, count=1)
            pub.publish(msg)
        time.sleep(0.5)  # delivered into the monitor's reader history
        receiver.destroy_node()  # the writer is gone, as after ProcessGroup.stop
        receiver = None
        assert monitor.alarms == {}  # nothing taken yet: the monitor never spun
        taken = monitor.drain_backlog(limit=10.0)
        assert taken == kinds
        assert sorted(key[2] for key in monitor.alarms) == sorted(f"uav{k}" for k in range(kinds))
        assert monitor.drain_backlog(limit=2.0) == 0  # the readers are empty
    finally:
        if receiver is not None:
            receiver.destroy_node()
        monitor.destroy_node()
