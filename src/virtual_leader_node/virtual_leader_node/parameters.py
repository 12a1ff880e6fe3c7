"""The ``virtual_leader`` node's parameters, declared by one
:func:`formation_ros.params.declare_all` in :class:`virtual_leader_node.node.VirtualLeaderNode`.

docs/architecture.md shows this table (``python benchmarks/param_tables.py`` regenerates it).
"""

from __future__ import annotations

from formation_ros.agent_states import aggregate_states_param
from formation_ros.params import node_parameters, param


@node_parameters
class VirtualLeaderParameters:
    """What ``formation launch`` (or ``--ros-args -p name:=value``) sets on the virtual leader."""

    scenario: str = param("", "scenario YAML file (gains, dt, duration, agents)")
    method: str = param(
        "proposed", "proposed: adaptive speed scale; affine: never slows", choices=("proposed", "affine")
    )
    mode: str = param("lockstep", "time mode", choices=("lockstep", "realtime"))
    startup_timeout: float = param(120.0, "lockstep: wait this long for every agent's first state [s]", min_value=0.1)
    agent_timeout: float = param(3.0, "lockstep: drop an agent silent for this long during a step [s]", min_value=0.01)
    resend_period: float = param(0.25, "lockstep: re-send the current sample while waiting [s]", min_value=0.01)
    neighbour_timeout: float = param(1.0, "real time: ignore an agent's force when older than this [s]", min_value=0.0)
    max_rate: float = param(
        0.0, "lockstep: at most this many steps per wall second (0 = as fast as possible)", min_value=0.0
    )
    wait_for_subscribers: int = param(
        0,
        "do not start the clock before this many subscriptions match /formation/virtual_leader (the "
        "launcher counts its agents, the planner and its recorders, so nobody misses the first steps)",
        min_value=0,
    )
    aggregate_states: bool = aggregate_states_param()
    replicas: int = param(
        1,
        "virtual-leader replicas of the run (1: a single node, no standby logic, as before replication)",
        min_value=1,
    )
    replica: int = param(
        0,
        "this replica's rank: 0 starts active, r > 0 starts as a standby that shadows the active's steps",
        min_value=0,
    )
    takeover_timeout: float = param(
        1.0,
        "lockstep standby: take over once no sample came from the active for this long, times the "
        "standby's place after the active's rank (1, 2, ...) [s] "
        "(the active re-sends every resend_period while it waits, so silence means death)",
        min_value=0.05,
    )
    rejoin: bool = param(
        False,
        "restarted (formation launch --respawn, or by hand): start as a standby whatever the rank and take the "
        "current state (maneuver time, speed scale, step, the agents counted) from the active replica's samples, "
        "never from step 0 (needs replicas > 1)",
    )
