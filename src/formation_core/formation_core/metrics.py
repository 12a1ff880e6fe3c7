"""Flight metrics and collision detection, computed from a FlightRecord alone.

Every path that produces a :class:`~formation_core.result.FlightRecord`
(batch simulator, ROS launch, bag analysis) reports through
:func:`compute_metrics`, so numbers are comparable.  The keys are
:data:`METRIC_KEYS`; undefined values (no obstacle ever active, fewer than two
agents alive, no tracked sample) are ``None`` so the dict is JSON-safe.

Collision predicates (shared by :func:`detect_collisions`, used by the
simulator step by step, and by :func:`compute_metrics`):

* agent-agent: centre distance (all d coordinates) ``< 2 * agent_radius``;
* agent-obstacle: horizontal signed distance to an *active* obstacle
  ``< agent_radius``.

Which agents count at sample k: an agent takes part in geometry (distances,
clearances, collisions) at every sample up to and *including* the one where
it crashed (``crashed[k - 1]`` is False), so the collision itself shows in the
minimum distance / clearance; it takes part in tracking only while
``crashed[k]`` is False.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from formation_core.errors import FormationError
from formation_core.obstacles import ObstacleField
from formation_core.pairs import BRUTE_FORCE_MAX_POINTS, close_pairs
from formation_core.result import FlightRecord

__all__ = ["METRIC_KEYS", "compute_metrics", "detect_collisions", "metrics_json"]

METRIC_KEYS: tuple[str, ...] = (
    "track_accuracy_pct",
    "rms_tracking_error_m",
    "max_tracking_error_m",
    "min_interagent_distance_m",
    "min_obstacle_clearance_m",
    "collisions",
    "steps",
    "sim_time_s",
    "wall_time_s",
)

Collision = tuple[str, int, Any]
"""``("agent", i, j)`` with i < j, or ``("obstacle", i, obstacle_id)``; 0-based agent indices."""

#: above this, agent-agent geometry goes through a KD-tree per sample (as formation_core.pairs)
_BRUTE_FORCE_MAX_AGENTS = BRUTE_FORCE_MAX_POINTS
_CHUNK_ELEMENTS = 2_000_000  # bound on temporary array sizes (elements)


# --------------------------------------------------------------------------- helpers


def _as_field(obstacles: ObstacleField | Iterable[Any] | None) -> ObstacleField:
    if obstacles is None:
        return ObstacleField()
    if isinstance(obstacles, ObstacleField):
        return obstacles
    return ObstacleField(obstacles)


def _radius(agent_radius: Any, where: str) -> float:
    if isinstance(agent_radius, bool) or not isinstance(agent_radius, (int, float, np.integer, np.floating)):
        raise FormationError(f"{where}: must be a number, got {agent_radius!r}")
    r = float(agent_radius)
    if not (math.isfinite(r) and r > 0.0):
        raise FormationError(f"{where}: must be finite and > 0, got {agent_radius!r}")
    return r


def _active_over_time(obstacle: Any, t: np.ndarray) -> np.ndarray:
    """Vectorised ``obstacle.active(t_k)``: ``appear_at <= t < vanish_at``."""
    active = np.ones(t.shape, dtype=bool)
    if obstacle.appear_at is not None:
        active &= t >= obstacle.appear_at
    if obstacle.vanish_at is not None:
        active &= t < obstacle.vanish_at
    return active


# --------------------------------------------------------------------------- per-sample detection


def detect_collisions(
    p: Any,
    alive: Any,
    obstacle_field: ObstacleField | Iterable[Any] | None,
    t: float,
    agent_radius: float,
) -> list[Collision]:
    """Collisions among the alive agents at one sample.

    Args:
        p: (N, d) agent positions [m].
        alive: (N,) bool, False for agents already crashed (they are ignored).
        obstacle_field: ObstacleField, a list of obstacles, or None.
        t: sample time [s] (selects the active obstacles).
        agent_radius: collision radius of one agent [m].

    Returns:
        Agent-agent events ``("agent", i, j)`` (i < j, sorted), then
        agent-obstacle events ``("obstacle", i, obstacle_id)`` sorted by agent
        and obstacle order.  Agent indices are 0-based rows of ``p``.
    """
    r = _radius(agent_radius, "agent_radius")
    pos = np.asarray(p, dtype=float)
    if pos.ndim != 2 or pos.shape[1] < 2:
        raise FormationError(f"p: must have shape (N, d) with d >= 2, got {pos.shape}")
    mask = np.asarray(alive, dtype=bool)
    if mask.shape != (pos.shape[0],):
        raise FormationError(f"alive: must have shape ({pos.shape[0]},), got {mask.shape}")
    field = _as_field(obstacle_field)
    idx = np.flatnonzero(mask)
    live = pos[idx]
    if not np.all(np.isfinite(live)):
        bad = int(idx[np.flatnonzero(~np.all(np.isfinite(live), axis=1))[0]])
        raise FormationError(f"p: agent {bad} has a non-finite position {pos[bad].tolist()}")
    events: list[Collision] = []
    pairs, _ = close_pairs(live, 2.0 * r)
    for a, b in sorted((int(idx[a]), int(idx[b])) for a, b in pairs):
        events.append(("agent", a, b))
    if len(field) and idx.size:
        dist = field._distances_xy(live[:, :2], t)
        rows, cols = np.nonzero(dist < r)
        for a, k in zip(rows.tolist(), cols.tolist(), strict=True):
            events.append(("obstacle", int(idx[a]), field.label(k)))
    return events


# --------------------------------------------------------------------------- whole record


def _check_record(record: FlightRecord) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    t = np.asarray(record.t, dtype=float)
    p = np.asarray(record.p, dtype=float)
    p_star = np.asarray(record.p_star, dtype=float)
    crashed = np.asarray(record.crashed)
    if t.ndim != 1 or t.size == 0:
        raise FormationError(f"record.t: must have shape (K,) with K >= 1, got {t.shape}")
    k = t.size
    if p.ndim != 3 or p.shape[0] != k or p.shape[2] < 2:
        raise FormationError(f"record.p: must have shape ({k}, N, d) with d >= 2, got {p.shape}")
    if p_star.shape != p.shape:
        raise FormationError(f"record.p_star: must have the shape of record.p {p.shape}, got {p_star.shape}")
    if crashed.shape != p.shape[:2]:
        raise FormationError(f"record.crashed: must have shape {p.shape[:2]}, got {crashed.shape}")
    for name, arr in (("t", t), ("p", p), ("p_star", p_star)):
        if not np.all(np.isfinite(arr)):
            where = np.argwhere(~np.isfinite(arr))[0].tolist()
            raise FormationError(f"record.{name}: non-finite value at index {where}")
    return t, p, p_star, crashed.astype(bool)


def _tracking(p: np.ndarray, p_star: np.ndarray, crashed: np.ndarray, tol: float) -> tuple[float, Any, Any]:
    err = np.linalg.norm(p - p_star, axis=-1)[~crashed]
    if err.size == 0:
        return 0.0, None, None
    accuracy = 100.0 * float(np.count_nonzero(err <= tol)) / err.size
    return accuracy, float(np.sqrt(np.mean(err**2))), float(np.max(err))


def _interagent(p: np.ndarray, present: np.ndarray, r: float) -> tuple[float, set[tuple[int, int]]]:
    """(min distance over present pairs, set of colliding pairs) over all samples."""
    k_count, n, d = p.shape
    best = math.inf
    hits: set[tuple[int, int]] = set()
    if n < 2:
        return best, hits
    if n <= _BRUTE_FORCE_MAX_AGENTS:
        ii, jj = np.triu_indices(n, k=1)
        chunk = max(1, _CHUNK_ELEMENTS // (ii.size * d))
        for start in range(0, k_count, chunk):
            pc = p[start : start + chunk]
            mask = present[start : start + chunk]
            gaps = np.linalg.norm(pc[:, ii] - pc[:, jj], axis=-1)
            both = mask[:, ii] & mask[:, jj]
            if np.any(both):
                best = min(best, float(np.min(gaps[both])))
            colliding = np.flatnonzero(np.any(both & (gaps < 2.0 * r), axis=0))
            hits.update((int(ii[c]), int(jj[c])) for c in colliding)
        return best, hits
    for k in range(k_count):
        idx = np.flatnonzero(present[k])
        if idx.size < 2:
            continue
        pts = p[k, idx]
        from scipy.spatial import cKDTree

        tree = cKDTree(pts)
        dist, _ = tree.query(pts, k=2)
        best = min(best, float(np.min(dist[:, 1])))
        pairs, _ = close_pairs(pts, 2.0 * r)
        hits.update((int(idx[a]), int(idx[b])) for a, b in pairs)
    return best, hits


def _obstacles(t: np.ndarray, p: np.ndarray, present: np.ndarray, field: ObstacleField, r: float) -> tuple[float, int]:
    """(min signed distance over present agents and active obstacles, number of agent-obstacle pairs hit)."""
    k_count, n, _ = p.shape
    best = math.inf
    pairs_hit = 0
    chunk = max(1, _CHUNK_ELEMENTS // max(n, 1))
    for obstacle in field.obstacles:
        active = _active_over_time(obstacle, t)
        if not np.any(active):
            continue
        hit = np.zeros(n, dtype=bool)
        for start in range(0, k_count, chunk):
            mask = present[start : start + chunk] & active[start : start + chunk, np.newaxis]
            if not np.any(mask):
                continue
            xy = p[start : start + chunk, :, :2]
            sd = np.asarray(obstacle.signed_distance(xy.reshape(-1, 2)), dtype=float).reshape(xy.shape[:2])
            best = min(best, float(np.min(sd[mask])))
            hit |= np.any(mask & (sd < r), axis=0)
        pairs_hit += int(np.count_nonzero(hit))
    return best, pairs_hit


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


def compute_metrics(record: FlightRecord) -> dict[str, Any]:
    """Metrics of one flight (keys :data:`METRIC_KEYS`, JSON-safe values).

    * ``track_accuracy_pct``: 100 x share of (agent, sample) pairs with the
      agent not crashed and ``|p_i - p_i*| <= tracking_tolerance`` (0.0 when
      no such sample exists);
    * ``rms_tracking_error_m``, ``max_tracking_error_m``: over the same samples;
    * ``min_interagent_distance_m``: over all pairs of agents taking part in
      geometry (see the module docstring) and all samples;
    * ``min_obstacle_clearance_m``: least signed distance of an agent centre
      to an active obstacle, minus ``agent_radius`` (negative: collision);
    * ``collisions``: number of distinct agent pairs and agent-obstacle pairs
      that ever satisfy the collision predicates (each counted once);
    * ``steps`` = K - 1, ``sim_time_s`` = t[-1] - t[0],
      ``wall_time_s`` = ``record.meta.get("wall_time_s", 0.0)``.

    Undefined minima / errors are ``None``.
    """
    t, p, p_star, crashed = _check_record(record)
    r = _radius(record.agent_radius, "record.agent_radius")
    tol = float(record.tracking_tolerance)
    if not (math.isfinite(tol) and tol > 0.0):
        raise FormationError(f"record.tracking_tolerance: must be finite and > 0, got {record.tracking_tolerance!r}")
    field = _as_field(record.obstacles)

    previously_crashed = np.vstack([np.zeros((1, crashed.shape[1]), dtype=bool), crashed[:-1]])
    present = ~previously_crashed

    accuracy, rms, worst = _tracking(p, p_star, crashed, tol)
    min_gap, agent_hits = _interagent(p, present, r)
    min_sd, obstacle_hits = _obstacles(t, p, present, field, r)
    wall = record.meta.get("wall_time_s", 0.0) if isinstance(record.meta, Mapping) else 0.0
    try:
        wall_time = float(wall)
    except (TypeError, ValueError):
        raise FormationError(f"record.meta.wall_time_s: must be a number, got {wall!r}") from None

    return {
        "track_accuracy_pct": accuracy,
        "rms_tracking_error_m": rms,
        "max_tracking_error_m": worst,
        "min_interagent_distance_m": _finite_or_none(min_gap),
        "min_obstacle_clearance_m": _finite_or_none(min_sd - r),
        "collisions": len(agent_hits) + obstacle_hits,
        "steps": int(t.size - 1),
        "sim_time_s": float(t[-1] - t[0]),
        "wall_time_s": _finite_or_none(wall_time),
    }


def _plain(value: Any) -> Any:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    return value


def metrics_json(metrics: Mapping[str, Any]) -> str:
    """JSON text with sorted keys; floats written with ``repr`` (exact round trip), inf/NaN as null."""
    return json.dumps(_plain(metrics), sort_keys=True, allow_nan=False)
