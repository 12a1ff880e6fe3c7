"""How a swarm-wide node hears every agent's state: N ``/uav<i>/state`` topics, or the aggregate.

The planner, the virtual leader, the obstacle server and the launcher's monitor each need the
state of every agent. By default they subscribe to every ``/uav<i>/state``: N deliveries per
period, each a DDS reception, a rebuilt wait set and a Python callback — 500 callbacks a second
per node for 50 agents at 10 Hz, which on two cores cost as much as the agents themselves.

Agent hosts (``agent_node.host --aggregate-states``, ``formation launch --agents-per-process K``
in real time) also publish what their K agents published during one tick as a single
``/formation/agent_states`` (formation_msgs/AgentStateArray). With ``aggregate_states`` a node
subscribes to that topic only, and hands every element to the very callback a ``/uav<i>/state``
message goes to: the same conversion, validation and bookkeeping, N / K times fewer deliveries.
Real time only; in lockstep the per-agent topics are read (the hosts publish no aggregate there).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.qos import QoSProfile

from formation_msgs.msg import AgentState, AgentStateArray
from formation_ros import auth, names, qos
from formation_ros.params import param

#: What the ``aggregate_states`` parameter of the swarm-wide nodes says.
PARAMETER_DESCRIPTION = (
    "real time: read the agents' states from /formation/agent_states (one message per agent host and tick, "
    "formation launch --agents-per-process K > 1) instead of subscribing to every /uav<i>/state"
)


def aggregate_states_param() -> Any:
    """The ``aggregate_states`` field (default false) of a swarm-wide node's parameter table
    (:func:`formation_ros.params.node_parameters`)."""
    return param(False, PARAMETER_DESCRIPTION)


def subscribe_agent_states(
    node: Node,
    num_agents: int,
    on_state: Callable[[AgentState], None],
    per_agent_qos: QoSProfile,
    aggregate: bool = False,
    realtime: bool = True,
    aggregate_qos: QoSProfile = qos.AGGREGATE_FRESHEST,
    defer: auth.Deferral | None = None,
) -> None:
    """Subscribe ``node`` so that ``on_state`` gets every agent's AgentState.

    ``aggregate`` and ``realtime``: one subscription to ``/formation/agent_states``
    (``aggregate_qos``, default :data:`formation_ros.qos.AGGREGATE_FRESHEST`), each element of each message passed to
    ``on_state`` in order; otherwise one subscription per ``/uav<i>/state``, i = 1..num_agents,
    with ``per_agent_qos``. ``defer``: held undecoded while it defers (:class:`formation_ros.auth.Deferral`:
    a standby replica).
    """
    if aggregate and realtime:

        def on_states(msg: AgentStateArray) -> None:
            for state in msg.states:
                on_state(state)

        auth.subscription(node, AgentStateArray, names.AGENT_STATES, on_states, aggregate_qos, defer=defer)
        return
    for j in range(1, num_agents + 1):
        auth.subscription(node, AgentState, names.agent_state(j), on_state, per_agent_qos, defer=defer)
