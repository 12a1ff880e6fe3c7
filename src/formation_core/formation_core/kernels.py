"""Compiled (numba) kernels of the batch simulator's hot path: the per-step agent update and the tick loop.

The numpy implementation (:func:`formation_core.control.step_agents` and
:func:`formation_core.simulator.simulate` with ``backend="numpy"``) is the reference; the
functions here redo its arithmetic, operation for operation, in compiled loops over the agents,
without numpy's per-call overhead (7 agents cost microseconds, not a millisecond, per step):

* :func:`_command` — one RK4 stage of the control law of every "self" agent, assembled from one
  helper per numpy function (docs/algorithm.md, section 8, maps each to its numpy counterpart
  and equation): :func:`_tracking` (the leaders' navigational feedback, eq. 21, and Zhao's stress
  law for the followers), :func:`_pair_terms` (3-D: :func:`_pair_terms3`) over
  :func:`_sensed_neighbours` (the potentials of
  eq. 13, approach damping, predictive separation, the velocity consensus of eq. 15's f_i^v),
  :func:`_obstacle_forces` (eq. 14), :func:`_virtual_leader_forces` (eq. 15), :func:`_steering`,
  :func:`_detour`, :func:`_prioritised_saturation` (``|u_i| <= u_max``, eq. 18) and
  :func:`_brake_constraint`;
* :func:`_step` — one local-planning step (Algorithm 1): the filtered feed-forward of Zhao's
  law, the classic RK4 stages (eqs. 16-17) and the speed limits ``v_min <= |v_i| <= v_max``
  (eq. 18);
* :func:`_fly` — the batch simulator's tick loop: virtual leader (eq. 12), affine maneuver and
  targets (eq. 22), a collision screen, the agents' step and the recording.

Any number of agents: the sensed neighbours by brute force up to :data:`BRUTE_FORCE_PAIRS`
candidate pairs, above by a uniform grid (:func:`_grid`, O(N) at bounded density); the stress
rows dense or CSR as the law keeps them (:class:`StressRows`). The parameters come from public
accessors only (:meth:`LawParameters.from_law`, :func:`law_arrays`, :func:`encode_obstacles`).
2-D and 3-D states alike (d = 3: the agents' terms in space, the obstacle terms horizontal, since
obstacles are vertical prisms, as in numpy). What the kernels cannot compute at all
(:func:`unsupported`: the along-track envelope D19, the followers' recall D22, invalid limits)
``simulate(...,
backend="compiled")`` refuses by name. Inside a flight, what stays with the numpy code does so
by design, with its results and errors: a step whose state or result is not finite is refused
(status ``REFUSED``) and redone by :func:`formation_core.control.step_agents`; a possible
collision stops the loop (status ``SCREENED``) so that
:func:`formation_core.metrics.detect_collisions` and the re-planning run in Python.

What holds: the two backends are bit-identical (``test/test_kernels.py`` asserts it with
``assert_array_equal``), except with polygon obstacles whose edges are off the axes: numpy's
edge projections (``rel @ seg``, ``seg @ seg`` in ``obstacles._segments_distance``) go to
OpenBLAS, which rounds them with a fused multiply-add in an order that depends on the number of
rows of the call, which a per-point kernel cannot know; :func:`_polygon_nearest` computes
``x0 y0 + x1 y1`` and the results can differ by an ulp (asserted: 1e-10 per step, 1e-9 m per
flight; observed 3.6e-15 and 5.7e-14 m). No fast-math: the arithmetic stays IEEE and follows numpy's order of
operations and summation (in 3-D too: a row's norm is sqrt((x^2 + y^2) + z^2) as
``np.linalg.norm``, a row's dot product (a0 b0 + a2 b2) + a1 b1 as numpy's einsum, :func:`_dot`);
every sum over the neighbours N_i runs in ascending neighbour index
(numpy's brute-force order, and its KD-tree pairs are sorted the same way); CSR rows accumulate
from zero in stored order as scipy's ``csr_matvecs``; and the matrix products the reference
hands to BLAS (dense stress rows, the affine targets, the virtual leader's centroid) are BLAS
calls here too (``np.dot``, which numba sends to scipy's OpenBLAS; numpy's matmul uses its own
copy, and the pinned wheels' OpenBLAS 0.3.30 and 0.3.31 round these products alike, fused
multiply-adds included). A numpy or scipy upgrade whose BLAS rounds differently would show in
those tests first: without the shared rounding, 1-ulp differences grow to about 1e-6 m over
phase2's 400 steps (its flight is that sensitive to rounding, on either backend).

Compiled with ``cache=True``: the machine code is kept in ``__pycache__`` next to this file
(ignored by git), so only the first run on a machine, or after this file changes, pays the
compilation (10-80 s on the 2-core benchmark machine, by its load); later processes load it in about 0.3 s.

Equation numbers are those of "Affine Formation Maneuver Control for Multi-Agent Based on
Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from formation_core import control, virtual_leader
from formation_core.obstacles import Circle, Polygon, Rectangle
from formation_core.potentials import D_FLOOR, VL_PEAK

try:  # numba is optional: without it the numpy backend is the only one
    import numba

    AVAILABLE = True
    _njit = numba.njit(cache=True)
except ImportError:  # pragma: no cover - exercised only without numba
    AVAILABLE = False

    def _njit(func):
        return func


#: Statuses of :func:`_step` and :func:`_fly`.
OK, REFUSED, SCREENED, PAUSED, DONE = 0, 1, 2, 3, 4

#: Obstacle kinds of the encoded arrays (:func:`encode_obstacles`).
CIRCLE, RECTANGLE, POLYGON = 0, 1, 2


class LawParameters(NamedTuple):
    """The gains and limits of a :class:`~formation_core.control.FormationLaw` the kernels read, by name.

    Built by :meth:`from_law`; a named tuple numba compiles as a struct of floats, so the kernels
    read ``fp.kp_leader`` and no field has a hand-kept index. The fields of
    :class:`~formation_core.gains.ControllerGains` keep their names; ``u_max``, ``v_min``,
    ``v_max`` (eq. 18) and ``agent_radius`` are the law's; ``proposed`` is 1.0 for eq. 19, 0.0
    for the affine baseline.
    """

    kp_leader: float
    kv_leader: float
    kp_follower: float
    kv_follower: float
    k_ff: float
    ff_filter: float
    c1: float
    c_vl: float
    apf_a: float
    lambda_ij: float
    lambda_io: float
    lambda_iv: float
    d_agent: float
    d_react: float
    d_vl: float
    sensing_range: float
    k_damp: float
    tangential: float
    intent_time: float
    steer_horizon: float
    steer_margin: float
    separation_horizon: float
    separation_distance: float
    obstacle_brake: float
    detour: float
    u_max: float
    v_min: float
    v_max: float
    agent_radius: float
    proposed: float

    @classmethod
    def from_law(cls, law) -> LawParameters:
        """The parameters of ``law``: its gains by field name, its limits of eq. 18 and its method."""
        g = law.gains
        own = {"u_max": law.u_max, "v_min": law.v_min, "v_max": law.v_max, "agent_radius": law.agent_radius}
        own["proposed"] = 1.0 if law.proposed else 0.0
        return cls(**{name: float(own[name] if name in own else getattr(g, name)) for name in cls._fields})


#: The brute-force neighbour search up to this many candidate pairs, the uniform grid above (as
#: :data:`formation_core.control.BRUTE_FORCE_PAIRS`, where numpy switches to its KD-trees).
BRUTE_FORCE_PAIRS = control.BRUTE_FORCE_PAIRS

#: Path samples and sideways shift of the predictive obstacle steering (potentials._steering).
_STEER_SAMPLES = 12
_STEER_SHIFT = 6.0


# --------------------------------------------------------------------------- packing (Python)


def law_parameters(law) -> LawParameters:
    """:meth:`LawParameters.from_law` (the name the simulator and the agent hosts call)."""
    return LawParameters.from_law(law)


class StressRows(NamedTuple):
    """Omega without its diagonal (eq. 10) as the kernels read it: dense or CSR, never both.

    ``dense``: the (N, N) off-diagonal block, or (0, 0) when the law keeps Omega sparse
    (:attr:`~formation_core.control.FormationLaw.offdiag` is CSR above
    ``control._SPARSE_MIN_AGENTS`` agents); ``indptr``, ``indices``, ``data``: its CSR arrays,
    or empty when dense. The products follow the numpy side's: BLAS (``np.dot``) for the dense
    block, CSR rows accumulated in stored order (as scipy's ``csr_matvecs``) for the sparse one.
    """

    leader: np.ndarray
    dense: np.ndarray
    diag: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    data: np.ndarray


def law_arrays(law) -> StressRows:
    """The leader mask and stress rows of ``law`` (:class:`StressRows`) from its public accessors."""
    off = law.offdiag
    leader = np.ascontiguousarray(law.leader_mask, dtype=np.bool_)
    diag = np.ascontiguousarray(law.stress_diagonal, dtype=float)
    if isinstance(off, np.ndarray):
        empty_i, empty_f = np.zeros(0, dtype=np.int64), np.zeros(0)
        return StressRows(leader, np.ascontiguousarray(off, dtype=float), diag, empty_i, empty_i, empty_f)
    csr = off.tocsr()
    return StressRows(
        leader,
        np.zeros((0, 0)),
        diag,
        np.ascontiguousarray(csr.indptr, dtype=np.int64),
        np.ascontiguousarray(csr.indices, dtype=np.int64),
        np.ascontiguousarray(csr.data, dtype=float),
    )


def encode_obstacles(obstacles: Sequence) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """Obstacles as arrays (kind (K,), geometry (K, G), bounding disc (K, 3), window (K, 2)).

    Geometry: circle (cx, cy, r, 0, ...); rectangle (centre x, y, half width, half height, ...)
    from :meth:`~formation_core.obstacles.Rectangle.half_and_center`; polygon (V, x0, y0, x1,
    y1, ...) its V vertices as given (G = max(4, 1 + 2 V) over the polygons). Bounding disc as
    ``potentials._bounding_disc``: polygons have none (radius +inf: every agent is a candidate,
    as numpy's ``_rows_within`` takes all rows for them). Window: (appear_at, vanish_at), -inf /
    +inf when open. None when an obstacle is of another kind (see :func:`unsupported`).
    """
    k = len(obstacles)
    width = 4
    for o in obstacles:
        if isinstance(o, Polygon):
            width = max(width, 1 + 2 * len(o.vertices))
    kind = np.zeros(k, dtype=np.int64)
    geom = np.zeros((k, width))
    disc = np.zeros((k, 3))
    window = np.empty((k, 2))
    for i, o in enumerate(obstacles):
        if isinstance(o, Circle):
            kind[i] = CIRCLE
            geom[i, :3] = (o.center[0], o.center[1], o.radius)
            disc[i] = (o.center[0], o.center[1], o.radius)
        elif isinstance(o, Rectangle):
            kind[i] = RECTANGLE
            half, center = o.half_and_center()
            geom[i, :4] = (center[0], center[1], half[0], half[1])
            bhalf = 0.5 * np.array([o.width, o.height], dtype=float)
            bcentre = np.array([o.x, o.y], dtype=float) + bhalf
            disc[i] = (bcentre[0], bcentre[1], float(np.hypot(bhalf[0], bhalf[1])))
        elif isinstance(o, Polygon):
            kind[i] = POLYGON
            verts = np.asarray(o.vertices, dtype=float)
            geom[i, 0] = verts.shape[0]
            geom[i, 1 : 1 + verts.size] = verts.ravel()
            disc[i] = (0.0, 0.0, math.inf)
        else:
            return None
        window[i, 0] = -math.inf if o.appear_at is None else o.appear_at
        window[i, 1] = math.inf if o.vanish_at is None else o.vanish_at
    return kind, geom, disc, window


def recall_law(law) -> bool:
    """Whether ``law`` is the proposed law with ``follower_recall`` or ``recall_limit`` on (D22),
    which the kernels do not implement."""
    return law.proposed and (law.gains.follower_recall > 0.0 or law.gains.recall_limit > 0.0)


def unsupported(law, dim: int, obstacles: Sequence) -> str | None:
    """What the kernels cannot compute for this law, state dimension and obstacles; None: everything.

    Any number of agents is supported (brute-force or grid neighbour search, dense or CSR
    stress rows). The reasons name the field: ``numba`` (not installed), ``dim`` (only d = 2, 3),
    ``limits`` (limits that :func:`formation_core.control.limits_ok` rejects: the numpy code
    raises for them), ``limits.u_along`` (D19), ``gains.follower_recall`` / ``recall_limit``
    (D22) and ``obstacles`` (a kind other than circle, rectangle and polygon).
    """
    if not AVAILABLE:
        return "numba is not installed"
    if dim not in (2, 3):
        return f"dim: the kernels fly 2-D and 3-D states only, got d = {dim}"
    if not control.limits_ok(law):
        return "limits: u_max >= 0 and 0 <= v_min <= v_max are required (the numpy code raises)"
    if law.u_along is not None:
        return "limits.u_along: the along-track envelope (D19) is numpy-only"
    if recall_law(law):
        return "gains.follower_recall / recall_limit: the followers' recall (D22) is numpy-only"
    others = sorted({type(o).__name__ for o in obstacles if not isinstance(o, (Circle, Rectangle, Polygon))})
    if others:
        return f"obstacles: only circles, rectangles and polygons are compiled, got {', '.join(others)}"
    return None


def supported(law, n_self: int, n_world: int, dim: int, obstacles: Sequence) -> bool:
    """Whether the kernels compute this step (:func:`unsupported` is None; any ``n_self``, ``n_world``)."""
    del n_self, n_world  # any number of agents
    return unsupported(law, dim, obstacles) is None


# --------------------------------------------------------------------------- obstacle geometry


@_njit
def _polygon_nearest(g: np.ndarray, x: float, y: float) -> tuple[float, float, float]:
    """``obstacles._segments_distance`` of one point: (distance, closest x, y) to the polygon's edges.

    The edges in vertex order, the first strictly nearest foot kept, as the numpy loop does.
    """
    nv = int(g[0])
    best = math.inf
    cx = cy = 0.0
    for k in range(nv):
        kk = (k + 1) % nv
        ax, ay = g[1 + 2 * k], g[2 + 2 * k]
        sx, sy = g[1 + 2 * kk] - ax, g[2 + 2 * kk] - ay
        length2 = sx * sx + sy * sy
        s = min(max(((x - ax) * sx + (y - ay) * sy) / length2, 0.0), 1.0)
        fx, fy = ax + s * sx, ay + s * sy
        ex, ey = x - fx, y - fy
        d2 = ex * ex + ey * ey
        if d2 < best:
            best, cx, cy = d2, fx, fy
    return math.sqrt(best), cx, cy


@_njit
def _polygon_inside(g: np.ndarray, x: float, y: float) -> bool:
    """``obstacles._inside_even_odd`` of one point: the crossing-number test."""
    nv = int(g[0])
    inside = False
    for k in range(nv):
        kk = (k + 1) % nv
        x1, y1, x2, y2 = g[1 + 2 * k], g[2 + 2 * k], g[1 + 2 * kk], g[2 + 2 * kk]
        if (y1 > y) != (y2 > y):
            x_cross = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if x < x_cross:
                inside = not inside
    return inside


@_njit
def _signed_distance(kind: int, g: np.ndarray, x: float, y: float) -> float:
    """``Circle/Rectangle/Polygon._signed_distance_xy`` of one point (negative inside) [m]."""
    if kind == CIRCLE:
        return math.hypot(x - g[0], y - g[1]) - g[2]
    if kind == POLYGON:
        d = _polygon_nearest(g, x, y)[0]
        return -d if _polygon_inside(g, x, y) else d
    q0 = abs(x - g[0]) - g[2]
    q1 = abs(y - g[1]) - g[3]
    outside = math.hypot(max(q0, 0.0), max(q1, 0.0))
    inside = min(max(q0, q1), 0.0)
    return outside + inside


@_njit
def _closest_point(kind: int, g: np.ndarray, x: float, y: float) -> tuple[float, float]:
    """``Circle/Rectangle/Polygon._closest_points_xy`` of one point."""
    if kind == CIRCLE:
        rx = x - g[0]
        ry = y - g[1]
        norm = math.hypot(rx, ry)
        if norm == 0.0:
            rx, ry, norm = 1.0, 0.0, 1.0
        return g[0] + g[2] * rx / norm, g[1] + g[2] * ry / norm
    if kind == POLYGON:
        _, cx, cy = _polygon_nearest(g, x, y)
        return cx, cy
    lo0, lo1 = g[0] - g[2], g[1] - g[3]
    hi0, hi1 = g[0] + g[2], g[1] + g[3]
    cx = min(max(x, lo0), hi0)
    cy = min(max(y, lo1), hi1)
    r0, r1 = x - g[0], y - g[1]
    q0, q1 = abs(r0) - g[2], abs(r1) - g[3]
    if q0 < 0.0 and q1 < 0.0:  # interior: push to the side with the least depth
        if q0 >= q1:
            cx = hi0 if r0 >= 0.0 else lo0
        else:
            cy = hi1 if r1 >= 0.0 else lo1
    return cx, cy


@_njit
def _barrier_slope(d: float, d0: float, a: float) -> float:
    """``potentials.barrier_slope`` of one distance: phi'(d; d0) inside d0, else 0."""
    d = max(d, D_FLOOR)
    if d < d0:
        return a * (d * d - d0 * d0) / (d * d * d)
    return 0.0


@_njit
def _sign(x: float) -> float:
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x  # 0.0 (or NaN) as np.sign


@_njit
def _clip_norm(x: float, y: float, limit: float) -> tuple[float, float]:
    """``integrate._saturate_rows`` of one row: scaled to ``limit`` when longer, else unchanged."""
    norm = math.sqrt(x * x + y * y)
    if norm > limit:
        scale = limit / norm
        return x * scale, y * scale
    return x, y


@_njit
def _norm(x: float, y: float, z: float, three: bool) -> float:
    """``potentials._row_norm`` of one row (x, y) or (x, y, z): ``np.linalg.norm``'s sqrt((x^2 + y^2) + z^2).

    numpy reduces the squares of a short row in index order, so d = 2 is sqrt(x^2 + y^2) and
    d = 3 adds z^2 last (``z`` is not read when ``three`` is False).
    """
    s = x * x + y * y
    if three:
        s = s + z * z
    return math.sqrt(s)


@_njit
def _dot(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float, three: bool) -> float:
    """``np.einsum("ij,ij->i", a, b)`` of one row pair, in numpy's order of operations.

    d = 2: a0 b0 + a1 b1. d = 3: (a0 b0 + a2 b2) + a1 b1, the order numpy 2.x's einsum
    sum-of-products loop takes for rows of three (observed on every row length and stride
    ``test_kernels.test_einsum_order`` tries; the 3-D identity tests would show a change).
    """
    if three:
        return (a0 * b0 + a2 * b2) + a1 * b1
    return a0 * b0 + a1 * b1


@_njit
def _clip_norm3(x: float, y: float, z: float, limit: float, three: bool) -> tuple[float, float, float]:
    """:func:`_clip_norm` of a row of d = 2 (``z`` ignored, returned as is) or d = 3."""
    norm = _norm(x, y, z, three)
    if norm > limit:
        scale = limit / norm
        return x * scale, y * scale, z * scale
    return x, y, z


# --------------------------------------------------------------------------- neighbours and stress rows


@_njit
def _grid(wp: np.ndarray, alive: np.ndarray, radius: float):
    """A uniform grid (cell list) of the live agents at positions ``wp``, for :func:`_sensed_neighbours`.

    Cells of at least ``radius`` (doubled while the grid would have more than 4 N + 64 cells, so
    a sparse swarm costs O(N) memory too); the agents are counting-sorted by cell, in index order
    within a cell. Returns (x0, y0, cell, nx, ny, start, order): the agents of cell (cx, cy) are
    ``order[start[c]:start[c + 1]]`` with c = cx * ny + cy. Agents with a non-finite position are
    left out (no distance to them is below ``radius``, as in the brute force).
    """
    n = wp.shape[0]
    x0 = y0 = math.inf
    x1 = y1 = -math.inf
    for j in range(n):
        if alive[j] and math.isfinite(wp[j, 0]) and math.isfinite(wp[j, 1]):
            x0, x1 = min(x0, wp[j, 0]), max(x1, wp[j, 0])
            y0, y1 = min(y0, wp[j, 1]), max(y1, wp[j, 1])
    if x0 > x1:  # nobody alive
        x0 = y0 = x1 = y1 = 0.0
    cell = radius
    nx = int((x1 - x0) / cell) + 1
    ny = int((y1 - y0) / cell) + 1
    while nx * ny > 4 * n + 64:
        cell *= 2.0
        nx = int((x1 - x0) / cell) + 1
        ny = int((y1 - y0) / cell) + 1
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    home = np.full(n, -1, dtype=np.int64)
    for j in range(n):
        if alive[j] and math.isfinite(wp[j, 0]) and math.isfinite(wp[j, 1]):
            cx = min(int((wp[j, 0] - x0) / cell), nx - 1)
            cy = min(int((wp[j, 1] - y0) / cell), ny - 1)
            home[j] = cx * ny + cy
            start[home[j] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(start[nx * ny], dtype=np.int64)
    for j in range(n):
        if home[j] >= 0:
            order[fill[home[j]]] = j
            fill[home[j]] += 1
    return x0, y0, cell, nx, ny, start, order


@_njit
def _sensed_neighbours(
    i: int,
    x: float,
    y: float,
    z: float,
    wp: np.ndarray,
    alive: np.ndarray,
    radius: float,
    brute: bool,
    grid,
    out: np.ndarray,
) -> int:
    """``control.sensed_pairs`` of one agent: the live j != i with |p_i - p_j| < radius (eq. 6).

    Written into ``out`` in ascending j (the order of every sum over N_i, as numpy lists its
    pairs); returns their number. ``brute``: test every agent, else the 3 x 3 cells of ``grid``
    (:func:`_grid`) round the agent's cell, whose ascending runs are merged (``out`` has
    2 N + 18 entries: the rest is the merge's scratch, so that the search allocates nothing).
    In 3-D (``wp`` of three columns; ``z`` is read only then) the grid stays horizontal: a
    neighbour closer than ``radius`` in space is closer in x, y, and the distance test is 3-D.
    """
    three = wp.shape[1] == 3
    count = 0
    if brute:
        for j in range(wp.shape[0]):
            if j == i or not alive[j]:
                continue
            dz = z - wp[j, 2] if three else 0.0
            if _norm(x - wp[j, 0], y - wp[j, 1], dz, three) < radius:
                out[count] = j
                count += 1
        return count
    x0, y0, cell, nx, ny, start, order = grid
    fx, fy = (x - x0) / cell, (y - y0) / cell
    if not (fx >= -1.0 and fx < nx + 1.0 and fy >= -1.0 and fy < ny + 1.0):
        return 0  # farther than a cell from every agent (or not finite)
    cx, cy = math.floor(fx), math.floor(fy)
    # The neighbours of each of the (up to 9) cells, ascending within a cell, as runs of scratch.
    n = wp.shape[0]
    scratch = out[n : 2 * n]
    heads = out[2 * n : 2 * n + 9]
    ends = out[2 * n + 9 : 2 * n + 18]
    runs = 0
    found = 0
    for gx in range(max(cx - 1, 0), min(cx + 2, nx)):
        for gy in range(max(cy - 1, 0), min(cy + 2, ny)):
            c = gx * ny + gy
            heads[runs] = found
            for q in range(start[c], start[c + 1]):
                j = order[q]
                if j == i:
                    continue
                dz = z - wp[j, 2] if three else 0.0
                if _norm(x - wp[j, 0], y - wp[j, 1], dz, three) < radius:
                    scratch[found] = j
                    found += 1
            ends[runs] = found
            if found > heads[runs]:
                runs += 1
    _merge_runs(out, n, scratch, heads, ends, runs, found)
    return found


@_njit
def _merge_runs(
    out: np.ndarray, n: int, scratch: np.ndarray, heads: np.ndarray, ends: np.ndarray, runs: int, found: int
) -> None:
    """Merge the ascending runs ``scratch[heads[q]:ends[q]]`` (q < ``runs``, adjacent, together
    ``scratch[:found]``) into ``out[:found]``, ascending: pairwise two-way merges, ping-ponging
    between ``scratch`` and ``out[:n]``, about log2(runs) passes of ``found`` entries (the runs'
    values are distinct agent indices, so the result is that of any stable merge)."""
    src, dst = scratch, out[:n]
    in_out = False  # whether the runs are in ``out`` (``src`` is ``out``)
    while runs > 1:
        merged = 0
        for q in range(0, runs, 2):
            a, a_end = heads[q], ends[q]
            w = a
            if q + 1 < runs:
                b, b_end = heads[q + 1], ends[q + 1]
                while a < a_end and b < b_end:
                    if src[b] < src[a]:
                        dst[w] = src[b]
                        b += 1
                    else:
                        dst[w] = src[a]
                        a += 1
                    w += 1
                while b < b_end:
                    dst[w] = src[b]
                    b += 1
                    w += 1
                end = b_end
            else:
                end = a_end
            while a < a_end:
                dst[w] = src[a]
                a += 1
                w += 1
            heads[merged] = heads[q]
            ends[merged] = end
            merged += 1
        runs = merged
        src, dst = dst, src
        in_out = not in_out
    if not in_out:
        for q in range(found):
            out[q] = scratch[q]


@_njit
def _candidates(
    idx: np.ndarray,
    p0: np.ndarray,
    v0: np.ndarray,
    wp: np.ndarray,
    wv: np.ndarray,
    alive: np.ndarray,
    radius: float,
    h: float,
    u_max: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Candidate neighbours of every self agent for all four RK4 stages of a step, ascending.

    At stage time tau <= h an agent's stage position is p0 + tau v0 + e with |e| <= h^2 u_max / 2
    (every stage command is within u_max, eq. 18) and a neighbour's dead-reckoned one
    p_j + tau v_j, so their distance differs from the initial one by at most
    h |v0 - v_j| + h^2 u_max / 2, and |v0 - v_j| <= |v0 - c| + |v_j - c| for any velocity c
    (here the first self agent's): whoever is sensed (closer than ``radius``) at any stage is
    within ``radius + margin`` at the start, with margin = h (max |v0 - c| + max |v_j - c|) +
    h^2 u_max / 2 (plus a rounding slack); a swarm flying in formation has a margin of about
    h^2 u_max / 2. One grid search per step then leaves each stage a filter of an already sorted list.
    Returns (start (M + 1,), candidates): agent r's are ``candidates[start[r]:start[r + 1]]``;
    both empty when the margin is not below ``radius`` (fast agents, u_max = inf, non-finite
    speeds): the stages then search themselves.
    """
    m, n = idx.shape[0], wp.shape[0]
    three = wp.shape[1] == 3
    empty = np.zeros(0, dtype=np.int64)
    v_self = v_world = big = 0.0
    c0 = v0[0, 0] if m else 0.0
    c1 = v0[0, 1] if m else 0.0
    c2 = v0[0, 2] if m and three else 0.0
    for r in range(m):
        speed = _norm(v0[r, 0] - c0, v0[r, 1] - c1, (v0[r, 2] - c2) if three else 0.0, three)
        if not math.isfinite(speed):
            return empty, empty
        v_self = max(v_self, speed)
    for j in range(n):
        if alive[j]:
            speed = _norm(wv[j, 0] - c0, wv[j, 1] - c1, (wv[j, 2] - c2) if three else 0.0, three)
            if not math.isfinite(speed):
                return empty, empty
            v_world = max(v_world, speed)
            if _finite(wp[j]):
                for c in range(wp.shape[1]):
                    big = max(big, abs(wp[j, c]))
    margin = h * (v_self + v_world) + 0.5 * h * h * u_max
    margin = margin * (1.0 + 1e-6) + 1e-6 * (1.0 + big)
    if not margin < radius:
        return empty, empty
    reach = radius + margin
    grid = _grid(wp, alive, reach)
    start = np.zeros(m + 1, dtype=np.int64)
    cand = np.empty(max(16, 32 * m), dtype=np.int64)
    nbrs = np.empty(2 * n + 18, dtype=np.int64)
    total = 0
    for r in range(m):
        z0 = p0[r, 2] if three else 0.0
        count = _sensed_neighbours(idx[r], p0[r, 0], p0[r, 1], z0, wp, alive, reach, False, grid, nbrs)
        if total + count > cand.shape[0]:
            grown = np.empty(2 * (total + count), dtype=np.int64)
            grown[:total] = cand[:total]
            cand = grown
        cand[total : total + count] = nbrs[:count]
        total += count
        start[r + 1] = total
    return start, cand[:total]


@_njit
def _stress_rows_dot(
    off_f: np.ndarray, indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, fidx: np.ndarray, x: np.ndarray
) -> np.ndarray:
    """``law.offdiag_rows(fidx) @ x`` (the stress products of Zhao's law and its feed-forward).

    Dense rows ``off_f`` through BLAS (``np.dot``, as numpy's matmul); CSR rows (``indptr``
    non-empty) accumulated in stored order from zero, as scipy's ``csr_matvecs`` does.
    """
    n_f = fidx.shape[0]
    if indptr.shape[0]:
        out = np.empty((n_f, x.shape[1]))
        for f in range(n_f):
            i = fidx[f]
            for c in range(x.shape[1]):
                acc = 0.0
                for q in range(indptr[i], indptr[i + 1]):
                    acc += data[q] * x[indices[q], c]
                out[f, c] = acc
        return out
    if n_f:
        return np.dot(off_f, x)
    return np.zeros((0, x.shape[1]))


# --------------------------------------------------------------------------- control law: one agent's terms


@_njit
def _tracking(
    idx: np.ndarray,
    p: np.ndarray,
    v: np.ndarray,
    tau: float,
    leader: np.ndarray,
    frow: np.ndarray,
    e_off: np.ndarray,
    diag: np.ndarray,
    off_wv: np.ndarray,
    feed: np.ndarray,
    p_star: np.ndarray,
    v_star: np.ndarray,
    a_star: np.ndarray,
    fp: LawParameters,
    u_out: np.ndarray,
    goal: np.ndarray,
) -> None:
    """The tracking part of ``control._accelerations``: the leaders' navigational feedback (eq. 21)
    on the references extrapolated over the step, Zhao's stress law for the followers; ``goal``:
    where each agent's tracking term leads it (the detour's side)."""
    for r in range(idx.shape[0]):
        i = idx[r]
        if leader[i]:
            for c in range(p.shape[1]):
                a_ref = a_star[i, c]
                v_ref = v_star[i, c] + a_ref * tau
                p_ref = p_star[i, c] + v_star[i, c] * tau + (0.5 * a_ref) * tau * tau
                u_out[r, c] = a_ref + fp.kp_leader * (p_ref - p[r, c]) + fp.kv_leader * (v_ref - v[r, c])
                goal[r, c] = p_ref
        else:
            dg = diag[i]
            f = frow[r]
            for c in range(p.shape[1]):
                e_p = dg * p[r, c] + e_off[f, c]
                e_v = dg * v[r, c] + off_wv[f, c]
                u_out[r, c] = feed[r, c] - (fp.kp_follower * e_p + fp.kv_follower * e_v) / dg
                goal[r, c] = -e_off[f, c] / dg  # the point where Zhao's stress term vanishes


@_njit
def _interagent(dx: float, dy: float, dist: float, fp: LawParameters) -> tuple[float, float]:
    """``potentials._interagent`` of one close pair: -lambda_ij phi'(d; d_agent) p_ij / d (eq. 13)."""
    safe = max(dist, D_FLOOR)
    w = -fp.lambda_ij * _barrier_slope(dist, fp.d_agent, fp.apf_a) / safe
    return w * dx, w * dy


@_njit
def _damping(dx: float, dy: float, dist: float, rvx: float, rvy: float, fp: LawParameters) -> tuple[float, float]:
    """``potentials._damping`` of one close pair: the proximity-weighted approach damping."""
    dd = max(dist, D_FLOOR)
    n0, n1 = dx / dd, dy / dd
    closing = rvx * n0 + rvy * n1
    weight = min(max(1.0 - dd / fp.d_agent, 0.0), 1.0)
    w = -fp.k_damp * weight * min(closing, 0.0)
    return w * n0, w * n1


@_njit
def _separation(dx: float, dy: float, rvx: float, rvy: float, fp: LawParameters) -> tuple[float, float]:
    """``potentials._separation`` of one sensed pair: the predictive separation at closest approach."""
    sep_h, sep_d = fp.separation_horizon, fp.separation_distance
    vv = rvx * rvx + rvy * rvy
    closing = -(dx * rvx + dy * rvy)
    if not (vv > 1e-12 and closing > 0.0):  # numpy's t_ca = closing / max(vv, 1e-12) is not > 0
        return 0.0, 0.0
    t_ca = closing / vv
    if t_ca > 0.0 and t_ca < sep_h:
        mx, my = dx + rvx * t_ca, dy + rvy * t_ca
        d_ca = math.sqrt(mx * mx + my * my)
        if d_ca < sep_d:
            if d_ca > 1e-6:
                dd = max(d_ca, 1e-12)
                e0, e1 = mx / dd, my / dd
            else:
                lx, ly = -rvy, rvx
                ln = max(math.sqrt(lx * lx + ly * ly), 1e-12)
                e0, e1 = lx / ln, ly / ln
            tc = max(t_ca, 0.05)
            w = (sep_d - d_ca) / (tc * tc)
            return w * e0, w * e1
    return 0.0, 0.0


@_njit
def _pair_terms(
    x: float,
    y: float,
    vx: float,
    vy: float,
    nbrs: np.ndarray,
    lo: int,
    hi: int,
    radius: float,
    wp: np.ndarray,
    wv: np.ndarray,
    fp: LawParameters,
) -> tuple[float, float, float, float, float, float, float, float]:
    """The pair terms of ``control._accelerations`` over the sensed neighbours N_i (eq. 6), each
    summed in neighbour order: (interagent potential eq. 13, approach damping, predictive
    separation, velocity consensus sum of eq. 15's f_i^v), x and y of each.

    ``nbrs[lo:hi]``: ascending candidates, of which those closer than ``radius`` are N_i (the
    test of :func:`_sensed_neighbours`, on the same distance the terms use: a candidate list of
    :func:`_candidates` is filtered here, in the same pass; an already sensed list passes whole).
    """
    pot0 = pot1 = damp0 = damp1 = sep0 = sep1 = rel0 = rel1 = 0.0
    for q in range(lo, hi):
        j = nbrs[q]
        dx, dy = x - wp[j, 0], y - wp[j, 1]
        dist = math.sqrt(dx * dx + dy * dy)
        if not dist < radius:
            continue
        rvx, rvy = vx - wv[j, 0], vy - wv[j, 1]
        if max(dist, D_FLOOR) < fp.d_agent:
            if fp.lambda_ij != 0.0:
                f0, f1 = _interagent(dx, dy, dist, fp)
                pot0 += f0
                pot1 += f1
            if fp.k_damp != 0.0:
                f0, f1 = _damping(dx, dy, dist, rvx, rvy, fp)
                damp0 += f0
                damp1 += f1
        if fp.separation_horizon > 0.0:
            f0, f1 = _separation(dx, dy, rvx, rvy, fp)
            sep0 += f0
            sep1 += f1
        if dist < fp.sensing_range:
            rel0 += rvx
            rel1 += rvy
    return pot0, pot1, damp0, damp1, sep0, sep1, rel0, rel1


@_njit
def _interagent3(dx: float, dy: float, dz: float, dist: float, fp: LawParameters) -> tuple[float, float, float]:
    """:func:`_interagent` of a 3-D pair (``potentials._interagent`` for d = 3)."""
    safe = max(dist, D_FLOOR)
    w = -fp.lambda_ij * _barrier_slope(dist, fp.d_agent, fp.apf_a) / safe
    return w * dx, w * dy, w * dz


@_njit
def _damping3(
    dx: float, dy: float, dz: float, dist: float, rvx: float, rvy: float, rvz: float, fp: LawParameters
) -> tuple[float, float, float]:
    """:func:`_damping` of a 3-D pair: the closing speed in numpy's einsum order (:func:`_dot`)."""
    dd = max(dist, D_FLOOR)
    n0, n1, n2 = dx / dd, dy / dd, dz / dd
    closing = _dot(rvx, rvy, rvz, n0, n1, n2, True)
    weight = min(max(1.0 - dd / fp.d_agent, 0.0), 1.0)
    w = -fp.k_damp * weight * min(closing, 0.0)
    return w * n0, w * n1, w * n2


@_njit
def _separation3(
    dx: float, dy: float, dz: float, rvx: float, rvy: float, rvz: float, fp: LawParameters
) -> tuple[float, float, float]:
    """:func:`_separation` of a 3-D pair; the head-on fallback direction stays horizontal,
    (-v_ij,y, v_ij,x, 0), as numpy's ``left``."""
    sep_h, sep_d = fp.separation_horizon, fp.separation_distance
    vv = _dot(rvx, rvy, rvz, rvx, rvy, rvz, True)
    closing = -_dot(dx, dy, dz, rvx, rvy, rvz, True)
    if not (vv > 1e-12 and closing > 0.0):  # numpy's t_ca = closing / max(vv, 1e-12) is not > 0
        return 0.0, 0.0, 0.0
    t_ca = closing / vv
    if t_ca > 0.0 and t_ca < sep_h:
        mx, my, mz = dx + rvx * t_ca, dy + rvy * t_ca, dz + rvz * t_ca
        d_ca = _norm(mx, my, mz, True)
        if d_ca < sep_d:
            if d_ca > 1e-6:
                dd = max(d_ca, 1e-12)
                e0, e1, e2 = mx / dd, my / dd, mz / dd
            else:
                lx, ly = -rvy, rvx
                ln = max(math.sqrt(lx * lx + ly * ly), 1e-12)
                e0, e1, e2 = lx / ln, ly / ln, 0.0 / ln
            tc = max(t_ca, 0.05)
            w = (sep_d - d_ca) / (tc * tc)
            return w * e0, w * e1, w * e2
    return 0.0, 0.0, 0.0


@_njit
def _pair_terms3(
    x: float,
    y: float,
    z: float,
    vx: float,
    vy: float,
    vz: float,
    nbrs: np.ndarray,
    lo: int,
    hi: int,
    radius: float,
    wp: np.ndarray,
    wv: np.ndarray,
    fp: LawParameters,
) -> tuple[float, float, float, float, float, float, float, float, float, float, float, float]:
    """:func:`_pair_terms` of a 3-D agent (``wp``, ``wv`` of three columns): x, y and z of each term.

    A separate function so that the 2-D one computes nothing more than it did before 3-D came.
    """
    pot0 = pot1 = pot2 = damp0 = damp1 = damp2 = sep0 = sep1 = sep2 = rel0 = rel1 = rel2 = 0.0
    for q in range(lo, hi):
        j = nbrs[q]
        dx, dy = x - wp[j, 0], y - wp[j, 1]
        dz = z - wp[j, 2]
        dist = _norm(dx, dy, dz, True)
        if not dist < radius:
            continue
        rvx, rvy = vx - wv[j, 0], vy - wv[j, 1]
        rvz = vz - wv[j, 2]
        if max(dist, D_FLOOR) < fp.d_agent:
            if fp.lambda_ij != 0.0:
                f0, f1, f2 = _interagent3(dx, dy, dz, dist, fp)
                pot0 += f0
                pot1 += f1
                pot2 += f2
            if fp.k_damp != 0.0:
                f0, f1, f2 = _damping3(dx, dy, dz, dist, rvx, rvy, rvz, fp)
                damp0 += f0
                damp1 += f1
                damp2 += f2
        if fp.separation_horizon > 0.0:
            f0, f1, f2 = _separation3(dx, dy, dz, rvx, rvy, rvz, fp)
            sep0 += f0
            sep1 += f1
            sep2 += f2
        if dist < fp.sensing_range:
            rel0 += rvx
            rel1 += rvy
            rel2 += rvz
    return pot0, pot1, pot2, damp0, damp1, damp2, sep0, sep1, sep2, rel0, rel1, rel2


@_njit
def _disc_margins(x: float, y: float, odisc: np.ndarray, oactive: np.ndarray, gap: np.ndarray) -> None:
    """``potentials._disc_margins`` of one agent: its (conservative) gap to each bounding disc."""
    for k in range(odisc.shape[0]):
        if oactive[k]:
            gp = math.hypot(x - odisc[k, 0], y - odisc[k, 1]) - odisc[k, 2]
            gap[k] = gp - 1e-6 * (1.0 + abs(gp) + odisc[k, 2])


@_njit
def _obstacle_forces(
    x: float,
    y: float,
    vx: float,
    vy: float,
    u0: float,
    u1: float,
    okind: np.ndarray,
    ogeom: np.ndarray,
    gap: np.ndarray,
    oactive: np.ndarray,
    fp: LawParameters,
) -> tuple[float, float]:
    """``potentials._obstacle_forces`` of one agent: the obstacle potential (eq. 14) with its
    tangential share, the heading taken from the intent v + intent_time u."""
    agent_r = fp.agent_radius
    wx, wy = vx + fp.intent_time * u0, vy + fp.intent_time * u1
    speed = math.sqrt(wx * wx + wy * wy)
    hx, hy = wx / max(speed, 1e-9), wy / max(speed, 1e-9)
    ob0 = ob1 = 0.0
    for k in range(okind.shape[0]):
        if not oactive[k] or not gap[k] < agent_r + fp.d_react:
            continue
        sd = _signed_distance(okind[k], ogeom[k], x, y)
        if not sd - agent_r < fp.d_react:
            continue
        cx, cy = _closest_point(okind[k], ogeom[k], x, y)
        ax, ay = x - cx, y - cy
        nn = max(math.sqrt(ax * ax + ay * ay), 1e-12)
        n0, n1 = ax / nn, ay / nn
        if sd < 0.0:
            n0, n1 = -n0, -n1
        mag = -fp.lambda_io * _barrier_slope(sd - agent_r, fp.d_react, fp.apf_a)
        f0, f1 = mag * n0, mag * n1
        if fp.tangential > 0.0:
            t0, t1 = -n1, n0
            side = _sign(t0 * hx + t1 * hy)
            if side == 0.0:
                side = 1.0
            approach = max(0.0, -(n0 * hx + n1 * hy))
            w = fp.tangential * mag * approach * side
            f0, f1 = f0 + w * t0, f1 + w * t1
        ob0 += f0
        ob1 += f1
    return ob0, ob1


@_njit
def _virtual_leader_forces(
    x: float, y: float, z: float, vlp0: float, vlp1: float, vlp2: float, three: bool, fp: LawParameters
) -> tuple[float, float, float]:
    """``potentials.virtual_leader_forces`` of one agent: the attraction beyond d_vl (eq. 15)."""
    if fp.lambda_iv == 0.0:
        return 0.0, 0.0, 0.0
    ex, ey, ez = x - vlp0, y - vlp1, z - vlp2
    d = max(_norm(ex, ey, ez, three), D_FLOOR)
    slope = 0.0
    if d > fp.d_vl:
        dc = min(d, VL_PEAK * fp.d_vl)  # held at the peak beyond sqrt(3) d_vl
        slope = fp.apf_a * (dc * dc - fp.d_vl * fp.d_vl) / (dc * dc * dc)
    w = -fp.lambda_iv * slope / d
    return w * ex, w * ey, w * ez


@_njit
def _steering(
    x: float,
    y: float,
    vx: float,
    vy: float,
    vlp0: float,
    vlp1: float,
    okind: np.ndarray,
    ogeom: np.ndarray,
    gap: np.ndarray,
    oactive: np.ndarray,
    taus: np.ndarray,
    fp: LawParameters,
) -> tuple[float, float]:
    """``potentials._steering`` of one agent: the predictive obstacle steering (not a potential)."""
    st0 = st1 = 0.0
    speed = math.sqrt(vx * vx + vy * vy)
    if not speed > 1e-6:
        return st0, st1
    agent_r, margin = fp.agent_radius, fp.steer_margin
    reach = agent_r + margin + speed * fp.steer_horizon
    hx, hy = vx / max(speed, 1e-9), vy / max(speed, 1e-9)
    nx, ny = -hy, hx
    outward = -_sign((vlp0 - x) * nx + (vlp1 - y) * ny)
    for k in range(okind.shape[0]):
        if not oactive[k] or not gap[k] < reach:
            continue
        first = -1
        for s_ in range(_STEER_SAMPLES):
            clear = _signed_distance(okind[k], ogeom[k], x + taus[s_] * vx, y + taus[s_] * vy) - agent_r
            if clear < margin:
                first = s_
                break
        if first < 0:
            continue
        tf = taus[first]
        ahead_x, ahead_y = x + tf * vx, y + tf * vy
        clear = _signed_distance(okind[k], ogeom[k], ahead_x, ahead_y) - agent_r
        need = 2.0 * (margin - clear) / (tf * tf)
        best_p = best_m = math.inf
        for s_ in range(_STEER_SAMPLES):
            ax, ay = x + taus[s_] * vx, y + taus[s_] * vy
            cp = _signed_distance(okind[k], ogeom[k], ax + _STEER_SHIFT * nx, ay + _STEER_SHIFT * ny)
            cm = _signed_distance(okind[k], ogeom[k], ax + -_STEER_SHIFT * nx, ay + -_STEER_SHIFT * ny)
            best_p = min(best_p, cp)
            best_m = min(best_m, cm)
        diff = best_p - best_m
        side = _sign(diff) if abs(diff) > 0.25 * _STEER_SHIFT else outward
        if side == 0.0:
            side = 1.0
        w = need * side
        st0 += w * nx
        st1 += w * ny
    return st0, st1


@_njit
def _prioritised_saturation(
    fs0: float, fs1: float, fs2: float, fr0: float, fr1: float, fr2: float, u_max: float, three: bool
) -> tuple[float, float, float]:
    """The saturation of ``control._accelerations`` (eq. 18 prioritised): the safety command
    ``f_safe`` gets the budget first, the rest ``f_rest`` loses its part against it and shares
    what is left (the third components are 0 and unused in 2-D)."""
    us0, us1, us2 = _clip_norm3(fs0, fs1, fs2, u_max, three)
    safe_norm = _norm(us0, us1, us2, three)
    sn = max(safe_norm, 1e-12)
    sh0, sh1, sh2 = us0 / sn, us1 / sn, us2 / sn
    against = min(_dot(fr0, fr1, fr2, sh0, sh1, sh2, three), 0.0)
    fr0, fr1, fr2 = fr0 - against * sh0, fr1 - against * sh1, fr2 - against * sh2
    budget = max(u_max - safe_norm, 0.0)
    fr0, fr1, fr2 = _clip_norm3(fr0, fr1, fr2, budget, three)
    return us0 + fr0, us1 + fr1, us2 + fr2


# --------------------------------------------------------------------------- control law: one RK4 stage


@_njit
def _command(
    idx: np.ndarray,
    p: np.ndarray,
    v: np.ndarray,
    tau: float,
    wp0: np.ndarray,
    wv: np.ndarray,
    alive: np.ndarray,
    leader: np.ndarray,
    frow: np.ndarray,
    stress,
    cands,
    diag: np.ndarray,
    off_wv: np.ndarray,
    feed: np.ndarray,
    p_star: np.ndarray,
    v_star: np.ndarray,
    a_star: np.ndarray,
    vl_p0: np.ndarray,
    vl_v0: np.ndarray,
    vl_a: np.ndarray,
    okind: np.ndarray,
    ogeom: np.ndarray,
    odisc: np.ndarray,
    oactive: np.ndarray,
    fp: LawParameters,
    u_out: np.ndarray,
    apf_out: np.ndarray,
) -> None:
    """``control._accelerations`` of the agents ``idx`` at stage state (p, v), time t_k + tau.

    Writes the saturated command u_i (eqs. 19-21, 18) into ``u_out`` and |f_i^p| (eqs. 13-15)
    into ``apf_out``. ``frow[r]``: the row of self agent r among the followers' stress rows
    ``stress`` = (dense rows, indptr, indices, data, follower indices), see
    :func:`_stress_rows_dot` (-1 for leaders); ``cands``: the step's candidate neighbours
    (:func:`_candidates`; empty: this stage searches, brute force or grid); ``off_wv``: the
    stress rows times ``world.v``;
    ``feed``: (M, 2) the (filtered) feed-forward; ``oactive``: the obstacles in force. Each
    term is a helper named after its numpy function (docs/algorithm.md, section 8).
    """
    m = idx.shape[0]
    n, d = wp0.shape
    three = d == 3
    # The neighbours dead-reckoned over the step from their samples.
    wp = np.empty((n, d))
    for j in range(n):
        for c in range(d):
            wp[j, c] = wp0[j, c] + wv[j, c] * tau
    off_f, indptr, indices, data, fidx = stress
    e_off = _stress_rows_dot(off_f, indptr, indices, data, fidx, wp)
    goal = np.empty((m, d))
    _tracking(idx, p, v, tau, leader, frow, e_off, diag, off_wv, feed, p_star, v_star, a_star, fp, u_out, goal)
    u_max = fp.u_max
    if fp.proposed == 0.0:  # the affine baseline: f_i^d alone, saturated
        for r in range(m):
            if three:
                u_out[r, 0], u_out[r, 1], u_out[r, 2] = _clip_norm3(u_out[r, 0], u_out[r, 1], u_out[r, 2], u_max, True)
            else:
                u_out[r, 0], u_out[r, 1] = _clip_norm(u_out[r, 0], u_out[r, 1], u_max)
            apf_out[r] = 0.0
        return

    vlv = np.empty(3)  # the virtual leader extrapolated over the step (third entries 0 in 2-D)
    vlp = np.zeros(3)
    vlv[2] = 0.0
    for c in range(d):
        vlv[c] = vl_v0[c] + vl_a[c] * tau
        vlp[c] = vl_p0[c] + vl_v0[c] * tau + (0.5 * vl_a[c]) * tau * tau
    vlv0, vlv1, vlv2 = vlv[0], vlv[1], vlv[2]
    vlp0, vlp1, vlp2 = vlp[0], vlp[1], vlp[2]
    radius = max(fp.sensing_range, fp.d_agent)
    n_obs = okind.shape[0]
    any_obs = False
    for k in range(n_obs):
        any_obs = any_obs or oactive[k]
    push = any_obs and fp.lambda_io != 0.0
    steer = any_obs and fp.steer_horizon > 0.0
    push_brake = any_obs and fp.obstacle_brake > 0.0
    detour = any_obs and fp.detour > 0.0
    taus = np.empty(_STEER_SAMPLES)
    for s_ in range(_STEER_SAMPLES):
        taus[s_] = fp.steer_horizon * (s_ + 1) / _STEER_SAMPLES
    gap = np.empty(n_obs)
    brute = m * n <= BRUTE_FORCE_PAIRS
    cstart, cand = cands
    listed = cstart.shape[0] > 0  # the step's candidates (_candidates): a filter, no search
    grid = _grid(wp, alive, radius) if not (brute or listed) else _grid(wp[:0], alive[:0], radius)
    nbrs = np.empty(2 * n + 18, dtype=np.int64)
    for r in range(m):
        i = idx[r]
        x, y = p[r, 0], p[r, 1]
        vx, vy = v[r, 0], v[r, 1]
        z = vz = u2 = 0.0
        if three:
            z, vz, u2 = p[r, 2], v[r, 2], u_out[r, 2]
        if listed:  # the step's candidates, filtered by the pair terms themselves
            lst, lo, hi = cand, cstart[r], cstart[r + 1]
        else:
            lst, lo, hi = nbrs, 0, _sensed_neighbours(i, x, y, z, wp, alive, radius, brute, grid, nbrs)
        if three:
            terms = _pair_terms3(x, y, z, vx, vy, vz, lst, lo, hi, radius, wp, wv, fp)
            pot0, pot1, pot2, damp0, damp1, damp2, sep0, sep1, sep2, rel0, rel1, rel2 = terms
        else:
            terms2 = _pair_terms(x, y, vx, vy, lst, lo, hi, radius, wp, wv, fp)
            pot0, pot1, damp0, damp1, sep0, sep1, rel0, rel1 = terms2
            pot2 = damp2 = sep2 = rel2 = 0.0
        u0, u1 = u_out[r, 0], u_out[r, 1]
        if any_obs:
            _disc_margins(x, y, odisc, oactive, gap)
        if push:  # horizontal (obstacles are vertical prisms): numpy adds 0 to the third column
            ob0, ob1 = _obstacle_forces(x, y, vx, vy, u0, u1, okind, ogeom, gap, oactive, fp)
            pot0, pot1, pot2 = pot0 + ob0, pot1 + ob1, pot2 + 0.0
        fv0, fv1, fv2 = _virtual_leader_forces(x, y, z, vlp0, vlp1, vlp2, three, fp)
        q0, q1, q2 = pot0 + fv0, pot1 + fv1, pot2 + fv2
        apf_out[r] = _norm(q0, q1, q2, three)
        st0 = st1 = 0.0
        if steer:
            st0, st1 = _steering(x, y, vx, vy, vlp0, vlp1, okind, ogeom, gap, oactive, taus, fp)
        if detour:
            st0, st1 = _detour(x, y, vx, vy, goal[r, 0], goal[r, 1], vlv0, vlv1, okind, ogeom, gap, oactive, fp,
                               st0, st1)  # fmt: skip
        fs0, fs1, fs2 = pot0 + st0, pot1 + st1, pot2 + 0.0  # the steering is horizontal
        fs0, fs1, fs2 = fs0 + damp0, fs1 + damp1, fs2 + damp2
        fs0, fs1, fs2 = fs0 + sep0, fs1 + sep1, fs2 + sep2
        # Consensus with the neighbours and the virtual leader (f_i^v), then eq. 18 prioritised.
        fr0 = u0 + fv0 - fp.c1 * rel0 - fp.c_vl * (vx - vlv0)
        fr1 = u1 + fv1 - fp.c1 * rel1 - fp.c_vl * (vy - vlv1)
        fr2 = u2 + fv2 - fp.c1 * rel2 - fp.c_vl * (vz - vlv2)
        u0, u1, u2 = _prioritised_saturation(fs0, fs1, fs2, fr0, fr1, fr2, u_max, three)
        if push_brake:  # horizontal: the climb rate is the command's
            u0, u1 = _brake_constraint(x, y, vx, vy, u0, u1, okind, ogeom, gap, oactive, fp)
        u_out[r, 0], u_out[r, 1] = u0, u1
        if three:
            u_out[r, 2] = u2


@_njit
def _blocked(kind: int, g: np.ndarray, x: float, y: float, gx: float, gy: float, grow: float) -> bool:
    """``potentials.blocked`` of one segment: it meets the obstacle grown by ``grow`` (polygons: never)."""
    if kind == POLYGON:
        return False
    dx, dy = gx - x, gy - y
    if kind == CIRCLE:
        rx, ry = g[0] - x, g[1] - y
        dd = dx * dx + dy * dy
        s = min(max((rx * dx + ry * dy) / dd, 0.0), 1.0) if dd > 0.0 else 0.0
        ex, ey = rx - s * dx, ry - s * dy
        return math.sqrt(ex * ex + ey * ey) < g[2] + grow
    lo, hi = 0.0, 1.0  # slab test of the grown rectangle
    for c in range(2):
        o = x if c == 0 else y
        d = dx if c == 0 else dy
        a, b = g[c] - g[2 + c] - grow, g[c] + g[2 + c] + grow
        if d == 0.0:
            if o < a or o > b:
                return False
        else:
            s0, s1 = (a - o) / d, (b - o) / d
            if s0 > s1:
                s0, s1 = s1, s0
            lo, hi = max(lo, s0), min(hi, s1)
            if lo > hi:
                return False
    return True


@_njit
def _detour(
    x: float,
    y: float,
    vx: float,
    vy: float,
    gx: float,
    gy: float,
    vlv0: float,
    vlv1: float,
    okind: np.ndarray,
    ogeom: np.ndarray,
    gap: np.ndarray,
    oactive: np.ndarray,
    fp: LawParameters,
    acc0: float,
    acc1: float,
) -> tuple[float, float]:
    """``potentials.detour`` of one agent added to (acc0, acc1): boundary following to the shorter side."""
    agent_r, d_react, k = fp.agent_radius, fp.d_react, fp.detour
    want = max(math.sqrt(vx * vx + vy * vy), math.sqrt(vlv0 * vlv0 + vlv1 * vlv1), 0.5 * fp.v_max)
    for o in range(okind.shape[0]):
        if not oactive[o] or not gap[o] < agent_r + d_react:
            continue
        sd = _signed_distance(okind[o], ogeom[o], x, y)
        if not sd - agent_r < d_react:
            continue
        cx, cy = _closest_point(okind[o], ogeom[o], x, y)
        ax, ay = x - cx, y - cy
        nn = max(math.sqrt(ax * ax + ay * ay), 1e-12)
        n0, n1 = ax / nn, ay / nn
        if sd < 0.0:
            n0, n1 = -n0, -n1
        if not _blocked(okind[o], ogeom[o], x, y, gx, gy, agent_r + fp.steer_margin):
            continue  # the straight way to the goal is free
        t0, t1 = -n1, n0
        side = _sign((0.5 * (x + gx) - ogeom[o, 0]) * t0 + (0.5 * (y + gy) - ogeom[o, 1]) * t1)
        if side == 0.0:
            side = 1.0
        weight = min(max(1.0 - (sd - agent_r) / d_react, 0.0), 1.0)
        w = k * weight * (side * want - (vx * t0 + vy * t1))
        acc0, acc1 = acc0 + w * t0, acc1 + w * t1
    return acc0, acc1


@_njit
def _brake_constraint(
    x: float,
    y: float,
    vx: float,
    vy: float,
    u0: float,
    u1: float,
    okind: np.ndarray,
    ogeom: np.ndarray,
    gap: np.ndarray,
    oactive: np.ndarray,
    fp: LawParameters,
) -> tuple[float, float]:
    """``potentials.brake_constraint`` of one agent: the command with the stopping-distance constraint."""
    agent_r, margin, u_max = fp.agent_radius, fp.steer_margin, fp.u_max
    a_b = fp.obstacle_brake * u_max
    reach = agent_r + margin + (vx * vx + vy * vy) / (2.0 * a_b)  # no closing speed stops farther out
    best = 0.0
    b0 = b1 = 0.0
    for k in range(okind.shape[0]):
        if not oactive[k] or not gap[k] < reach:
            continue
        sd = _signed_distance(okind[k], ogeom[k], x, y)
        if not sd < reach:
            continue
        cx, cy = _closest_point(okind[k], ogeom[k], x, y)
        ax, ay = x - cx, y - cy
        nn = max(math.sqrt(ax * ax + ay * ay), 1e-12)
        n0, n1 = ax / nn, ay / nn
        if sd < 0.0:
            n0, n1 = -n0, -n1
        closing = -(vx * n0 + vy * n1)
        room = sd - agent_r - margin
        if closing > 0.0 and closing * closing > 2.0 * a_b * room:
            need = closing * closing / (2.0 * max(room, D_FLOOR))
            if need > best:
                best, b0, b1 = need, n0, n1
    if best == 0.0:
        return u0, u1
    need = min(best, u_max)
    un = u0 * b0 + u1 * b1
    if un >= need:
        return u0, u1
    t0, t1 = u0 - un * b0, u1 - un * b1  # the command's part along the boundary, kept within the rest
    t0, t1 = _clip_norm(t0, t1, math.sqrt(max(u_max * u_max - need * need, 0.0)))
    return t0 + need * b0, t1 + need * b1


@_njit
def _finite(x: np.ndarray) -> bool:
    """Every entry of ``x`` is finite (an explicit loop: numba compiles it without temporaries)."""
    for value in x.ravel():  # noqa: SIM110
        if not math.isfinite(value):
            return False
    return True


@_njit
def _step(
    idx: np.ndarray,
    wp: np.ndarray,
    wv: np.ndarray,
    wa: np.ndarray,
    alive: np.ndarray,
    ff_prev: np.ndarray,
    p_star: np.ndarray,
    v_star: np.ndarray,
    a_star: np.ndarray,
    vl_p: np.ndarray,
    vl_v: np.ndarray,
    vl_a: np.ndarray,
    okind: np.ndarray,
    ogeom: np.ndarray,
    odisc: np.ndarray,
    oactive: np.ndarray,
    leader: np.ndarray,
    dense: np.ndarray,
    diag: np.ndarray,
    indptr: np.ndarray,
    indices: np.ndarray,
    data: np.ndarray,
    fp: LawParameters,
    h: float,
    p1: np.ndarray,
    v1: np.ndarray,
    a_eff: np.ndarray,
    u0: np.ndarray,
    apf0: np.ndarray,
    ff: np.ndarray,
) -> int:
    """``control.step_agents`` of the agents ``idx`` into (p1, v1, a_eff, u0, apf0, ff) (each (M, ...)).

    The filtered feed-forward of Zhao's law (``control.filtered_feed_forward``), the classic RK4
    stages (eqs. 16-17) on the stacked state and the speed limits of eq. 18. Returns ``OK``, or
    ``REFUSED`` (outputs undefined) for a non-finite step or state: the numpy code then redoes
    the step and raises what it raises.
    """
    m = idx.shape[0]
    d = wp.shape[1]
    p0 = np.empty((m, d))
    v0 = np.empty((m, d))
    frow = np.full(m, -1, dtype=np.int64)
    n_f = 0
    for r in range(m):
        i = idx[r]
        for c in range(d):
            p0[r, c] = wp[i, c]
            v0[r, c] = wv[i, c]
            ff[r, c] = 0.0
        if not leader[i]:
            frow[r] = n_f
            n_f += 1
    fidx = np.empty(n_f, dtype=np.int64)
    for r in range(m):
        if frow[r] >= 0:
            fidx[frow[r]] = idx[r]
    off_f = dense[fidx] if dense.shape[0] else np.zeros((0, 0))  # law.offdiag_rows (dense: contiguous)
    stress = (off_f, indptr, indices, data, fidx)
    off_wv = np.zeros((n_f, d))
    if n_f:
        off_wv = _stress_rows_dot(off_f, indptr, indices, data, fidx, wv)
        off_wa = _stress_rows_dot(off_f, indptr, indices, data, fidx, wa)
        beta = fp.ff_filter
        for r in range(m):
            f = frow[r]
            if f >= 0:
                for c in range(d):  # control.filtered_feed_forward
                    target = -fp.k_ff * off_wa[f, c] / diag[idx[r]]
                    ff[r, c] = ff_prev[r, c] + beta * (target - ff_prev[r, c])
    if not (math.isfinite(h) and _finite(p0) and _finite(v0)):
        return REFUSED
    k2 = np.empty((m, d))
    k3 = np.empty((m, d))
    k4 = np.empty((m, d))
    scratch = np.empty(m)
    cands = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    if fp.proposed != 0.0 and m * wp.shape[0] > BRUTE_FORCE_PAIRS:
        cands = _candidates(idx, p0, v0, wp, wv, alive, max(fp.sensing_range, fp.d_agent), h, fp.u_max)
    # fmt: off
    _command(idx, p0, v0, 0.0, wp, wv, alive, leader, frow, stress, cands, diag, off_wv, ff, p_star, v_star, a_star,
             vl_p, vl_v, vl_a, okind, ogeom, odisc, oactive, fp, u0, apf0)
    half = 0.5 * h
    p2 = p0 + half * v0  # x2 = x + h/2 k1 with k1 = (v0, u0)
    v2 = v0 + half * u0
    _command(idx, p2, v2, half, wp, wv, alive, leader, frow, stress, cands, diag, off_wv, ff, p_star, v_star, a_star,
             vl_p, vl_v, vl_a, okind, ogeom, odisc, oactive, fp, k2, scratch)
    p3 = p0 + half * v2
    v3 = v0 + half * k2
    _command(idx, p3, v3, half, wp, wv, alive, leader, frow, stress, cands, diag, off_wv, ff, p_star, v_star, a_star,
             vl_p, vl_v, vl_a, okind, ogeom, odisc, oactive, fp, k3, scratch)
    p4 = p0 + h * v3
    v4 = v0 + h * k3
    _command(idx, p4, v4, h, wp, wv, alive, leader, frow, stress, cands, diag, off_wv, ff, p_star, v_star, a_star,
             vl_p, vl_v, vl_a, okind, ogeom, odisc, oactive, fp, k4, scratch)
    # fmt: on
    for r in range(m):
        for c in range(d):
            sp = (v0[r, c] + 2.0 * v2[r, c] + 2.0 * v3[r, c] + v4[r, c]) / 6.0
            sv = (u0[r, c] + 2.0 * k2[r, c] + 2.0 * k3[r, c] + k4[r, c]) / 6.0
            p1[r, c] = p0[r, c] + h * sp
            v1[r, c] = v0[r, c] + h * sv
            a_eff[r, c] = sv
    if not (_finite(p1) and _finite(v1) and _finite(apf0)):
        return REFUSED
    v_min, v_max = fp.v_min, fp.v_max
    three = d == 3
    for r in range(m):  # integrate.saturate_speed (default zero_tol, fallback direction +x)
        norm = _norm(v1[r, 0], v1[r, 1], v1[r, 2] if three else 0.0, three)
        if norm <= 1e-9 and v_min > 0.0:  # stalled: no direction left
            for c in range(d):
                v1[r, c] = v_min * (1.0 if c == 0 else 0.0)
        elif norm > 1e-9 and norm < v_min:
            scale = v_min / norm
            for c in range(d):
                v1[r, c] = v1[r, c] * scale
        elif norm > v_max:
            scale = v_max / norm
            for c in range(d):
                v1[r, c] = v1[r, c] * scale
    return OK


# --------------------------------------------------------------------------- the tick loop


#: ``virtual_leader._smoothstep_down`` itself, compiled: the join blend of the virtual leader.
_smoothstep_down = _njit(virtual_leader._smoothstep_down)


@_njit
def _channels_at(knots: np.ndarray, ys: np.ndarray, ms: np.ndarray, coef: np.ndarray, t: float, out: np.ndarray):
    """``Maneuver._channels_at``: values, first and second derivatives of [A, b] at ``t`` into out (3, C)."""
    channels = ys.shape[1]
    last = knots.shape[0] - 1
    if t < knots[0]:
        for c in range(channels):
            out[0, c], out[1, c], out[2, c] = ys[0, c], 0.0, 0.0
        return
    if t >= knots[last]:
        for c in range(channels):
            out[0, c] = ys[last, c] + (t - knots[last]) * ms[last, c]
            out[1, c], out[2, c] = ms[last, c], 0.0
        return
    seg = min(max(np.searchsorted(knots, t, side="right") - 1, 0), last - 1)
    h = knots[seg + 1] - knots[seg]
    s = (t - knots[seg]) / h
    for c in range(channels):
        c0, c1, c2, c3, c4, c5 = (
            coef[seg, 0, c],
            coef[seg, 1, c],
            coef[seg, 2, c],
            coef[seg, 3, c],
            coef[seg, 4, c],
            coef[seg, 5, c],
        )
        out[0, c] = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))))
        out[1, c] = (c1 + s * (2 * c2 + s * (3 * c3 + s * (4 * c4 + s * 5 * c5)))) / h
        out[2, c] = (2 * c2 + s * (6 * c3 + s * (12 * c4 + s * 20 * c5))) / (h * h)


@_njit
def _reference(
    t: float,
    dt: float,
    force: np.ndarray,
    alive: np.ndarray,
    vl_state: np.ndarray,
    vlp: np.ndarray,
    knots: np.ndarray,
    ys: np.ndarray,
    ms: np.ndarray,
    coef: np.ndarray,
    r_bar: np.ndarray,
    offset: np.ndarray,
    nominal: np.ndarray,
    cur_ps: np.ndarray,
    cur_vs: np.ndarray,
    cur_as: np.ndarray,
    cur_vl: np.ndarray,
) -> None:
    """One tick of ``VirtualLeader.tick`` (eq. 12) and the planner's targets (eq. 22).

    ``vl_state`` = (tau, s) is advanced; ``vlp`` = (s_min, force_ref, rate, join_time, adaptive).
    The virtual leader's (p, v, a) go to ``cur_vl`` (3, d), p*, v*, a* to ``cur_ps/vs/as`` (N, d).
    """
    found = False
    max_force = 0.0
    for i in range(force.shape[0]):
        if alive[i] and math.isfinite(force[i]) and (not found or force[i] > max_force):
            max_force = force[i]
            found = True
    tau, s = vl_state[0], vl_state[1]
    if vlp[4] != 0.0:  # adaptive speed scale
        ratio = max_force / vlp[1]
        target = vlp[0] + (1.0 - vlp[0]) / (1.0 + ratio * ratio)
        step = vlp[2] * dt
        s = min(max(target, s - step), s + step)
    ch = np.empty((3, ys.shape[1]))
    _channels_at(knots, ys, ms, coef, tau, ch)
    # Maneuver.time_warped(tau, s): derivatives scaled by the clock rate (ds/dt neglected).
    for c in range(ch.shape[1]):
        d1 = ch[1, c]
        ch[1, c] = d1 * s
        ch[2, c] = ch[2, c] * (s * s) + d1 * 0.0
    d = r_bar.shape[0]
    mats = np.empty((3, d, d))
    vecs = np.empty((3, d))
    for q in range(3):  # AffineSample (A, dA, ddA) and (b, db, ddb): channels A row by row, then b
        for r in range(d):
            for c in range(d):
                mats[q, r, c] = ch[q, d * r + c]
            vecs[q, r] = ch[q, d * d + r]
    for q in range(3):  # the planned centroid A r_bar + b and its derivatives (BLAS, as numpy)
        cur_vl[q] = np.dot(mats[q], r_bar) + vecs[q]
    join = vlp[3]
    moved = False
    for r in range(d):
        moved = moved or offset[r] != 0.0
    if join > 0.0 and moved:
        w, dw, ddw = _smoothstep_down(t / join)
        for r in range(d):
            cur_vl[0, r] = cur_vl[0, r] + w * offset[r]
            cur_vl[1, r] = cur_vl[1, r] + (dw / join) * offset[r]
            cur_vl[2, r] = cur_vl[2, r] + (ddw / (join * join)) * offset[r]
    # simulator.affine_targets: nominal @ A.T + b (eq. 22) and its derivatives
    cur_ps[:] = np.dot(nominal, mats[0].T) + vecs[0]
    cur_vs[:] = np.dot(nominal, mats[1].T) + vecs[1]
    cur_as[:] = np.dot(nominal, mats[2].T) + vecs[2]
    vl_state[0] = tau + s * dt
    vl_state[1] = s


@_njit
def _screen(
    p: np.ndarray, alive: np.ndarray, okind: np.ndarray, ogeom: np.ndarray, oactive: np.ndarray, radius: float
) -> bool:
    """True when ``metrics.detect_collisions`` may report an event (or raise) at this sample.

    A superset test (a relative slack of 1e-9 on every threshold): the exact decision, the events
    and their order stay with the numpy function. The agent pairs by brute force up to
    ``BRUTE_FORCE_PAIRS``, else over the uniform grid (:func:`_grid`) of cells >= 2 r.
    """
    n = p.shape[0]
    three = p.shape[1] == 3
    limit = 2.0 * radius * (1.0 + 1e-9)
    for i in range(n):
        if alive[i] and not _finite(p[i]):
            return True
    brute = n * n <= BRUTE_FORCE_PAIRS
    grid = _grid(p, alive, limit) if not brute else _grid(p[:0], alive[:0], limit)
    nbrs = np.empty(2 * n + 18, dtype=np.int64)
    for i in range(n):
        if not alive[i]:
            continue
        x, y = p[i, 0], p[i, 1]
        z = p[i, 2] if three else 0.0
        if _sensed_neighbours(i, x, y, z, p, alive, limit, brute, grid, nbrs) > 0:
            return True
        for k in range(okind.shape[0]):
            if oactive[k] and _signed_distance(okind[k], ogeom[k], x, y) < radius * (1.0 + 1e-9) + 1e-9:
                return True
    return False


@_njit
def _fly(
    k: int,
    phase: int,
    k_stop: int,
    steps: int,
    rec_t: np.ndarray,
    dt: float,
    p: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    force: np.ndarray,
    ff: np.ndarray,
    alive: np.ndarray,
    vl_state: np.ndarray,
    cur_ps: np.ndarray,
    cur_vs: np.ndarray,
    cur_as: np.ndarray,
    cur_vl: np.ndarray,
    leader: np.ndarray,
    dense: np.ndarray,
    diag: np.ndarray,
    indptr: np.ndarray,
    indices: np.ndarray,
    data: np.ndarray,
    fp: LawParameters,
    knots: np.ndarray,
    ys: np.ndarray,
    ms: np.ndarray,
    coef: np.ndarray,
    r_bar: np.ndarray,
    offset: np.ndarray,
    vlp: np.ndarray,
    nominal: np.ndarray,
    okind: np.ndarray,
    ogeom: np.ndarray,
    odisc: np.ndarray,
    owin: np.ndarray,
    rec_p: np.ndarray,
    rec_v: np.ndarray,
    rec_u: np.ndarray,
    rec_ps: np.ndarray,
    rec_vs: np.ndarray,
    rec_crashed: np.ndarray,
    rec_vl_p: np.ndarray,
    rec_vl_v: np.ndarray,
    rec_scale: np.ndarray,
) -> tuple[int, int, int]:
    """The ticks of ``simulator.simulate`` from tick ``k``, phase ``phase``, until ``k_stop`` or an event.

    Phases of a tick (the numpy loop's order): 0 virtual leader, targets and recording of the
    sample; 1 collision screen; 2 recording of losses and virtual leader, then the agents' step.
    Returns (k, phase, status): ``SCREENED`` at phase 1 (Python detects the collisions and
    re-plans, then resumes at phase 2), ``REFUSED`` at phase 2 (Python does the step with the
    numpy code, then resumes at tick k + 1, phase 0), ``PAUSED`` at phase 0 of ``k_stop``, or
    ``DONE`` at the last tick. The state arrays (p, v, a, force, ff, alive, vl_state, cur_*) are
    updated in place.
    """
    n, d = p.shape
    n_obs = okind.shape[0]
    oactive = np.zeros(n_obs, dtype=np.bool_)
    p1 = np.empty((n, d))
    v1 = np.empty((n, d))
    a1 = np.empty((n, d))
    u1 = np.empty((n, d))
    apf1 = np.empty(n)
    ff1 = np.empty((n, d))
    ff_prev = np.empty((n, d))
    while True:
        t = rec_t[k]
        for o in range(n_obs):
            oactive[o] = owin[o, 0] <= t and t < owin[o, 1]
        if phase == 0:
            _reference(t, dt, force, alive, vl_state, vlp, knots, ys, ms, coef, r_bar, offset, nominal,
                       cur_ps, cur_vs, cur_as, cur_vl)  # fmt: skip
            rec_p[k] = p
            rec_v[k] = v
            rec_ps[k] = cur_ps
            rec_vs[k] = cur_vs
            phase = 1
        if phase == 1:
            if _screen(p, alive, okind, ogeom, oactive, fp.agent_radius):
                return k, 1, SCREENED
            phase = 2
        for i in range(n):
            rec_crashed[k, i] = not alive[i]
        rec_vl_p[k] = cur_vl[0]
        rec_vl_v[k] = cur_vl[1]
        rec_scale[k] = vl_state[1]
        if k == steps:
            return k, 2, DONE
        idx = np.flatnonzero(alive)
        m = idx.shape[0]
        if m:
            for r in range(m):
                ff_prev[r] = ff[idx[r]]
            status = _step(idx, p, v, a, alive, ff_prev[:m], cur_ps, cur_vs, cur_as, cur_vl[0], cur_vl[1],
                           cur_vl[2], okind, ogeom, odisc, oactive, leader, dense, diag, indptr, indices, data, fp, dt,
                           p1[:m], v1[:m], a1[:m], u1[:m], apf1[:m], ff1[:m])  # fmt: skip
            if status != OK:
                return k, 2, REFUSED
            for r in range(m):
                i = idx[r]
                p[i] = p1[r]
                v[i] = v1[r]
                a[i] = a1[r]
                force[i] = apf1[r]
                ff[i] = ff1[r]
                rec_u[k, i] = a1[r]
        k += 1
        phase = 0
        if k >= k_stop:
            return k, 0, PAUSED


# --------------------------------------------------------------------------- Python entry points


def load(args: tuple) -> None:
    """Make :func:`_fly` ready for arguments of the types of ``args`` without running it.

    Loads the machine code from numba's cache (or compiles it), which the first call would
    otherwise do: a caller timing the loop can leave that one-time cost out of its clock.
    """
    if AVAILABLE:
        _fly.compile(tuple(numba.typeof(x) for x in args))


def step_agents(law, idx, world, ref, dt: float, ff_prev: np.ndarray | None = None):
    """:func:`formation_core.control.step_agents` through the compiled :func:`_step` when :func:`supported`.

    Same arguments and result (a :class:`~formation_core.control.StepResult`); anything the
    kernel does not support or refuses goes to the numpy function, which raises as it does.
    """
    from formation_core import control

    idx = np.asarray(idx, dtype=np.intp)
    obstacles = tuple(ref.obstacles)
    wp = np.ascontiguousarray(world.p, dtype=float)
    encoded = encode_obstacles(obstacles) if supported(law, idx.size, wp.shape[0], wp.shape[1], obstacles) else None
    if encoded is None:
        return control.step_agents(law, idx, world, ref, dt, ff_prev)
    m, d = idx.size, wp.shape[1]
    prev = np.zeros((m, d)) if ff_prev is None else np.ascontiguousarray(ff_prev, dtype=float)
    kind, geom, disc, _ = encoded
    stress = law_arrays(law)
    out = [np.empty((m, d)) for _ in range(4)]
    apf = np.empty(m)
    ff = np.empty((m, d))
    f64 = np.ascontiguousarray
    status = _step(
        idx.astype(np.int64),
        wp,
        f64(world.v, dtype=float),
        f64(world.a, dtype=float),
        f64(world.alive, dtype=np.bool_),
        prev,
        f64(ref.p_star, dtype=float),
        f64(ref.v_star, dtype=float),
        f64(ref.a_star, dtype=float),
        f64(ref.vl_p, dtype=float),
        f64(ref.vl_v, dtype=float),
        f64(ref.vl_a, dtype=float),
        kind,
        geom,
        disc,
        np.ones(len(obstacles), dtype=np.bool_),
        *stress,
        law_parameters(law),
        float(dt),
        *out,
        apf,
        ff,
    )
    if status != OK:
        return control.step_agents(law, idx, world, ref, dt, ff_prev)
    p1, v1, a_eff, u0 = out
    return control.StepResult(p=p1, v=v1, a_eff=a_eff, u=u0, apf_force=apf, ff=ff)
