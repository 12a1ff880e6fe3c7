"""Scenario generators for large swarms: formations whose stress matrix is built directly.

:func:`formation_core.affine.stress_matrix` finds a PSD equilibrium stress by an SDP when the
stress space has dimension > 1, which is hopeless for thousands of agents. The generators here
instead build the formation *together with* a stress of the right kind, by construction:

* pick small groups of nominal points with an **affine dependency** ``sum_k w_k r_k = 0``,
  ``sum_k w_k = 0`` (three collinear points ``(1, -2, 1)``, the corners of a parallelogram
  ``(1, -1, 1, -1)``, or any four points in general position in 2-D, whose barycentric
  coordinates give the weights);
* each group contributes the rank-one PSD stress ``w w^T`` of the complete graph on the group
  (for four points it is the stress of a K4, the "4-point affine dependency");
* ``Omega = sum_g w_g w_g^T = W^T W`` is PSD, satisfies ``Omega [r, 1] = 0`` because every
  ``w_g^T [r, 1] = 0``, and its null space is ``{x : w_g^T x = 0 for every group}``: when the
  groups pin every point affinely to the others that null space is exactly ``span[r, 1]``, i.e.
  rank N - d - 1 (Lemma 2). With d + 1 = 3 affinely independent leaders Lemma 3 follows.

Grids (:func:`grid_formation`): the groups are every unit square (parallelogram rule), every
three consecutive points of a row and of a column (collinear rule). The squares force
``x_ij = f(i) + g(j)``, the row/column triples make f and g affine, hence ``x`` is affine;
a partial last row is pinned by the column triples. Every weight is an integer, so the stress
(scaled by a power of two) and ``Omega r`` are exact in floating point when the spacing is.

Rings (:func:`ring_formation`): the groups are every four cyclically consecutive points (and,
for conditioning, pairs of adjacent points across the ring); the dependency of four consecutive
points determines the fourth from the three before it, so the open chain already pins everything.

The graph of a generated formation is the support of its stress (every pair inside a group),
so Omega vanishes off the graph by construction (eq. 10).

Scenario mappings (:func:`large_scenario`) are what :func:`formation_core.scenario.load_scenario`
reads, plus one extra top-level key ``"stress"``: the precomputed (N, N) stress as a
``scipy.sparse`` CSR matrix (0-based). ``load_scenario`` rejects unknown keys, so use
:func:`load_generated` (or :func:`split_stress`) and pass the stress on::

    scenario, stress = load_generated(large_scenario(1000))
    record = simulate(scenario, "proposed", stress=stress)   # no SDP

:func:`to_yaml` writes the mapping without the stress (a scenario file; whoever loads it
computes the stress with :func:`~formation_core.affine.stress_matrix` again, by SDP - fine
for a few dozen agents, e.g. the distributed ``formation launch``).

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from formation_core.gains import ControllerGains

__all__ = [
    "grid_formation",
    "grid_layout",
    "large_scenario",
    "load_generated",
    "obstacle_field",
    "ring_formation",
    "split_stress",
    "stress_from_groups",
    "to_yaml",
]

#: Entries of the scaled stress below this magnitude are dropped (as :func:`affine.stress_matrix` does).
ZERO_TOL = 1e-12
#: Weight of the consecutive-quadruple groups of :func:`ring_formation` (relative to the others).
CHAIN_WEIGHT = 0.1


# --------------------------------------------------------------------------- stress assembly


def stress_from_groups(n: int, groups: np.ndarray, weights: np.ndarray) -> sp.csr_matrix:
    """``Omega = sum_g w_g w_g^T`` as a CSR matrix, scaled to largest diagonal entry 1.

    Args:
        n: number of agents.
        groups: (G, k) agent indices of each group (0-based).
        weights: (G, k) affine-dependency weights of each group (rows sum to zero and
            annihilate the group's nominal points).

    Returns:
        (n, n) symmetric CSR matrix with sorted indices; entries below :data:`ZERO_TOL` after
        scaling are removed.
    """
    groups = np.asarray(groups, dtype=np.intp)
    weights = np.asarray(weights, dtype=float)
    k = groups.shape[1]
    rows = np.broadcast_to(groups[:, :, None], (groups.shape[0], k, k)).ravel()
    cols = np.broadcast_to(groups[:, None, :], (groups.shape[0], k, k)).ravel()
    vals = (weights[:, :, None] * weights[:, None, :]).ravel()
    omega = sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()
    omega.sum_duplicates()
    omega = 0.5 * (omega + omega.T)  # the duplicate sums may round differently above and below
    scale = float(omega.diagonal().max())
    omega = omega * (1.0 / scale) if scale != 0.0 else omega
    omega.data[np.abs(omega.data) < ZERO_TOL] = 0.0
    omega.eliminate_zeros()
    omega.sort_indices()
    return omega.tocsr()


def _edges_of(omega: sp.csr_matrix) -> list[tuple[int, int]]:
    """0-based undirected edges (i < j), sorted: the off-diagonal support of Omega."""
    upper = sp.triu(omega, k=1).tocoo()
    order = np.lexsort((upper.col, upper.row))
    return [(int(i), int(j)) for i, j in zip(upper.row[order], upper.col[order], strict=True)]


def _formation(nominal: np.ndarray, omega: sp.csr_matrix, leaders: Sequence[int]) -> dict[str, Any]:
    return {
        "nominal": nominal.tolist(),
        "edges": [[i + 1, j + 1] for i, j in _edges_of(omega)],
        "leaders": [int(i) + 1 for i in leaders],
        "stress": omega,
    }


def _check_count(n: Any, least: int, what: str) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < least:
        raise ValueError(f"{what}: n must be an integer >= {least}, got {n!r}")
    return int(n)


def _check_positive(value: Any, what: str) -> float:
    out = float(value)
    if not (math.isfinite(out) and out > 0.0):
        raise ValueError(f"{what}: must be finite and > 0, got {value!r}")
    return out


# --------------------------------------------------------------------------- formations


def grid_layout(n: int) -> tuple[int, int]:
    """(columns, rows) of the grid of :func:`grid_formation`: rows are filled left to right.

    ``columns = ceil(sqrt(n))``; when that leaves a partial last row with only two rows, three
    rows of ``ceil(n / 3)`` columns are used instead (a partial row needs two full rows below
    it to be pinned by the column triples).
    """
    cols = math.isqrt(n - 1) + 1
    rows = -(-n // cols)
    if rows < 3 and n % cols:
        cols = -(-n // 3)
        rows = -(-n // cols)
    return cols, rows


def grid_formation(n: int, spacing: float = 10.0) -> dict[str, Any]:
    """A planar grid of ``n`` agents, ``spacing`` metres apart, with a directly built stress.

    Agent k sits at column ``k % cols``, row ``k // cols`` (see :func:`grid_layout`), the grid
    centred on the origin. Leaders are three corners (bottom-left, bottom-right, top-left).

    Returns:
        ``{"nominal": [[x, y], ...], "edges": [[i, j], ...], "leaders": [...], "stress": csr}``:
        nominal, edges and leaders in scenario-file form (1-based ids, the ``formation:``
        section once ``"stress"`` is removed), the stress 0-based. Each agent has at most 16
        neighbours (grid sides, diagonals of the unit squares, second neighbours along rows
        and columns), so ``nnz(Omega) <= 17 n``.

    Raises:
        ValueError: n < 4 or a non-positive spacing.
    """
    n = _check_count(n, 4, "grid_formation")
    spacing = _check_positive(spacing, "grid_formation: spacing")
    cols, rows = grid_layout(n)
    k = np.arange(n)
    col, row = k % cols, k // cols
    nominal = np.column_stack(((col - (cols - 1) / 2.0) * spacing, (row - (rows - 1) / 2.0) * spacing))

    def at(r: np.ndarray, c: np.ndarray) -> np.ndarray:
        return r * cols + c

    groups: list[np.ndarray] = []
    weights: list[np.ndarray] = []
    # Unit squares (parallelogram rule): corners in cyclic order, weights (1, -1, 1, -1).
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    r, c = r.ravel(), c.ravel()
    ok = at(r + 1, c + 1) < n
    r, c = r[ok], c[ok]
    if r.size:
        groups.append(np.column_stack((at(r, c), at(r, c + 1), at(r + 1, c + 1), at(r + 1, c))))
        weights.append(np.tile([1.0, -1.0, 1.0, -1.0], (r.size, 1)))
    # Three consecutive points of a row / a column (collinear rule): weights (1, -2, 1).
    triples = []
    r, c = np.meshgrid(np.arange(rows), np.arange(cols - 2), indexing="ij")
    r, c = r.ravel(), c.ravel()
    ok = at(r, c + 2) < n
    triples.append(np.column_stack((at(r[ok], c[ok]), at(r[ok], c[ok] + 1), at(r[ok], c[ok] + 2))))
    r, c = np.meshgrid(np.arange(rows - 2), np.arange(cols), indexing="ij")
    r, c = r.ravel(), c.ravel()
    ok = at(r + 2, c) < n
    triples.append(np.column_stack((at(r[ok], c[ok]), at(r[ok] + 1, c[ok]), at(r[ok] + 2, c[ok]))))
    tri = np.vstack(triples)
    # Pad the triples to four columns with a zero weight on a repeated index (adds nothing).
    quads = np.vstack([*groups, np.column_stack((tri, tri[:, :1]))]) if groups else np.column_stack((tri, tri[:, :1]))
    w = np.vstack([*weights, np.tile([1.0, -2.0, 1.0, 0.0], (tri.shape[0], 1))])
    omega = stress_from_groups(n, quads, w)
    leaders = [0, cols - 1, (rows - 1) * cols]
    return _formation(nominal, omega, leaders)


def _dependency(points: np.ndarray) -> np.ndarray:
    """(G, 4) affine-dependency weights of G groups of four planar points, (G, 4, 2).

    The fourth point in barycentric coordinates of the first three: r_3 = sum a_k r_k with
    sum a_k = 1, so w = (a_0, a_1, a_2, -1).
    """
    base = np.concatenate((points[:, :3, :], np.ones((points.shape[0], 3, 1))), axis=2)  # (G, 3, 3)
    rhs = np.concatenate((points[:, 3, :], np.ones((points.shape[0], 1))), axis=1)  # (G, 3)
    alpha = np.linalg.solve(np.transpose(base, (0, 2, 1)), rhs[:, :, None])[:, :, 0]
    return np.column_stack((alpha, -np.ones(points.shape[0])))


def ring_formation(n: int, radius: float = 100.0) -> dict[str, Any]:
    """``n`` agents evenly spaced on a circle of ``radius`` metres, with a directly built stress.

    Groups, each with its barycentric affine dependency (unit-norm weights): every four
    cyclically consecutive agents (they pin every agent to the three before it, hence rank
    N - 3; weighted :data:`CHAIN_WEIGHT` because nearly collinear quadruples are badly
    conditioned) and, for n >= 8, the "two adjacent pairs" ``(k, k+1, k+m, k+m+1)`` for
    m = n // 4, n // 3, n // 2, which keep the nontrivial spectrum wide (smallest / mean
    nontrivial eigenvalue about 0.03 at n = 50, 1e-3 at 200, 2e-4 at 500). Leaders: the agents
    nearest to 0, 120 and 240 degrees. Use :func:`grid_formation` for thousands of agents.

    Returns:
        As :func:`grid_formation`.

    Raises:
        ValueError: n < 4 or a non-positive radius.
    """
    n = _check_count(n, 4, "ring_formation")
    radius = _check_positive(radius, "ring_formation: radius")
    ang = 2.0 * np.pi * np.arange(n) / n
    nominal = radius * np.column_stack((np.cos(ang), np.sin(ang)))
    base = np.arange(n)
    chain = (base[:, None] + np.arange(4)[None, :]) % n
    chain = np.unique(np.sort(chain, axis=1), axis=0)  # n = 4 repeats one group
    w_chain = _dependency(nominal[chain])
    w_chain *= CHAIN_WEIGHT / np.linalg.norm(w_chain, axis=1, keepdims=True)
    groups, weights = [chain], [w_chain]
    if n >= 8:
        pairs = np.vstack([(base[:, None] + np.array([0, 1, m, m + 1])[None, :]) % n for m in {n // 4, n // 3, n // 2}])
        pairs = np.unique(np.sort(pairs, axis=1), axis=0)
        pairs = pairs[np.all(np.diff(pairs, axis=1) > 0, axis=1)]  # four distinct agents
        w_pairs = _dependency(nominal[pairs])
        groups.append(pairs)
        weights.append(w_pairs / np.linalg.norm(w_pairs, axis=1, keepdims=True))
    omega = stress_from_groups(n, np.vstack(groups), np.vstack(weights))
    leaders = sorted({round(n * f) % n for f in (0.0, 1.0 / 3.0, 2.0 / 3.0)})
    return _formation(nominal, omega, leaders)


# --------------------------------------------------------------------------- obstacles


def obstacle_field(
    n_obstacles: int,
    region: Sequence[float],
    seed: int = 0,
    size: tuple[float, float] = (5.0, 20.0),
    keep_clear: Sequence[tuple[Sequence[float], float]] = (),
    gap: float = 0.0,
) -> list[dict[str, Any]]:
    """Random circles and axis-aligned rectangles inside ``region``, in scenario-file form.

    Args:
        n_obstacles: how many (alternating circle, rectangle, ...).
        region: (x_min, y_min, x_max, y_max) that every obstacle lies within [m].
        seed: ``numpy.random.default_rng`` seed.
        size: (smallest, largest) circle radius / rectangle half-side [m].
        keep_clear: discs ``((x, y), radius)`` no obstacle may touch (e.g. the start area).
        gap: least distance between the bounding discs of two obstacles [m].

    Returns:
        ``[{"id": "obs0", "circle": {"center": [x, y], "radius": r}}, {"id": "obs1", "rect":
        [x, y, w, h]}, ...]`` (``rect`` = lower-left corner, width, height).

    Raises:
        ValueError: a malformed region or size, or no room for the obstacles after
            10 000 tries each.
    """
    n_obstacles = _check_count(n_obstacles, 0, "obstacle_field")
    x0, y0, x1, y1 = (float(v) for v in region)
    lo, hi = (float(v) for v in size)
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"obstacle_field: region must be (x_min, y_min, x_max, y_max), got {tuple(region)}")
    if not 0.0 < lo <= hi or 2.0 * hi > min(x1 - x0, y1 - y0):
        raise ValueError(f"obstacle_field: size must be 0 < smallest <= largest <= half the region, got {size}")
    rng = np.random.default_rng(seed)
    placed: list[tuple[float, float, float]] = []  # bounding discs
    clear = [(float(c[0]), float(c[1]), float(r)) for c, r in keep_clear]
    out: list[dict[str, Any]] = []
    for k in range(n_obstacles):
        for _ in range(10_000):
            half = float(rng.uniform(lo, hi))
            if k % 2 == 0:
                bound = half
            else:
                aspect = float(rng.uniform(0.5, 1.0))
                hw, hh = (half, half * aspect) if rng.random() < 0.5 else (half * aspect, half)
                bound = math.hypot(hw, hh)
            cx = float(rng.uniform(x0 + bound, x1 - bound)) if x1 - x0 > 2 * bound else 0.5 * (x0 + x1)
            cy = float(rng.uniform(y0 + bound, y1 - bound)) if y1 - y0 > 2 * bound else 0.5 * (y0 + y1)
            if any(math.hypot(cx - px, cy - py) < bound + pr + gap for px, py, pr in placed):
                continue
            if any(math.hypot(cx - px, cy - py) < bound + pr for px, py, pr in clear):
                continue
            placed.append((cx, cy, bound))
            if k % 2 == 0:
                out.append({"id": f"obs{k}", "circle": {"center": [cx, cy], "radius": half}})
            else:
                out.append({"id": f"obs{k}", "rect": [cx - hw, cy - hh, 2.0 * hw, 2.0 * hh]})
            break
        else:
            raise ValueError(f"obstacle_field: no room for obstacle {k} in {tuple(region)} after 10000 tries")
    return out


# --------------------------------------------------------------------------- scenarios


def large_scenario(
    n: int,
    *,
    shape: str = "grid",
    spacing: float = 10.0,
    radius: float | None = None,
    speed: float = 30.0,
    duration: float = 20.0,
    dt: float = 0.1,
    n_obstacles: int | None = None,
    placement: str = "flank",
    jitter: float = 0.0,
    seed: int = 0,
    name: str | None = None,
    method_default: str = "proposed",
) -> dict[str, Any]:
    """A large-swarm scenario: a generated formation translating along +x past random obstacles.

    The formation starts on its nominal configuration (plus a uniform ``jitter`` in
    [-jitter, jitter] m per coordinate) flying ``speed`` m/s along +x, and the maneuver is the
    pure translation ``A = I``, ``b(t) = b0 + (speed t, 0)`` (nominal coordinates are metres).
    The virtual leader starts on the planned centroid (``vl_join_time = 0``) and its dead zone
    ``d_vl`` is widened to the formation's extent so that its attraction only gathers stragglers.

    Obstacles (:func:`obstacle_field`, alternating circles and rectangles) are placed

    * ``placement="flank"`` (default): beside the corridor the formation sweeps, their nearest
      point 0.5-0.9 ``d_react`` (the default gains') beyond the path of the outermost agents,
      so the obstacle terms act on the outer agents, but no agent has to pass one
      (collision-free flights, for benchmarks and tests; a collision in a large swarm would
      make the simulator re-plan the survivors by SDP);
    * ``placement="path"``: inside the swept corridor after its first quarter (the formation
      must squeeze past them; collisions are possible for a dense formation).

    Args:
        n: number of agents (>= 4).
        shape: "grid" (:func:`grid_formation`, any n) or "ring" (:func:`ring_formation`).
        spacing: grid spacing [m]; radius: ring radius [m] (default: spacing * n / (2 pi)).
        speed: cruise speed [m/s]; duration, dt: simulated time and step [s].
        n_obstacles: default ``max(2, round(sqrt(n) / 2))``; 0 for none.
        placement: "flank" or "path" (see above).
        jitter: initial position offsets [m]; seed: seeds the jitter and the obstacles.
        name: scenario name (default ``f"{shape}{n}"``).

    Returns:
        A mapping for :func:`load_generated` (:func:`formation_core.scenario.load_scenario`
        after :func:`split_stress`), with the extra key ``"stress"`` (CSR, 0-based).
    """
    n = _check_count(n, 4, "large_scenario")
    if shape == "grid":
        form = grid_formation(n, spacing)
    elif shape == "ring":
        form = ring_formation(n, radius if radius is not None else max(spacing * n / (2.0 * math.pi), spacing))
    else:
        raise ValueError(f"large_scenario: shape must be 'grid' or 'ring', got {shape!r}")
    if placement not in ("flank", "path"):
        raise ValueError(f"large_scenario: placement must be 'flank' or 'path', got {placement!r}")
    speed = _check_positive(speed, "large_scenario: speed")
    duration = _check_positive(duration, "large_scenario: duration")
    nominal = np.asarray(form["nominal"], dtype=float)
    rng = np.random.default_rng(seed)
    b0 = np.array([-0.5 * speed * duration, 0.0])
    p0 = nominal + b0 + (rng.uniform(-jitter, jitter, size=nominal.shape) if jitter > 0.0 else 0.0)
    v0 = np.tile([speed, 0.0], (n, 1))
    d_react = ControllerGains().d_react
    count = max(2, round(math.sqrt(n) / 2.0)) if n_obstacles is None else int(n_obstacles)
    x_front, half_y = float(nominal[:, 0].max()) + b0[0], float(np.abs(nominal[:, 1]).max()) + abs(jitter)
    x_lo = x_front + max(0.25 * speed * duration, 2.0 * d_react)
    x_hi = max(b0[0] + speed * duration + float(nominal[:, 0].max()), x_lo + 8.0 * spacing)
    obstacles: list[dict[str, Any]] = []
    if count and placement == "path":
        region = (x_lo, -half_y, x_hi, half_y)
        size = (0.5 * spacing, min(1.5 * spacing, 0.25 * (region[3] - region[1])))
        obstacles = obstacle_field(count, region, seed=seed, size=size, gap=2.0 * spacing)
    elif count:
        # Evenly spaced slots along the corridor, alternating sides; the nearest point of each
        # obstacle is 0.5-0.9 d_react beyond the outermost path (plus the agent radius).
        slots = np.linspace(x_lo, x_hi, count + 1)
        for k in range(count):
            side = 1.0 if k % 2 == 0 else -1.0
            half = float(rng.uniform(5.0, 10.0))
            cx = float(rng.uniform(slots[k] + half, max(slots[k + 1] - half, slots[k] + half)))
            near = half_y + 1.0 + float(rng.uniform(0.5, 0.9)) * d_react
            if k % 4 < 2:
                cy = side * (near + half)
                obstacles.append({"id": f"obs{k}", "circle": {"center": [cx, cy], "radius": half}})
            else:
                y0 = near if side > 0 else -near - 2.0 * half
                obstacles.append({"id": f"obs{k}", "rect": [cx - half, y0, 2.0 * half, 2.0 * half]})
    eye = [[1.0, 0.0], [0.0, 1.0]]
    return {
        "name": name or f"{shape}{n}",
        "description": (
            f"generated by formation_core.generators.large_scenario: {n}-agent {shape} translating at "
            f"{speed:g} m/s past {len(obstacles)} random obstacles ({placement}, seed {seed})"
        ),
        "dt": float(dt),
        "duration": float(duration),
        "formation": {k: form[k] for k in ("nominal", "edges", "leaders")},
        "initial": {"positions": p0.tolist(), "velocities": v0.tolist()},
        "maneuver": [
            {"t": 0.0, "A": eye, "b": b0.tolist()},
            {"t": 0.5 * duration, "A": eye, "b": (b0 + np.array([0.5 * speed * duration, 0.0])).tolist()},
            {"t": float(duration), "A": eye, "b": (b0 + np.array([speed * duration, 0.0])).tolist()},
        ],
        "obstacles": obstacles,
        "limits": {"v_min": 15.0, "v_max": 80.0, "u_max": 20.0},
        "agent_radius": 1.0,
        "tracking_tolerance": 10.0,
        # The virtual leader starts on the planned centroid (the leaders are corners, whose
        # centroid is not the formation's), and its dead zone covers the formation.
        "controller": {"d_vl": float(math.hypot(*np.ptp(nominal, axis=0)) / 2.0 + 30.0), "vl_join_time": 0.0},
        "virtual_leader": {"enabled": True},
        "method_default": method_default,
        "stress": form["stress"],
    }


def split_stress(mapping: Mapping[str, Any]) -> tuple[dict[str, Any], Any]:
    """(the mapping without ``"stress"``, the stress or None): the first part is for ``load_scenario``."""
    rest = {k: v for k, v in mapping.items() if k != "stress"}
    return copy.deepcopy(rest), mapping.get("stress")


def load_generated(mapping: Mapping[str, Any]):
    """``(Scenario, stress)`` of a generated mapping; pass the stress to ``simulate(..., stress=)``."""
    from formation_core.scenario import load_scenario

    rest, stress = split_stress(mapping)
    return load_scenario(rest), stress


def to_yaml(mapping: Mapping[str, Any], path: str | Path) -> Path:
    """Write the mapping (without its stress) as a scenario file; returns the path."""
    import yaml

    rest, _ = split_stress(mapping)
    path = Path(path)
    path.write_text(yaml.safe_dump(rest, sort_keys=False, default_flow_style=None), encoding="utf-8")
    return path
