"""The ``obstacle_server`` node's parameters, declared by one
:func:`formation_ros.params.declare_all` in :class:`obstacle_server.node.ObstacleServer`.

docs/architecture.md shows this table (``python benchmarks/param_tables.py`` regenerates it).
"""

from __future__ import annotations

from formation_ros.agent_states import aggregate_states_param
from formation_ros.params import node_parameters, param


@node_parameters
class ObstacleServerParameters:
    """What ``formation launch`` (or ``--ros-args -p name:=value``) sets on the obstacle server."""

    scenario: str = param("", "scenario YAML file: its obstacles are the static/scripted ones")
    marker_rate: float = param(
        2.0,
        "greatest rate of MarkerArray updates for moving agents [Hz, wall clock]; 0 = only on obstacle changes",
        min_value=0.0,
    )
    publish_period: float = param(
        1.0, "how often to re-check the appear/vanish windows of scripted obstacles [s, run time]", min_value=0.01
    )
    marker_height: float = param(10.0, "height of the obstacle prisms drawn around z = 0 [m]", min_value=0.01)
    max_obstacles: int = param(
        1000, "largest number of obstacles kept (add requests beyond it are refused)", min_value=1
    )
    aggregate_states: bool = aggregate_states_param()
