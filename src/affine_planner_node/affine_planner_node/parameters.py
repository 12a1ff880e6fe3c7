"""The ``affine_planner`` node's parameters, declared by one
:func:`formation_ros.params.declare_all` in :class:`affine_planner_node.node.AffinePlannerNode`.

docs/architecture.md shows this table (``python benchmarks/param_tables.py`` regenerates it).
"""

from __future__ import annotations

from formation_ros.agent_states import aggregate_states_param
from formation_ros.params import node_parameters, param


@node_parameters
class PlannerParameters:
    """What ``formation launch`` (or ``--ros-args -p name:=value``) sets on the planner."""

    scenario: str = param("", "scenario YAML file (formation, leaders, maneuver)")
    method: str = param("proposed", "control law the agents run", choices=("proposed", "affine"))
    mode: str = param("lockstep", "time mode", choices=("lockstep", "realtime"))
    loss_timeout: float = param(
        1.0,
        "real time: re-plan without an agent silent for this long; it rejoins when heard again [s]",
        min_value=0.1,
    )
    contingency_max_agents: int = param(
        32,
        "solve the re-plan of every single-agent loss at start-up up to this many agents (0: never)",
        min_value=0,
    )
    aggregate_states: bool = aggregate_states_param()
    replicas: int = param(
        1, "planner replicas of the run (1: a single node, no standby logic, as before replication)", min_value=1
    )
    replica: int = param(
        0,
        "this replica's rank: 0 starts active, r > 0 starts as a standby that plans in shadow, unpublished",
        min_value=0,
    )
    takeover_timeout: float = param(
        1.0,
        "standby: take over once the active has not answered a virtual-leader step for this long, times "
        "the standby's place after the active's rank (1, 2, ...) [s]",
        min_value=0.05,
    )
    rejoin: bool = param(
        False,
        "restarted (formation launch --respawn, or by hand): start as a standby whatever the rank and take the "
        "current plan (stress, leaders, who is alive) and maneuver from the active's latched messages, never "
        "the scenario's start (needs replicas > 1)",
    )
