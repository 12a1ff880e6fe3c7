"""/formation/agent_states: AgentStateArray conversion, and the swarm-wide nodes' subscriptions."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from formation_ros.agent_states import subscribe_agent_states
from formation_ros.convert import (
    BadMessage,
    agent_state_from_msg,
    agent_state_to_msg,
    agent_states_from_msg,
    agent_states_to_msg,
)

from formation_msgs.msg import AgentState, AgentStateArray
from formation_ros import qos


def _state(agent_id: int, t: float, p=(1.0, 2.0)) -> AgentState:
    return agent_state_to_msg(
        AgentState(),
        agent_id=agent_id,
        role=AgentState.ROLE_FOLLOWER,
        status=AgentState.STATUS_OK,
        step=round(t * 10),
        t=t,
        p=np.array(p),
        v=np.array([30.0, 0.5]),
        a=np.array([0.1, -0.2]),
        apf_force=0.25,
    )


def test_an_array_carries_each_state_as_published() -> None:
    states = [_state(i, 0.1 * i) for i in (3, 4, 5)]
    msg = agent_states_to_msg(AgentStateArray(), states)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 500_000_000)  # the latest stamp
    assert msg.header.frame_id == "map"
    samples, errors = agent_states_from_msg(msg, 2, 7)
    assert errors == []
    for sample, state in zip(samples, states, strict=True):
        one = agent_state_from_msg(state, 2, 7)
        assert sample.agent_id == one.agent_id and sample.step == one.step and sample.t == one.t
        np.testing.assert_array_equal(sample.p, one.p)
        np.testing.assert_array_equal(sample.v, one.v)
        np.testing.assert_array_equal(sample.a, one.a)
    empty = agent_states_to_msg(AgentStateArray(), [])
    assert empty.states == [] and empty.header.stamp.sec == 0 and agent_states_from_msg(empty, 2) == ([], [])


def test_a_bad_element_costs_only_itself() -> None:
    states = [_state(1, 0.1), _state(2, 0.1, p=(math.nan, 0.0)), _state(9, 0.1), _state(1, 0.2)]
    samples, errors = agent_states_from_msg(agent_states_to_msg(AgentStateArray(), states), 2, 7)
    assert [s.agent_id for s in samples] == [1]
    assert [e.field for e in errors] == ["states[1].position", "states[2].agent_id", "states[3].agent_id"]
    assert "must be finite" in str(errors[0]) and "must be in 1..7" in str(errors[1]) and "twice" in str(errors[2])


@pytest.mark.parametrize(
    ("value", "message"),
    [(math.nan, "must be finite"), (math.inf, "must be finite"), (-2e7, r"magnitude above 1e\+07")],
)
def test_state_validation_names_the_field_as_before(value: float, message: str) -> None:
    with pytest.raises(BadMessage, match=message) as err:
        agent_state_from_msg(_state(1, 0.0, p=(0.0, value)), 2)
    assert err.value.field == "position"
    sample = agent_state_from_msg(_state(1, 0.0, p=(1e7, -1e7)), 2)  # the limit itself is accepted
    assert sample.p.dtype == float and sample.p.tolist() == [1e7, -1e7]


@pytest.fixture
def node():
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "0")))
    n = rclpy.create_node("agent_states_test", context=ctx)
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_per_agent_subscriptions_by_default_and_in_lockstep(node) -> None:
    subscribe_agent_states(node, 3, lambda m: None, qos.STREAM_FRESHEST)
    subscribe_agent_states(node, 2, lambda m: None, qos.STREAM, aggregate=True, realtime=False)
    topics = [s.topic_name for s in node.subscriptions]
    assert topics == ["/uav1/state", "/uav2/state", "/uav3/state", "/uav1/state", "/uav2/state"]


def test_aggregate_subscription_hands_every_element_to_the_state_callback(node) -> None:
    got: list[int] = []
    subscribe_agent_states(node, 50, lambda m: got.append(m.agent_id), qos.STREAM_FRESHEST, aggregate=True)
    (sub,) = list(node.subscriptions)
    assert sub.topic_name == "/formation/agent_states" and sub.msg_type is AgentStateArray
    assert sub.qos_profile == qos.AGGREGATE_FRESHEST
    sub.callback(agent_states_to_msg(AgentStateArray(), [_state(i, 0.0) for i in (4, 5, 6)]))
    assert got == [4, 5, 6]
