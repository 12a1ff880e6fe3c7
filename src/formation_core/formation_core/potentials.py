"""Artificial potential fields between agents, obstacles and the virtual leader (eqs. 13-15).

The paper's pairwise potential (eq. 13) is ``U(d) = a ln d + b / (c d^2)`` inside the sensing
distance and constant outside. Its minimum lies at ``d* = sqrt(2 b / (a c))`` — 2.31 m for the
printed a = 1.5, b = 2, c = 0.5 — not at the desired distance the text names, and the constant
branch ``a ln r + b / (c r^2)`` joins it with a kink unless ``r = d*``. We keep the family and
place its minimum where the text wants it, at the range ``d0`` where it switches off::

    phi(d; d0) = a [ln d + d0^2 / (2 d^2)] - a [ln d0 + 1/2]      (d < d0),   0 otherwise
    phi'(d; d0) = a (d^2 - d0^2) / d^3

i.e. ``b / c = a d0^2 / 2``. ``phi`` is C1 everywhere, zero with zero slope at ``d0``, and grows
without bound as ``d -> 0`` (the ``U_0`` of Theorem 1). Used

* between agents (eq. 13, ``d0 = d_agent``): purely repulsive, so it never fights the affine
  shape while agents keep their distance;
* against obstacles (eq. 14, ``d0 = d_react``) on the clearance to the nearest boundary point
  (Algorithm 1's ``p_io``), with an optional tangential share that turns the push along the
  boundary in the direction of flight: a fixed-wing aircraft cannot stop in front of an
  obstacle (v >= v_min), so a pure head-on repulsion is a local minimum it cannot sit in;
* towards the virtual leader (eq. 15, ``d0 = d_vl``) mirrored: zero inside ``d_vl`` and
  attractive outside, so it only gathers stragglers and leaves the formation shape alone.

All functions are vectorised over agents; none loops in Python over agents.

Equation numbers are those of "Affine Formation Maneuver Control for Multi-Agent Based on
Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from formation_core.obstacles import Circle, Rectangle

#: Distances are floored here before dividing [m]; a real collision is detected long before.
D_FLOOR = 0.05


def _row_norm(x: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(x, axis=1)``, bit for bit (sqrt of x0^2 + x1^2), faster for d = 2."""
    if x.ndim == 2 and x.shape[1] == 2:
        # One addition per row: add.reduce over a length-2 axis is x0^2 + x1^2 exactly.
        return np.sqrt(np.add.reduce(x * x, axis=1))
    return np.linalg.norm(x, axis=1)


def _scatter_rows(index: np.ndarray, values: np.ndarray, m: int) -> np.ndarray:
    """``out[index[k]] += values[k]`` into fresh zeros (m, d), in the order k (np.add.at, bitwise).

    ``np.bincount`` accumulates its weights sequentially in input order, exactly as
    ``np.add.at`` does, so the sums are identical bit for bit, several times faster.
    """
    out = np.empty((m, values.shape[1]))
    for c in range(values.shape[1]):
        out[:, c] = np.bincount(index, weights=values[:, c], minlength=m)
    return out


def _bounding_disc(obstacle) -> tuple[np.ndarray, float] | None:
    """(centre, radius) of a disc containing a circle or rectangle obstacle; None for others."""
    if isinstance(obstacle, Circle):
        return np.asarray(obstacle.center, dtype=float), float(obstacle.radius)
    if isinstance(obstacle, Rectangle):
        half = 0.5 * np.array([obstacle.width, obstacle.height], dtype=float)
        return np.array([obstacle.x, obstacle.y], dtype=float) + half, float(np.hypot(half[0], half[1]))
    return None


_DISC_CACHE: dict[tuple[int, ...], tuple[tuple, list[int], np.ndarray, np.ndarray]] = {}


def _discs(obstacles: Sequence) -> tuple[list[int], np.ndarray, np.ndarray]:
    """Indices of the obstacles with a bounding disc, their centres (K, 2) and radii (K,), cached."""
    key = tuple(id(o) for o in obstacles)
    hit = _DISC_CACHE.get(key)
    if hit is not None and all(a is b for a, b in zip(hit[0], obstacles, strict=True)):
        return hit[1], hit[2], hit[3]
    discs = [_bounding_disc(o) for o in obstacles]
    known = [k for k, disc in enumerate(discs) if disc is not None]
    centre = np.array([discs[k][0] for k in known]).reshape(-1, 2)
    radius = np.array([discs[k][1] for k in known], dtype=float)
    if len(_DISC_CACHE) > 64:
        _DISC_CACHE.clear()
    _DISC_CACHE[key] = (tuple(obstacles), known, centre, radius)
    return known, centre, radius


def _candidates(obstacles: Sequence, xy: np.ndarray, reach: np.ndarray | float) -> list[np.ndarray]:
    """Per obstacle, the rows of ``xy`` whose signed distance to it may be below ``reach``.

    Outside its bounding disc (centre c, radius R) an obstacle is at least ``|x - c| - R``
    away, so rows farther than ``reach`` from the disc (with a rounding slack) are dropped:
    exact, since the dropped rows get no force either way, and the obstacle queries are
    elementwise. All rows for obstacles without a bounding disc (polygons). Ascending rows.
    """
    known, margin = _disc_margins(obstacles, xy)
    return _rows_within(len(obstacles), known, margin, reach, xy.shape[0])


def _disc_margins(obstacles: Sequence, xy: np.ndarray, discs=None) -> tuple[list[int], np.ndarray | None]:
    """The obstacles with a bounding disc and, per row and disc, ``gap - slack`` of :func:`_candidates`.

    ``discs``: ``_discs(obstacles)`` if the caller has it already.
    """
    known, centre, radius = _discs(obstacles) if discs is None else discs
    if not known:
        return known, None
    gap = np.hypot(xy[:, 0, None] - centre[None, :, 0], xy[:, 1, None] - centre[None, :, 1]) - radius
    slack = 1e-6 * (1.0 + np.abs(gap) + radius)
    return known, gap - slack


def _rows_within(
    count: int, known: list[int], margin: np.ndarray | None, reach: np.ndarray | float, m: int
) -> list[np.ndarray]:
    """:func:`_candidates` from :func:`_disc_margins` (shared by the terms of different reach)."""
    if not known:
        return [np.arange(m)] * count
    keep = margin < (reach[:, None] if isinstance(reach, np.ndarray) else reach)
    if len(known) == count and not np.logical_or.reduce(keep, axis=None):  # the common case: nothing in reach
        return [_NO_ROWS] * count
    out = [np.arange(m)] * count if len(known) < count else [_NO_ROWS] * count
    for col, k in enumerate(known):
        out[k] = keep[:, col].nonzero()[0]
    return out


_NO_ROWS = np.zeros(0, dtype=np.intp)
_NO_ROWS.setflags(write=False)


def _signed_distance(obstacle, xy: np.ndarray) -> np.ndarray:
    """``obstacle.signed_distance`` of a checked (M, 2) float array (unchecked query if it has one)."""
    fast = getattr(obstacle, "_signed_distance_xy", None)
    return fast(xy) if fast is not None else np.asarray(obstacle.signed_distance(xy), dtype=float)


def _closest_points(obstacle, xy: np.ndarray) -> np.ndarray:
    """``obstacle.closest_points`` of a checked (M, 2) float array (unchecked query if it has one)."""
    fast = getattr(obstacle, "_closest_points_xy", None)
    return fast(xy) if fast is not None else np.asarray(obstacle.closest_points(xy), dtype=float)


def barrier_slope(d: np.ndarray, d0: float, a: float) -> np.ndarray:
    """phi'(d; d0) for ``d < d0`` and 0 otherwise (<= 0: a repulsion along +grad d)."""
    d = np.maximum(np.asarray(d, dtype=float), D_FLOOR)
    slope = a * (d * d - d0 * d0) / (d * d * d)
    return np.where(d < d0, slope, 0.0)


def barrier_value(d: np.ndarray, d0: float, a: float) -> np.ndarray:
    """phi(d; d0): the potential itself (for Lyapunov-style diagnostics and tests)."""
    d = np.maximum(np.asarray(d, dtype=float), D_FLOOR)
    val = a * (np.log(d) + d0 * d0 / (2.0 * d * d)) - a * (np.log(d0) + 0.5)
    return np.where(d < d0, val, 0.0)


#: Beyond this multiple of d_vl the virtual-leader attraction holds its peak instead of fading.
VL_PEAK = float(np.sqrt(3.0))


def attraction_slope(d: np.ndarray, d0: float, a: float) -> np.ndarray:
    """psi'(d; d0) of the virtual-leader potential: 0 inside ``d0``, a (d^2 - d0^2)/d^3 outside.

    The mirrored barrier's slope peaks at d = sqrt(3) d0 (value 2 a / (3 sqrt(3) d0)) and then
    fades as a / d: the farther a straggler, the weaker its pull back, so a group of followers
    that drifted off (Zhao's stress law has no absolute reference) is never recalled. Beyond the
    peak the slope is held at its peak value (C1: the slope's derivative is zero there).
    """
    d = np.minimum(np.maximum(np.asarray(d, dtype=float), D_FLOOR), VL_PEAK * d0)
    slope = a * (d * d - d0 * d0) / (d * d * d)
    return np.where(d > d0, slope, 0.0)


def interagent_forces(
    p_self: np.ndarray,
    p_other: np.ndarray,
    pair_i: np.ndarray,
    pair_j: np.ndarray,
    d_agent: float,
    a: float,
    lam: float,
) -> np.ndarray:
    """Sum over sensed pairs of ``-lam grad_i phi(|p_i - p_j|; d_agent)`` (eqs. 13, 15).

    Args:
        p_self: (M, d) positions of the agents the forces act on.
        p_other: (N, d) held positions of the others.
        pair_i, pair_j: index arrays into ``p_self`` and ``p_other`` of the sensed pairs
            (self pairs must already be excluded).
    Returns:
        (M, d) forces [m/s^2].
    """
    out = np.zeros_like(p_self, dtype=float)
    if pair_i.size == 0 or lam == 0.0:
        return out
    diff = np.take(p_self, pair_i, axis=0) - np.take(p_other, pair_j, axis=0)
    return _interagent(diff, _row_norm(diff), pair_i, out.shape[0], d_agent, a, lam)


def _interagent(
    diff: np.ndarray, dist: np.ndarray, pair_i: np.ndarray, m: int, d_agent: float, a: float, lam: float
) -> np.ndarray:
    """:func:`interagent_forces` from the pairs' relative positions and their norms."""
    slope = barrier_slope(dist, d_agent, a)
    safe = np.maximum(dist, D_FLOOR)
    contrib = (-lam * slope / safe)[:, None] * diff
    return _scatter_rows(pair_i, contrib, m)


def approach_damping(
    p_self: np.ndarray,
    v_self: np.ndarray,
    p_other: np.ndarray,
    v_other: np.ndarray,
    pair_i: np.ndarray,
    pair_j: np.ndarray,
    d_agent: float,
    k_damp: float,
) -> np.ndarray:
    """Damping of the closing speed of pairs inside ``d_agent``: ``k (1 - d/d_agent) min(0, v_ij.n) (-n)``.

    The potential alone answers distance, not speed: two aircraft closing at 15 m/s need the
    push long before the barrier grows. This term acts only while a pair approaches, along the
    line joining them, fading in linearly from ``d_agent``; it is the part of eq. 15's velocity
    consensus f_i^v that matters for separation, weighted by proximity.
    """
    out = np.zeros_like(p_self, dtype=float)
    if pair_i.size == 0 or k_damp == 0.0:
        return out
    diff = np.take(p_self, pair_i, axis=0) - np.take(p_other, pair_j, axis=0)
    rel_v = np.take(v_self, pair_i, axis=0) - np.take(v_other, pair_j, axis=0)
    return _damping(diff, _row_norm(diff), rel_v, pair_i, out.shape[0], d_agent, k_damp)


def _damping(
    diff: np.ndarray, dist: np.ndarray, rel_v: np.ndarray, pair_i: np.ndarray, m: int, d_agent: float, k_damp: float
) -> np.ndarray:
    """:func:`approach_damping` from the pairs' relative positions, their norms and relative velocities."""
    dist = np.maximum(dist, D_FLOOR)
    n_hat = diff / dist[:, None]
    closing = np.einsum("ij,ij->i", rel_v, n_hat)
    weight = np.clip(1.0 - dist / d_agent, 0.0, 1.0)
    contrib = (-k_damp * weight * np.minimum(closing, 0.0))[:, None] * n_hat
    return _scatter_rows(pair_i, contrib, m)


def predictive_separation(
    p_self: np.ndarray,
    v_self: np.ndarray,
    p_other: np.ndarray,
    v_other: np.ndarray,
    pair_i: np.ndarray,
    pair_j: np.ndarray,
    horizon: float,
    safe_distance: float,
) -> np.ndarray:
    """Reciprocal avoidance of predicted close approaches between agents.

    For each sensed pair the time and distance of closest approach at the current velocities
    are ``t_ca = -(p_ij . v_ij) / |v_ij|^2`` and ``d_ca = |p_ij + v_ij t_ca|``. When
    ``0 < t_ca < horizon`` and ``d_ca < safe_distance`` agent i takes its half of the lateral
    acceleration that opens the miss distance to ``safe_distance`` in the time left,
    ``(safe_distance - d_ca) / t_ca^2``, along the miss vector (both agents run the same rule,
    so together they open it fully). Aircraft closing at tens of m/s need this: a potential
    that grows inside a few metres acts too late for them. Exact head-on pairs miss to the left.
    """
    out = np.zeros_like(p_self, dtype=float)
    if pair_i.size == 0 or horizon <= 0.0:
        return out
    rel_p = np.take(p_self, pair_i, axis=0) - np.take(p_other, pair_j, axis=0)
    rel_v = np.take(v_self, pair_i, axis=0) - np.take(v_other, pair_j, axis=0)
    return _separation(rel_p, rel_v, pair_i, out.shape[0], horizon, safe_distance)


def _separation(
    rel_p: np.ndarray, rel_v: np.ndarray, pair_i: np.ndarray, m: int, horizon: float, safe_distance: float
) -> np.ndarray:
    """:func:`predictive_separation` from the pairs' relative positions and velocities."""
    vv = np.einsum("ij,ij->i", rel_v, rel_v)
    t_ca = -np.einsum("ij,ij->i", rel_p, rel_v) / np.maximum(vv, 1e-12)
    # Only approaching pairs (t_ca > 0) can act: the rest never reach the miss distance test.
    cand = ((vv > 1e-12) & (t_ca > 0.0) & (t_ca < horizon)).nonzero()[0]
    if cand.size == 0:
        return np.zeros((m, rel_p.shape[1]))
    rel_p, rel_v, t_ca, pair_i = rel_p[cand], rel_v[cand], t_ca[cand], pair_i[cand]
    miss = rel_p + rel_v * t_ca[:, None]
    d_ca = _row_norm(miss)
    act = d_ca < safe_distance
    if not act.any():
        return np.zeros((m, rel_p.shape[1]))
    miss, d_ca, t_ca, rel_v = miss[act], d_ca[act], t_ca[act], rel_v[act]
    left = np.zeros_like(miss)
    left[:, 0], left[:, 1] = -rel_v[:, 1], rel_v[:, 0]
    left /= np.maximum(_row_norm(left), 1e-12)[:, None]
    direction = np.where((d_ca > 1e-6)[:, None], miss / np.maximum(d_ca, 1e-12)[:, None], left)
    contrib = ((safe_distance - d_ca) / np.maximum(t_ca, 0.05) ** 2)[:, None] * direction
    return _scatter_rows(pair_i[act], contrib, m)


def obstacle_forces(
    p_self: np.ndarray,
    v_self: np.ndarray,
    obstacles: Sequence,
    agent_radius: float,
    d_react: float,
    a: float,
    lam: float,
    tangential: float,
    intent: np.ndarray | None = None,
) -> np.ndarray:
    """Repulsion from the nearest boundary point of every active obstacle (eq. 14, Algorithm 1).

    The clearance ``delta = signed_distance - agent_radius`` enters the barrier; inside an
    obstacle the push points out through the nearest boundary point. The tangential share
    ``tangential * |f| * max(0, -v_hat . n)`` turns along the boundary on the side the agent
    already flies towards, and vanishes when flying parallel to or away from the obstacle.
    ``intent`` (default: the velocity) is the motion the agent wants: passing the velocity plus
    the tracking term's pull makes an agent pinned against a wall by its own target (the APF
    local minimum of section 3.2) slide along the wall, the way it already moves, until it
    rounds the end. Only the horizontal components (first two axes) are affected.

    Args:
        obstacles: objects with ``closest_points(points)`` and ``signed_distance(points)``
            (formation_core.obstacles), already filtered to the active ones.
    """
    out = np.zeros_like(p_self, dtype=float)
    if not obstacles or lam == 0.0:
        return out
    xy = p_self[:, :2]
    rows = _candidates(obstacles, xy, agent_radius + d_react)
    return _obstacle_forces(p_self, v_self, obstacles, rows, agent_radius, d_react, a, lam, tangential, intent)


def _obstacle_forces(
    p_self: np.ndarray,
    v_self: np.ndarray,
    obstacles: Sequence,
    candidates: list[np.ndarray],
    agent_radius: float,
    d_react: float,
    a: float,
    lam: float,
    tangential: float,
    intent: np.ndarray | None,
) -> np.ndarray:
    """:func:`obstacle_forces` given the candidate rows per obstacle (:func:`_candidates` at
    reach ``agent_radius + d_react``); ``lam != 0`` and ``obstacles`` non-empty."""
    out = np.zeros_like(p_self, dtype=float)
    if not any(rows.size for rows in candidates):
        return out
    xy = p_self[:, :2]
    want = (v_self if intent is None else intent)[:, :2]
    speed = _row_norm(want)
    v_hat = want / np.maximum(speed, 1e-9)[:, None]
    for obstacle, rows in zip(obstacles, candidates, strict=True):
        if rows.size == 0:
            continue
        sd = _signed_distance(obstacle, xy[rows])
        close = sd - agent_radius < d_react
        if not close.any():
            continue
        near, sd = rows[close], sd[close]
        closest = _closest_points(obstacle, xy[near])
        away = xy[near] - closest
        norm = _row_norm(away)
        n_hat = away / np.maximum(norm, 1e-12)[:, None]
        n_hat = np.where((sd < 0.0)[:, None], -n_hat, n_hat)  # inside: push out
        delta = sd - agent_radius
        magnitude = -lam * barrier_slope(delta, d_react, a)  # >= 0
        force = magnitude[:, None] * n_hat
        if tangential > 0.0:
            t_hat = np.stack((-n_hat[:, 1], n_hat[:, 0]), axis=1)
            side = np.sign(np.einsum("ij,ij->i", t_hat, v_hat[near]))
            side = np.where(side == 0.0, 1.0, side)
            approach = np.maximum(0.0, -np.einsum("ij,ij->i", n_hat, v_hat[near]))
            force = force + (tangential * magnitude * approach * side)[:, None] * t_hat
        out[near, :2] += force
    return out


def predictive_steering(
    p_self: np.ndarray,
    v_self: np.ndarray,
    obstacles: Sequence,
    agent_radius: float,
    horizon: float,
    margin: float,
    samples: int = 12,
    centre: np.ndarray | None = None,
    shift: float = 6.0,
) -> np.ndarray:
    """Turn away from obstacles the straight-line path would hit within ``horizon`` seconds.

    A fixed-wing aircraft cannot stop, so an obstacle ahead must be dodged sideways early: the
    potential of eq. 14 only answers distance, and pointed straight back at an aircraft flying
    head-on it merely brakes it towards stall. This term predicts the path ``p + v tau`` for
    ``tau`` in (0, horizon], finds the first sample whose clearance (signed distance minus
    ``agent_radius``) is below ``margin``, and commands the lateral acceleration that moves
    that point clear in the time left, ``2 (margin - clearance) / tau^2``, perpendicular to the
    velocity. The side is the one whose path shifted sideways by ``shift`` metres keeps the
    larger clearance over the horizon — a stable, geometric choice; a near tie goes outwards,
    away from ``centre`` (the virtual leader, the formation's centre), into the free space
    outside the formation instead of across the neighbours' paths. Horizontal plane only.
    """
    out = np.zeros_like(p_self, dtype=float)
    if not obstacles or horizon <= 0.0:
        return out
    speed = _row_norm(v_self[:, :2])
    if not (speed > 1e-6).any():
        return out
    xy = p_self[:, :2]
    known, gap = _disc_margins(obstacles, xy)
    return _steering(
        p_self, v_self, speed, obstacles, known, gap, agent_radius, horizon, margin, samples, centre, shift
    )


def _steering(
    p_self: np.ndarray,
    v_self: np.ndarray,
    speed: np.ndarray,
    obstacles: Sequence,
    known: list[int],
    gap: np.ndarray | None,
    agent_radius: float,
    horizon: float,
    margin: float,
    samples: int = 12,
    centre: np.ndarray | None = None,
    shift: float = 6.0,
) -> np.ndarray:
    """:func:`predictive_steering` given ``speed = |v_xy|`` and :func:`_disc_margins` of the positions
    (``obstacles`` non-empty, ``horizon > 0``)."""
    out = np.zeros_like(p_self, dtype=float)
    moving = speed > 1e-6
    if not moving.any():
        return out
    m = p_self.shape[0]
    reach = agent_radius + margin + speed * horizon  # no path sample gets farther than this
    candidates = _rows_within(len(obstacles), known, gap, reach, m)
    if not any(rows.size for rows in candidates):
        return out
    xy = p_self[:, :2]
    vxy = v_self[:, :2]
    v_hat = np.where(moving[:, None], vxy / np.maximum(speed, 1e-9)[:, None], 0.0)
    normal = np.stack((-v_hat[:, 1], v_hat[:, 0]), axis=1)  # left of the flight direction
    taus = _sample_times(horizon, samples)
    outward = np.zeros(m)
    if centre is not None:
        outward = -np.sign(np.einsum("ij,ij->i", centre[None, :2] - xy, normal))
    for obstacle, rows in zip(obstacles, candidates, strict=True):
        if rows.size == 0:
            continue
        # Path samples (S, rows, 2) straight ahead.
        ahead = xy[None, rows, :] + taus[:, None, None] * vxy[None, rows, :]
        clear = _signed_distance(obstacle, ahead.reshape(-1, 2)) - agent_radius
        clear = clear.reshape(samples, rows.size)
        threatened = moving[rows] & (clear.min(axis=0) < margin)
        if not threatened.any():
            continue
        cols = rows[threatened]
        clear, ahead = clear[:, threatened], ahead[:, threatened, :]
        first = np.argmax(clear < margin, axis=0)
        tau = taus[first]
        need = 2.0 * (margin - clear[first, np.arange(cols.size)]) / (tau * tau)
        best = {}
        for sign in (1.0, -1.0):
            moved = ahead + sign * shift * normal[None, cols, :]
            c = _signed_distance(obstacle, moved.reshape(-1, 2)).reshape(samples, cols.size)
            best[sign] = c.min(axis=0)
        diff = best[1.0] - best[-1.0]
        side = np.where(np.abs(diff) > 0.25 * shift, np.sign(diff), outward[cols])
        side = np.where(side == 0.0, 1.0, side)
        out[cols, :2] += (need * side)[:, None] * normal[cols]
    return out


_TAUS: dict[tuple[float, int], np.ndarray] = {}


def _sample_times(horizon: float, samples: int) -> np.ndarray:
    """``horizon * arange(1, samples + 1) / samples``, cached (read-only)."""
    key = (horizon, samples)
    taus = _TAUS.get(key)
    if taus is None:
        taus = horizon * np.arange(1, samples + 1) / samples
        taus.setflags(write=False)
        if len(_TAUS) > 16:
            _TAUS.clear()
        _TAUS[key] = taus
    return taus


def virtual_leader_forces(p_self: np.ndarray, p_vl: np.ndarray, d_vl: float, a: float, lam: float) -> np.ndarray:
    """``-lam grad_i psi(|p_i - p_vl|; d_vl)``: attraction towards the virtual leader beyond d_vl (eq. 15)."""
    if lam == 0.0:
        return np.zeros_like(p_self, dtype=float)
    diff = p_self - p_vl[None, :]
    # attraction_slope(|diff|, d_vl, a), its floored distance reused for the direction
    d = np.maximum(_row_norm(diff), D_FLOOR)
    dc = np.minimum(d, VL_PEAK * d_vl)  # held at the peak beyond sqrt(3) d_vl
    slope = np.where(d > d_vl, a * (dc * dc - d_vl * d_vl) / (dc * dc * dc), 0.0)
    return (-lam * slope / d)[:, None] * diff


def _centre_and_extent(obstacle) -> tuple[int, np.ndarray] | None:
    """(kind, geometry) as the kernels encode it: circle (cx, cy, r, 0), rectangle (cx, cy, hx, hy)."""
    if isinstance(obstacle, Circle):
        return 0, np.array([obstacle.center[0], obstacle.center[1], obstacle.radius, 0.0], dtype=float)
    if isinstance(obstacle, Rectangle):
        half, center = obstacle.half_and_center()
        return 1, np.array([center[0], center[1], half[0], half[1]], dtype=float)
    return None


def blocked(obstacle, xy: np.ndarray, goal: np.ndarray, grow: float) -> np.ndarray:
    """Per row, whether the straight segment ``xy -> goal`` meets ``obstacle`` grown by ``grow`` [m].

    Circles: the segment's closest point to the centre is nearer than radius + grow.
    Rectangles: the slab test of the grown box. Other shapes (polygons): never (False).
    """
    geo = _centre_and_extent(obstacle)
    m = xy.shape[0]
    if geo is None:
        return np.zeros(m, dtype=bool)
    kind, g = geo
    x, y = xy[:, 0], xy[:, 1]
    dx, dy = goal[:, 0] - x, goal[:, 1] - y
    if kind == 0:
        rx, ry = g[0] - x, g[1] - y
        dd = dx * dx + dy * dy
        moving = dd > 0.0
        s = np.where(moving, np.minimum(np.maximum((rx * dx + ry * dy) / np.where(moving, dd, 1.0), 0.0), 1.0), 0.0)
        ex, ey = rx - s * dx, ry - s * dy
        return np.sqrt(ex * ex + ey * ey) < g[2] + grow
    lo, hi = np.zeros(m), np.ones(m)
    hit = np.ones(m, dtype=bool)
    for c, (o, d) in enumerate(((x, dx), (y, dy))):
        a, b = g[c] - g[2 + c] - grow, g[c] + g[2 + c] + grow
        flat = d == 0.0
        hit &= ~(flat & ((o < a) | (o > b)))
        safe = np.where(flat, 1.0, d)
        s0, s1 = (a - o) / safe, (b - o) / safe
        s0, s1 = np.minimum(s0, s1), np.maximum(s0, s1)
        lo = np.where(flat, lo, np.maximum(lo, s0))
        hi = np.where(flat, hi, np.minimum(hi, s1))
    return hit & ~(lo > hi)


def _normals(obstacle, xy: np.ndarray, sd: np.ndarray) -> np.ndarray:
    """Unit normals from the nearest boundary point towards the agents (flipped inside), as eq. 14's push."""
    away = xy - _closest_points(obstacle, xy)
    n_hat = away / np.maximum(_row_norm(away), 1e-12)[:, None]
    return np.where((sd < 0.0)[:, None], -n_hat, n_hat)


def detour(
    p_self: np.ndarray,
    v_self: np.ndarray,
    goal: np.ndarray,
    vl_v: np.ndarray,
    obstacles: Sequence,
    agent_radius: float,
    d_react: float,
    margin: float,
    gain: float,
    v_max: float,
    candidates: list[np.ndarray] | None = None,
) -> np.ndarray:
    """Boundary following round an obstacle that stands between an agent and its goal (not in the paper).

    An agent whose tracking pulls it straight at a wall (the APF local minimum of section 3.2:
    its target is behind the obstacle) is held off by the potential of eq. 14 and slides along
    the wall only as far as the target's own sideways motion drags it. Here, while the straight
    segment to the goal meets the obstacle grown by ``agent_radius + margin`` and the agent is
    within ``d_react`` of it, its velocity along the boundary (tangent t = (-n_y, n_x) of the
    nearest-point normal n) is driven at rate ``gain`` towards the shorter way round,

        a = gain w (side V - v . t) t,    w = clip(1 - clearance / d_react, 0, 1),

    at V = max(|v|, |v_vl|, v_max / 2). The side is the one of the midpoint of agent and goal
    relative to the obstacle's centre: going round the end nearer to that midpoint is the
    shorter path p -> end -> goal along a straight obstacle, and the side of the goal for a
    circle. ``goal``: the leaders' targets, the followers' stress-law rest points
    (``-(Omega p)_i / Omega_ii`` without their own term). Circles and rectangles only.

    Args:
        candidates: rows per obstacle within ``agent_radius + d_react`` of its bounding disc
            (:func:`_candidates`); computed when None.
    Returns:
        (M, d) accelerations [m/s^2] (horizontal components only).
    """
    out = np.zeros_like(p_self, dtype=float)
    if not obstacles or gain <= 0.0:
        return out
    xy = p_self[:, :2]
    if candidates is None:
        candidates = _candidates(obstacles, xy, agent_radius + d_react)
    speed = _row_norm(v_self[:, :2])
    vl_speed = float(np.sqrt(vl_v[0] * vl_v[0] + vl_v[1] * vl_v[1]))
    want = np.maximum(np.maximum(speed, vl_speed), 0.5 * v_max)
    _add_detour(out, xy, v_self[:, :2], goal[:, :2], want, obstacles, candidates, agent_radius, d_react, margin, gain)
    return out


def _add_detour(
    out: np.ndarray,
    xy: np.ndarray,
    vxy: np.ndarray,
    goal: np.ndarray,
    want: np.ndarray,
    obstacles: Sequence,
    candidates: list[np.ndarray],
    agent_radius: float,
    d_react: float,
    margin: float,
    gain: float,
) -> None:
    """:func:`detour` into ``out`` (adds to its first two columns), obstacle by obstacle."""
    for obstacle, rows in zip(obstacles, candidates, strict=True):
        geo = _centre_and_extent(obstacle)
        if rows.size == 0 or geo is None:
            continue
        sd = _signed_distance(obstacle, xy[rows])
        near = rows[sd - agent_radius < d_react]
        if near.size == 0:
            continue
        sd = sd[sd - agent_radius < d_react]
        hit = blocked(obstacle, xy[near], goal[near], agent_radius + margin)
        if not hit.any():
            continue
        near, sd = near[hit], sd[hit]
        n_hat = _normals(obstacle, xy[near], sd)
        t0, t1 = -n_hat[:, 1], n_hat[:, 0]
        x, y = xy[near, 0], xy[near, 1]
        g = geo[1]
        side = np.sign((0.5 * (x + goal[near, 0]) - g[0]) * t0 + (0.5 * (y + goal[near, 1]) - g[1]) * t1)
        side = np.where(side == 0.0, 1.0, side)
        weight = np.minimum(np.maximum(1.0 - (sd - agent_radius) / d_react, 0.0), 1.0)
        w = gain * weight * (side * want[near] - (vxy[near, 0] * t0 + vxy[near, 1] * t1))
        out[near, 0] += w * t0
        out[near, 1] += w * t1


def brake_constraint(
    u: np.ndarray,
    p_self: np.ndarray,
    v_self: np.ndarray,
    obstacles: Sequence,
    agent_radius: float,
    margin: float,
    share: float,
    u_max: float,
    known: list[int] | None = None,
    gap: np.ndarray | None = None,
) -> np.ndarray:
    """The command ``u`` with the stopping-distance constraint of the obstacles (not in the paper).

    The potential of eq. 14 answers distance only: with ``|u| <= u_max`` an agent closing on a
    wall at w m/s needs w^2 / (2 u_max) metres to stop, more than the range at which the
    barrier grows to u_max when the approach is fast. With the braking deceleration
    a_b = share * u_max, an agent whose closing speed w = -v . n towards the nearest boundary
    point exceeds sqrt(2 a_b room), room = clearance - margin, is commanded at least the
    deceleration that stops it at the margin, ``u . n >= w^2 / (2 max(room, D_FLOOR))`` (of
    the most urgent obstacle), capped at u_max; the command's part along the boundary is kept
    within what is left of u_max. A control barrier function on the braking curve: applied
    last, after the prioritised saturation of eq. 18, so neither tracking nor neighbours can
    push an agent into an obstacle faster than it can stop. Horizontal components only.

    Args:
        known, gap: :func:`_disc_margins` of the positions (computed when None).
    """
    if not obstacles or share <= 0.0:
        return u
    xy = p_self[:, :2]
    if gap is None and known is None:
        known, gap = _disc_margins(obstacles, xy)
    vxy = v_self[:, :2]
    a_b = share * u_max
    reach = agent_radius + margin + (vxy[:, 0] * vxy[:, 0] + vxy[:, 1] * vxy[:, 1]) / (2.0 * a_b)
    candidates = _rows_within(len(obstacles), known, gap, reach, xy.shape[0])
    m = xy.shape[0]
    best = np.zeros(m)
    b_hat = np.zeros((m, 2))
    for obstacle, rows in zip(obstacles, candidates, strict=True):
        if rows.size == 0:
            continue
        sd = _signed_distance(obstacle, xy[rows])
        inside = sd < reach[rows]
        rows, sd = rows[inside], sd[inside]
        if rows.size == 0:
            continue
        n_hat = _normals(obstacle, xy[rows], sd)
        closing = -(vxy[rows, 0] * n_hat[:, 0] + vxy[rows, 1] * n_hat[:, 1])
        room = sd - agent_radius - margin
        act = (closing > 0.0) & (closing * closing > 2.0 * a_b * room)
        need = closing * closing / (2.0 * np.maximum(room, D_FLOOR))
        worse = act & (need > best[rows])
        rows = rows[worse]
        best[rows] = need[worse]
        b_hat[rows] = n_hat[worse]
    hit = (best != 0.0).nonzero()[0]
    if hit.size == 0:
        return u
    need = np.minimum(best[hit], u_max)
    b0, b1 = b_hat[hit, 0], b_hat[hit, 1]
    u0, u1 = u[hit, 0], u[hit, 1]
    un = u0 * b0 + u1 * b1
    low = (un < need).nonzero()[0]
    if low.size == 0:
        return u
    hit, need, b0, b1, u0, u1, un = hit[low], need[low], b0[low], b1[low], u0[low], u1[low], un[low]
    along = np.stack((u0 - un * b0, u1 - un * b1), axis=1)
    from formation_core.integrate import _saturate_rows

    along = _saturate_rows(along, np.sqrt(np.maximum(u_max * u_max - need * need, 0.0)))
    out = u.copy()
    out[hit, 0] = along[:, 0] + need * b0
    out[hit, 1] = along[:, 1] + need * b1
    return out
