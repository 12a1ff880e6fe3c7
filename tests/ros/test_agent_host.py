"""Several agents per process (``agent_node.host``, ``formation launch --agents-per-process K``):
the launcher's process layout, and one host's nodes, shared subscriptions and in-process
delivery, checked in this process without starting a swarm (the multi-process lockstep check
with K = 3 is in test_distributed.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "contrast.yaml"  # 7 agents
pytestmark = pytest.mark.ros


def test_process_layout_of_agents_per_process() -> None:
    from formation_bringup.commands.launch import agent_groups, node_specs

    assert agent_groups(7, 3) == [[1, 2, 3], [4, 5, 6], [7]]
    assert agent_groups(7, 10) == [list(range(1, 8))]
    one = node_specs("s.yaml", 7, "proposed", "lockstep", observers=1)
    assert [s.name for s in one][3:] == [f"uav{i}" for i in range(1, 8)]
    assert "wait_for_subscribers:=9" in one[1].argv  # 7 agents, the planner, the monitor
    three = node_specs("s.yaml", 7, "proposed", "realtime", observers=1, agents_per_process=3)
    assert [s.name for s in three][3:] == ["agents1-3", "agents4-6", "agents7-7"]
    assert "wait_for_subscribers:=5" in three[1].argv  # one subscription per agent process
    host = three[3].argv
    assert host[1:5] == ["-m", "agent_node.host", "--agents", "1-3"]
    assert "mode:=realtime" in host and "plant:=ideal" in host and not any("agent_id" in a for a in host)
    assert "--aggregate-states" in host  # real time: /formation/agent_states (formation_ros.agent_states)
    assert "aggregate_states:=true" in three[0].argv and "--aggregate-states" not in one[3].argv


def test_agent_ids_parse_and_format() -> None:
    import argparse

    from agent_node.host import format_ids, parse_ids

    assert parse_ids("1-3,7") == [1, 2, 3, 7]
    assert format_ids([7, 1, 3, 2]) == "1-3,7"
    for bad in ("", "0-2", "3-1", "1,1", "a"):
        with pytest.raises(argparse.ArgumentTypeError):
            parse_ids(bad)


@pytest.fixture
def ros_context() -> Iterator[object]:
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "0")))
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def _host(ctx, ids: list[int], timers: str = "shared", mode: str = "lockstep", aggregate: bool = False):
    from agent_node.host import agent_cli_args
    from agent_node.node import AgentNode
    from agent_node.shared_inputs import SharedInputs

    inputs = SharedInputs(ids, timers=timers, aggregate=aggregate)
    params = ["-p", f"scenario:={SCENARIO}", "-p", f"mode:={mode}"]
    nodes = [AgentNode(inputs, cli_args=[*agent_cli_args(i), *params], context=ctx) for i in ids]
    return inputs, nodes


def test_a_host_shares_one_set_of_subscriptions_and_delivers_in_process(ros_context) -> None:
    from formation_core.scenario import load_scenario
    from formation_ros.convert import agent_state_to_msg

    from formation_msgs.msg import AgentState

    inputs, nodes = _host(ros_context, [1, 2, 3])
    try:
        # The same nodes as three agent processes: "agent" in /uav1../uav3, each with its agent_id.
        assert [(n.get_name(), n.get_namespace(), n.agent_id) for n in nodes] == [
            ("agent", f"/uav{i}", i) for i in (1, 2, 3)
        ]
        topics = sorted(s.topic_name for s in nodes[0].subscriptions)
        shared = ["/formation/affine", "/formation/nominal", "/formation/obstacles", "/formation/virtual_leader"]
        assert topics == sorted([*shared, *(f"/uav{j}/state" for j in (4, 5, 6, 7))])
        assert not list(nodes[1].subscriptions) and not list(nodes[2].subscriptions)
        assert [len(list(n.timers)) for n in nodes] == [1, 0, 0]  # one shared timer
        for n in nodes:  # every agent's own topics are still published by its own node
            assert sorted(p.topic_name for p in n.publishers if "/uav" in p.topic_name) == [
                f"/uav{n.agent_id}/cmd_accel",
                f"/uav{n.agent_id}/state",
            ]

        # Each agent published its state 0 at start-up: the other local agents hold it, as sent.
        p0 = load_scenario(SCENARIO).p0
        for n in nodes:
            held = n.states.at(0)
            assert sorted(held) == sorted({1, 2, 3} - {n.agent_id})
            for j, sample in held.items():
                np.testing.assert_array_equal(sample.p, p0[j - 1])

        # A remote state is converted once and handed to all three; a local id on a remote topic is not.
        msg = AgentState()
        agent_state_to_msg(
            msg, agent_id=5, role=AgentState.ROLE_FOLLOWER, status=AgentState.STATUS_OK, step=0, t=0.0,
            p=np.array([1.0, 2.0]), v=np.array([3.0, 4.0]), a=np.zeros(2), apf_force=0.0,
        )  # fmt: skip
        inputs.on_state(msg)
        assert all(n.states.get(0, 5) is nodes[0].states.get(0, 5) is not None for n in nodes)
        msg.agent_id = 2
        inputs.on_state(msg)
        assert inputs.dropped == {"state": 1}

        # In lockstep the shared timer re-sends every local agent's state.
        nodes[0].states.drop_source(3)
        inputs.tick()
        assert nodes[0].states.get(0, 3) is not None
    finally:
        for n in nodes:
            n.destroy_node()


def test_real_time_agents_share_one_table_and_only_the_first_node_is_busy(ros_context) -> None:
    from formation_ros.convert import agent_state_to_msg

    from formation_msgs.msg import AgentState

    inputs, nodes = _host(ros_context, [1, 2, 3], mode="realtime")
    try:
        assert all(n.states is inputs.states for n in nodes)  # one freshest-state table per process
        assert sorted(inputs.states.latest) == [1, 2, 3]  # the local agents' start-up states
        msg = AgentState()
        agent_state_to_msg(
            msg, agent_id=6, role=AgentState.ROLE_FOLLOWER, status=AgentState.STATUS_OK, step=4, t=0.4,
            p=np.array([1.0, 2.0]), v=np.array([3.0, 4.0]), a=np.zeros(2), apf_force=0.0,
        )  # fmt: skip
        inputs.on_state(msg)
        assert inputs.states.latest[6][0] == 4
        # The flight runs on the first node (subscriptions, shared timer); the others only serve
        # parameters and are spun apart by the host (formation_ros.run.spin_nodes).
        assert [inputs.is_quiet(n) for n in nodes] == [False, True, True]
    finally:
        for n in nodes:
            n.destroy_node()


def _feed_flight(inputs, k: int = 0) -> None:
    """The planner's plan, the virtual leader's and the affine sample of step ``k``, as the hub gets them."""
    from formation_core.scenario import load_scenario
    from formation_core.simulator import make_plan
    from formation_core.virtual_leader import VirtualLeader
    from formation_ros.convert import affine_to_msg, nominal_to_msg, virtual_leader_to_msg

    from formation_msgs.msg import AffineTransform, NominalFormation, VirtualLeaderState

    sc = load_scenario(SCENARIO)
    plan = make_plan(sc, "proposed")
    nominal = nominal_to_msg(
        NominalFormation(), scenario=sc.name, method="proposed", agent_ids=range(1, 8), nominal=sc.nominal,
        edges=sc.edges, leaders=sc.leaders, stress=plan.law.stress, agent_radius=sc.agent_radius,
        tracking_tolerance=sc.tracking_tolerance, dt=sc.dt, t=0.0,
    )  # fmt: skip
    inputs.on_nominal(nominal)
    vl = VirtualLeader(plan.maneuver, sc.nominal, sc.gains, np.mean(sc.p0[list(sc.leaders)], axis=0))
    sample = vl.tick(k * sc.dt, sc.dt, np.zeros(1))
    msg = virtual_leader_to_msg(VirtualLeaderState(), step=k, sample=sample)
    msg.agents = list(range(1, 8))
    inputs.on_virtual_leader(msg)
    affine = plan.maneuver.time_warped(sample.tau, sample.speed_scale)
    msg = affine_to_msg(AffineTransform(), step=k, t=k * sc.dt, tau=sample.tau, speed_scale=1.0, sample=affine)
    inputs.on_affine(msg)


@pytest.mark.parametrize("stepping", ["together", "in-turn"])
def test_real_time_tick_steps_every_local_agent(ros_context, monkeypatch, stepping: str) -> None:
    import time

    import agent_node.shared_inputs as shared

    calls = []
    real = shared.step_together
    monkeypatch.setattr(shared, "step_together", lambda cores, *a: calls.append(len(cores)) or real(cores, *a))
    from agent_node.host import agent_cli_args
    from agent_node.node import AgentNode

    inputs = shared.SharedInputs([1, 2, 3], stepping=stepping)
    params = ["-p", f"scenario:={SCENARIO}", "-p", "mode:=realtime"]
    nodes = [AgentNode(inputs, cli_args=[*agent_cli_args(i), *params], context=ros_context) for i in (1, 2, 3)]
    try:
        for n in nodes:
            n.undiscovered = []  # discovery is not what this test is about (see ready_to_fly)
        # A fake steady clock: the first tick comes at the instant the virtual leader's sample
        # arrived (on a loaded machine a real one can come 0.02 s later, and that tick steps too)
        clock = [1000.0]
        monkeypatch.setattr(time, "monotonic", lambda: clock[0])
        _feed_flight(inputs)
        start = [n.core.p.copy() for n in nodes]
        inputs.tick()  # starts the flight clock of each agent
        clock[0] += 0.1
        views = []
        for n in nodes:
            monkeypatch.setattr(n, "_neighbours", lambda *a, n=n, **k: views.append(n.agent_id) or {})
        inputs.tick()  # one step of about 0.1 s
        assert [n.step_k for n in nodes] == [1, 1, 1]
        # Together, only the first agent of the group builds the neighbour view the group's step reads.
        assert views == ([1] if stepping == "together" else [1, 2, 3])
        assert all(not np.array_equal(n.core.p, p0) for n, p0 in zip(nodes, start, strict=True))
        assert sorted(inputs.states.latest[i][0] for i in (1, 2, 3)) == [1, 1, 1]  # published, shared
        assert calls == ([3] if stepping == "together" else [])  # one vectorised call for the three
    finally:
        for n in nodes:
            n.destroy_node()


def test_per_agent_timers(ros_context) -> None:
    inputs, nodes = _host(ros_context, [6, 7], timers="per-agent", mode="realtime")
    try:
        assert [len(list(n.timers)) for n in nodes] == [1, 1]
        assert all(n.realtime for n in nodes)
        assert not any(inputs.is_quiet(n) for n in nodes)  # every node has its own timer to run
    finally:
        for n in nodes:
            n.destroy_node()


def test_one_agent_per_process_keeps_its_own_subscriptions(ros_context) -> None:
    from agent_node.host import agent_cli_args
    from agent_node.node import AgentNode

    node = AgentNode(cli_args=[*agent_cli_args(4), "-p", f"scenario:={SCENARIO}"], context=ros_context)
    try:
        assert node.inputs is None
        assert len(list(node.subscriptions)) == 4 + 6 and len(list(node.timers)) == 1
    finally:
        node.destroy_node()


def test_host_refuses_a_bad_configuration_in_one_line() -> None:
    cmd = [sys.executable, "-m", "agent_node.host", "--agents", "6-8", "--ros-args", "-p", f"scenario:={SCENARIO}"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert run.returncode == 2, run.stderr
    assert "agent_host [6-8]: error:" in run.stderr and "8 > number of agents 7" in run.stderr
    assert "Traceback" not in run.stderr


def _state_msg(agent_id: int, step: int):
    from formation_ros.convert import agent_state_to_msg

    from formation_msgs.msg import AgentState

    return agent_state_to_msg(
        AgentState(), agent_id=agent_id, role=AgentState.ROLE_FOLLOWER, status=AgentState.STATUS_OK, step=step,
        t=0.1 * step, p=np.array([1.0, 2.0]), v=np.array([30.0, 0.0]), a=np.zeros(2), apf_force=0.0,
    )  # fmt: skip


def test_real_time_host_publishes_and_reads_the_aggregate(ros_context) -> None:
    from formation_core.errors import FormationError
    from formation_ros.convert import agent_states_to_msg

    from formation_msgs.msg import AgentStateArray

    inputs, nodes = _host(ros_context, [1, 2, 3], mode="realtime", aggregate=True)
    try:
        topics = sorted(s.topic_name for s in nodes[0].subscriptions)
        shared = ["/formation/affine", "/formation/nominal", "/formation/obstacles", "/formation/virtual_leader"]
        assert topics == sorted([*shared, "/formation/agent_states"])  # no remote /uav<j>/state
        assert any(p.topic_name == "/formation/agent_states" for p in nodes[0].publishers)
        sent = []
        inputs._pub_states.publish = lambda m: sent.append([(s.agent_id, s.step) for s in m.states])
        for n in nodes:
            n.undiscovered = []
        inputs.tick()  # before the flight every agent reports (DEGRADED): one message for the three
        assert sent == [[(1, 0), (2, 0), (3, 0)]]

        before = dict(inputs.states.latest)
        inputs.on_states(agent_states_to_msg(AgentStateArray(), [_state_msg(1, 0), _state_msg(2, 0)]))  # our own
        assert inputs.states.latest == before and not inputs.dropped
        inputs.on_states(agent_states_to_msg(AgentStateArray(), [_state_msg(5, 4), _state_msg(6, 4)]))
        assert inputs.states.latest[5][0] == 4 and inputs.states.latest[6][0] == 4
        inputs.on_states(agent_states_to_msg(AgentStateArray(), [_state_msg(2, 9), _state_msg(7, 9)]))
        assert inputs.states.latest[7][0] == 9 and inputs.dropped == {"state": 1}  # uav2 runs here
    finally:
        for n in nodes:
            n.destroy_node()
    with pytest.raises(FormationError, match="shared timer"):
        inputs.__class__([1], timers="per-agent", aggregate=True)


def test_lockstep_host_ignores_aggregate(ros_context) -> None:
    inputs, nodes = _host(ros_context, [1, 2, 3], aggregate=True)
    try:
        topics = {s.topic_name for s in nodes[0].subscriptions}
        assert "/formation/agent_states" not in topics and "/uav4/state" in topics
        assert inputs._pub_states is None
    finally:
        for n in nodes:
            n.destroy_node()
