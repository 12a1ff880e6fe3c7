"""Container for one simulated or recorded flight.

The batch simulator fills it, ``formation launch`` fills it from what the
nodes published, and ``formation analyze`` fills it from a bag; metrics and
figures are computed from it alone, so every path reports identically.

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class FlightRecord:
    """Time histories of a flight, sampled on a common grid of K steps.

    Shapes: N agents, d dimensions (2 or 3), K samples (t[0] = start).

    Attributes:
        t: (K,) sample times [s].
        p: (K, N, d) agent positions [m], world frame.
        v: (K, N, d) agent velocities [m/s].
        u: (K, N, d) effective accelerations [m/s^2]: row k is the RK4 mean slope of the
            velocity over [t[k], t[k+1]] (eqs. 16-17), the acceleration the agent reports
            with its next state (last row repeats; zero for crashed agents).
        p_star: (K, N, d) planned positions p_i*(t) = A(t) r_i + b(t) (eq. 22).
        v_star: (K, N, d) planned velocities.
        crashed: (K, N) bool, True from the step an agent collided (it then
            stops and no longer counts for tracking).
        leaders: 0-based indices of the leader agents.
        vl_p: (K, d) virtual-leader position (eq. 12).
        vl_v: (K, d) virtual-leader velocity.
        speed_scale: (K,) maneuver speed scale applied by the virtual leader.
        obstacles: obstacle objects (formation_core.obstacles) of the scenario,
            including sudden ones; use their activity window to draw them.
        nominal: (N, d) nominal configuration r.
        edges: 0-based undirected edges of the formation graph.
        agent_radius: collision radius of one agent [m].
        tracking_tolerance: e_xmax [m] used by the track-accuracy metric.
        meta: free-form (scenario name, method, wall time, ...).
    """

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    u: np.ndarray
    p_star: np.ndarray
    v_star: np.ndarray
    crashed: np.ndarray
    leaders: list[int]
    vl_p: np.ndarray
    vl_v: np.ndarray
    speed_scale: np.ndarray
    obstacles: list[Any]
    nominal: np.ndarray
    edges: list[tuple[int, int]]
    agent_radius: float
    tracking_tolerance: float
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def num_agents(self) -> int:
        return int(self.p.shape[1])

    @property
    def dim(self) -> int:
        return int(self.p.shape[2])
