"""Per-agent metrics of a frame and the swarm's accuracy so far, for Foxglove's Plot and Table panels.

For agent i at step k (the quantities of ``formation_core.metrics``, per agent and per step):

* tracking error e_i = |p_i - p_i*|, with p_i* = A(t_k) r_i + b(t_k) its place in the affinely
  transformed formation (eq. 22 of *Affine Formation Maneuver Control for Multi-Agent Based on
  Optimal Flight System*, Appl. Sci. 2024, DOI 10.3390/app14062292);
* closest neighbour: min_j |p_i - p_j| over the other non-crashed agents, and that j;
* obstacle clearance: min over the obstacles active at t_k of the signed distance minus the
  agent radius (negative = collision), as ``FormationMetrics.min_obstacle_clearance``.

The swarm's track accuracy so far is the share of (agent, step) samples with e_i <= the
scenario's tracking tolerance, over non-crashed agents and every step seen so far -- the
``track_accuracy_pct`` of ``formation_core.metrics.compute_metrics`` restricted to the steps the
view has seen. The messages are JSON (schema :data:`METRICS_SCHEMA`); a value that does not
exist (no obstacle, no neighbour) is ``null``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from formation_bringup.view.model import Frame

_NUMBER_OR_NULL = {"type": ["number", "null"]}
METRICS_SCHEMA: dict[str, Any] = {
    "title": "formation.view.Metrics",
    "type": "object",
    "properties": {
        "stamp": {
            "type": "object",
            "description": "flight time t_k of the step (sim time in lockstep)",
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
        },
        "step": {"type": "integer", "description": "control step k"},
        "t": {"type": "number", "description": "flight time t_k [s]"},
        "agents": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "id": {"type": "integer", "description": "1-based agent id"},
                    "name": {"type": "string", "description": "uav<id>"},
                    "role": {"type": "string", "description": "leader / follower / promoted"},
                    "status": {"type": "string", "description": "OK / DEGRADED / CRASHED / lost"},
                    "tracking_error": {**_NUMBER_OR_NULL, "description": "|p_i - p_i*| [m]"},
                    "closest_neighbour": {**_NUMBER_OR_NULL, "description": "distance to the closest agent [m]"},
                    "closest_neighbour_id": {"type": ["integer", "null"]},
                    "obstacle_clearance": {
                        **_NUMBER_OR_NULL,
                        "description": "signed distance to the closest active obstacle minus the agent radius [m]",
                    },
                    "speed": {"type": "number", "description": "|v_i| [m/s]"},
                },
            },
        },
        "swarm": {
            "type": "object",
            "properties": {
                "track_accuracy_pct": {
                    **_NUMBER_OR_NULL,
                    "description": "share of samples within tolerance so far [%]",
                },
                "tracking_error_rms": {**_NUMBER_OR_NULL, "description": "RMS of e_i at this step [m]"},
                "tracking_error_max": {**_NUMBER_OR_NULL, "description": "max of e_i at this step [m]"},
                "min_interagent_distance": {**_NUMBER_OR_NULL, "description": "[m]"},
                "min_obstacle_clearance": {**_NUMBER_OR_NULL, "description": "[m]"},
                "agents_ok": {"type": "integer"},
                "agents_degraded": {"type": "integer"},
                "agents_crashed": {"type": "integer"},
                "agents_lost": {"type": "integer"},
                "steps_seen": {"type": "integer"},
            },
        },
    },
}


def _num(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


@dataclass
class MetricsAccumulator:
    """The running track accuracy; :meth:`update` returns the JSON message of a frame."""

    within: int = 0
    samples: int = 0
    steps_seen: int = 0

    def reset(self) -> None:
        self.within = self.samples = self.steps_seen = 0

    def _count(self, errors: list[float], tolerance: float) -> None:
        self.steps_seen += 1
        self.samples += len(errors)
        self.within += sum(1 for e in errors if e <= tolerance)

    def update(self, frame: Frame, message: bool = True) -> dict[str, Any] | None:
        """Count the frame's samples into the accuracy so far; return its JSON message (``None``
        when ``message`` is false: nobody subscribes to the metrics, only the count is kept)."""
        if not message:
            errors = [
                float(np.linalg.norm(a.p - a.target))
                for a in frame.agents
                if a.target is not None and a.status not in ("CRASHED", "lost")
            ]
            self._count([e for e in errors if math.isfinite(e)], frame.tracking_tolerance)
            return None
        alive = [a for a in frame.agents if a.status not in ("CRASHED", "lost")]
        pos = np.array([a.p for a in alive]).reshape(-1, 3)
        dist = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1) if len(alive) else np.zeros((0, 0))
        np.fill_diagonal(dist, np.inf)
        index = {a.agent_id: i for i, a in enumerate(alive)}
        errors = []
        agents = []
        for a in frame.agents:
            err = float(np.linalg.norm(a.p - a.target)) if a.target is not None else math.nan
            row = index.get(a.agent_id)
            if row is not None and len(alive) > 1:
                j = int(np.argmin(dist[row]))
                closest, closest_id = float(dist[row, j]), alive[j].agent_id
            else:
                closest, closest_id = math.inf, None
            clearance = math.inf
            for o in frame.obstacles:
                clearance = min(clearance, float(o.signed_distance(a.p[:2])) - frame.agent_radius)
            if row is not None and math.isfinite(err):
                errors.append(err)
            agents.append(
                {
                    "id": a.agent_id,
                    "name": f"uav{a.agent_id}",
                    "role": a.role,
                    "status": a.status,
                    "tracking_error": _num(err),
                    "closest_neighbour": _num(closest),
                    "closest_neighbour_id": closest_id,
                    "obstacle_clearance": _num(clearance),
                    "speed": float(np.linalg.norm(a.v)),
                }
            )
        self._count(errors, frame.tracking_tolerance)
        finite_dist = dist[np.isfinite(dist)] if dist.size else np.zeros(0)
        clearances = [x["obstacle_clearance"] for x in agents if x["obstacle_clearance"] is not None]
        statuses = [a.status for a in frame.agents]
        sec = math.floor(frame.t)
        return {
            "stamp": {"sec": int(sec), "nsec": round((frame.t - sec) * 1e9) % 1_000_000_000},
            "step": frame.step,
            "t": frame.t,
            "agents": agents,
            "swarm": {
                "track_accuracy_pct": 100.0 * self.within / self.samples if self.samples else None,
                "tracking_error_rms": float(np.sqrt(np.mean(np.square(errors)))) if errors else None,
                "tracking_error_max": max(errors) if errors else None,
                "min_interagent_distance": float(finite_dist.min()) if finite_dist.size else None,
                "min_obstacle_clearance": min(clearances) if clearances else None,
                "agents_ok": statuses.count("OK"),
                "agents_degraded": statuses.count("DEGRADED"),
                "agents_crashed": statuses.count("CRASHED"),
                "agents_lost": statuses.count("lost"),
                "steps_seen": self.steps_seen,
            },
        }
