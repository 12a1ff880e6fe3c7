"""The ``agent`` node's parameters (namespace ``/uav<id>``), declared by one
:func:`formation_ros.params.declare_all` in :class:`agent_node.node.AgentNode`.

docs/architecture.md shows this table (``python benchmarks/param_tables.py`` regenerates it).
The control law "proposed (eq. 19)" is that of the seed paper, "Affine Formation Maneuver
Control for Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

from formation_ros.params import node_parameters, param


@node_parameters
class AgentParameters:
    """What ``formation launch`` (or ``--ros-args -p name:=value``) sets on one agent."""

    agent_id: int = param(1, "1-based id of this UAV (namespace /uav<id>)", min_value=1)
    scenario: str = param("", "scenario YAML file: initial state, limits, gains, dt")
    method: str = param(
        "proposed", "control law: proposed (eq. 19) or affine (baseline)", choices=("proposed", "affine")
    )
    mode: str = param("lockstep", "time mode", choices=("lockstep", "realtime"))
    plant: str = param(
        "ideal",
        "ideal: integrate the double integrator with RK4; external: state from /uav<id>/vehicle_state",
        choices=("ideal", "external"),
    )
    track_kp: float = param(
        0.0,
        "plant: external: plan tracking (deviation D20): fly the plan as on the ideal plant and command its "
        "acceleration plus kp (p_plan - p) + kv (v_plan - v) [1/s^2] (real time: from the newest vehicle_state "
        "extrapolated to the plan's time); 0 with track_kv 0: off",
        min_value=0.0,
        max_value=100.0,
    )
    track_kv: float = param(0.0, "plan tracking: velocity gain kv [1/s]", min_value=0.0, max_value=100.0)
    track_limit: float = param(3.0, "plan tracking: bound on the correction [m/s^2]", min_value=1e-6, max_value=1e3)
    track_clip_along: bool = param(
        False, "plan tracking: clip the command's along-track part to the scenario's limits.u_along (D19)"
    )
    track_sep_distance: float = param(
        0.0,
        "plan tracking: separation between the aircraft on the neighbours' measured vehicle_state "
        "(deviation D21): the distance it starts to act at [m]; it stops pairs at 2 agent_radius; 0: off",
        min_value=0.0,
        max_value=1e4,
    )
    track_sep_lag: float = param(
        0.0,
        "plan tracking, D21: the aircraft's acceleration lag the separation allows for [s]",
        min_value=0.0,
        max_value=10.0,
    )
    role: str = param(
        "auto",
        "auto: from the planner's leaders; leader/follower: expected role (checked)",
        choices=("auto", "leader", "follower"),
    )
    neighbour_timeout: float = param(1.0, "real time: drop a neighbour silent for this long [s]", min_value=0.0)
    resend_period: float = param(0.25, "lockstep: re-send the current state while waiting [s]", min_value=0.01)
    vl_timeout: float = param(
        3.0,
        "no virtual-leader message (lockstep re-sends included) for this long: no replica is left (longer "
        "than the replicas' takeover, takeover_timeout x (replicas - 1)); the agent says so, reports DEGRADED "
        "and flies on without it [s, wall clock]",
        min_value=0.1,
    )
    dead_reckon_time: float = param(
        3.0,
        "with no virtual leader left: fly the last plan, the virtual leader dead-reckoned from its last sample, "
        "for this long, then the scenario's safe_end (formation_core.safe_end) [s, scenario time]",
        min_value=0.0,
    )
