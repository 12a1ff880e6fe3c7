"""Every topic, service and node name of the formation stack (docs/architecture.md).

Agents live in the namespace ``/uav<id>`` (1-based ids as in scenario files); swarm-wide
topics live under ``/formation``. Nothing else in the stack spells a topic name.
"""

from __future__ import annotations

FORMATION_NS = "/formation"

# Swarm-wide topics
NOMINAL = f"{FORMATION_NS}/nominal"  # formation_msgs/NominalFormation, latched
MANEUVER = f"{FORMATION_NS}/maneuver"  # formation_msgs/ManeuverPlan, latched
AFFINE = f"{FORMATION_NS}/affine"  # formation_msgs/AffineTransform, per step
VIRTUAL_LEADER = f"{FORMATION_NS}/virtual_leader"  # formation_msgs/VirtualLeaderState, per step
OBSTACLES = f"{FORMATION_NS}/obstacles"  # formation_msgs/ObstacleArray, latched
MARKERS = f"{FORMATION_NS}/markers"  # visualization_msgs/MarkerArray, latched
METRICS = f"{FORMATION_NS}/metrics"  # formation_msgs/FormationMetrics, per step
CLOCK = "/clock"  # rosgraph_msgs/Clock, lockstep mode only
#: formation_msgs/AgentStateArray: one message per agent host (K agents per process) and real-time
#: tick, the same samples as its agents' /uav<i>/state (read with parameter aggregate_states)
AGENT_STATES = f"{FORMATION_NS}/agent_states"
#: formation_msgs/Alarm: messages a node refused (unsigned, forged, replayed, implausible; formation_ros.auth)
ALARMS = f"{FORMATION_NS}/alarms"

# Services
ADD_OBSTACLE = f"{FORMATION_NS}/add_obstacle"
REMOVE_OBSTACLE = f"{FORMATION_NS}/remove_obstacle"
LIST_OBSTACLES = f"{FORMATION_NS}/list_obstacles"
SET_MANEUVER = f"{FORMATION_NS}/set_maneuver"

# Node names
PLANNER_NODE = "affine_planner"
VIRTUAL_LEADER_NODE = "virtual_leader"
OBSTACLE_SERVER_NODE = "obstacle_server"
CLOCK_NODE = "lockstep_clock"
AGENT_NODE = "agent"
BRIDGE_NODE = "mavlink_bridge"


def agent_namespace(agent_id: int) -> str:
    """``/uav<id>`` for a 1-based agent id."""
    if agent_id < 1:
        raise ValueError(f"agent_id: must be >= 1 (ids are 1-based), got {agent_id}")
    return f"/uav{agent_id}"


def agent_state(agent_id: int) -> str:
    """formation_msgs/AgentState of one UAV, published by its agent node (or bridge)."""
    return f"{agent_namespace(agent_id)}/state"


def agent_command(agent_id: int) -> str:
    """formation_msgs/AccelCommand (signed): the commanded (saturated) acceleration u_i [m/s^2]."""
    return f"{agent_namespace(agent_id)}/cmd_accel"


def vehicle_state(agent_id: int) -> str:
    """formation_msgs/AgentState measured by the vehicle (MAVLink bridge), for plant: external."""
    return f"{agent_namespace(agent_id)}/vehicle_state"


def attitude_setpoint(agent_id: int) -> str:
    """formation_msgs/AttitudeSetpoint sent to the autopilot by the MAVLink bridge."""
    return f"{agent_namespace(agent_id)}/attitude_setpoint"
