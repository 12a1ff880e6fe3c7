"""Stress matrix and affine localizability of the nominal formation (section 2.3).

The paper (after Zhao, "Affine Formation Maneuver Control of Multiagent
Systems", IEEE TAC 2018) needs a nominal formation (G, r) such that

* Lemma 1: the nominal points affinely span R^d, i.e. rank [r, 1_N] = d + 1;
* Lemma 2: there is an equilibrium stress (eqs. 9-10) whose stress matrix
  Omega is positive semi-definite with rank N - d - 1 (then
  null(Omega) = span[r, 1_N] exactly, and (G, r) is universally rigid when
  the edge directions do not lie on a conic at infinity, which holds
  generically);
* Lemma 3: Omega_ff (followers block of eq. 11) is nonsingular, which under
  Lemma 2 is equivalent to the leaders affinely spanning R^d (at least
  d + 1 leaders, not collinear in 2D / not coplanar in 3D).

Then every follower target is fixed by the leaders: the affine image
p = (I_N kron A) r + 1_N kron b (eq. 22) satisfies Omega p = 0, hence
p_f = -Omega_ff^{-1} Omega_fl p_l (:func:`follower_targets`).

Indices are 0-based everywhere (the paper numbers agents from 1).
Malformed input raises :class:`~formation_core.errors.InfeasibleFormation`
with ``condition == "input"``; failed lemmas use ``"lemma1"``, ``"lemma2"``
and ``"lemma3"``.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from formation_core.errors import InfeasibleFormation
from formation_core.lazy_scipy import is_sparse

if TYPE_CHECKING:
    import scipy.sparse

__all__ = [
    "FormationReport",
    "check_formation",
    "eigenvalue_tolerance",
    "follower_targets",
    "followers_of",
    "select_leaders",
    "stress_matrix",
    "zhao_example",
]

#: Relative tolerance on singular values of the centred nominal points (Lemma 1).
RANK_TOL = 1e-9
#: Relative tolerance on singular values of the equilibrium map (null-space dimension).
NULLSPACE_TOL = 1e-9
#: Smallest acceptable nontrivial eigenvalue of a stress built by :func:`stress_matrix`, relative
#: to the mean nontrivial eigenvalue (Lemma 2): below it the SDP's solution (accurate to its
#: solver's tolerance, not to rounding) counts as rank deficient. A *given* stress is judged by
#: :func:`eigenvalue_tolerance` instead.
PSD_TOL = 1e-7
#: Largest acceptable condition number of Omega_ff (Lemma 3).
COND_LIMIT = 1e12
#: Number of leader subsets up to which :func:`select_leaders` searches exhaustively.
EXHAUSTIVE_LIMIT = 5000
#: Above this many agents the coincident-point test of the nominal configuration uses a KD-tree
#: (the dense pairwise distances, N^2 of them, are only computed when it finds a suspect pair).
KD_NOMINAL_MIN_AGENTS = 256
#: Relative tolerance of the iterative eigenvalue estimates of the sparse check (ARPACK).
SPARSE_EIG_TOL = 1e-8
#: Up to this many agents a sparse stress is checked through the dense path (exact eigenvalues).
DENSE_CHECK_MAX_AGENTS = 300

_SHAPE_WORD = {2: "collinear", 3: "coplanar"}


@dataclass(frozen=True, eq=False)
class FormationReport:
    """Outcome of :func:`check_formation` (all three lemmas hold when it is returned).

    Attributes:
        lemma1_rank: rank of [r, 1_N] (Lemma 1 needs d + 1).
        lemma2_min_nontrivial_eigenvalue: smallest eigenvalue of Omega on the
            complement of span[r, 1_N] (positive under Lemma 2), in the scale
            of ``stress``; inf when N = d + 1 (no nontrivial eigenvalues).
        lemma2_rank: numerical rank of Omega (Lemma 2 needs N - d - 1).
        lemma3_condition_number: 2-norm condition number of Omega_ff (1.0
            when every agent is a leader).
        followers: follower indices, ascending.
        leaders: leader indices, in the order given.
        stress: the (N, N) stress matrix that was checked (CSR when a
            ``scipy.sparse`` stress was given to :func:`check_formation`).
    """

    lemma1_rank: int
    lemma2_min_nontrivial_eigenvalue: float
    lemma2_rank: int
    lemma3_condition_number: float
    followers: tuple[int, ...]
    leaders: tuple[int, ...]
    stress: np.ndarray


# --------------------------------------------------------------------------- validation


def _input_error(message: str) -> InfeasibleFormation:
    return InfeasibleFormation("input", message)


def _as_nominal(nominal: Any) -> np.ndarray:
    """Validate the nominal configuration r: finite (N, d), d in {2, 3}, no coincident points."""
    try:
        r = np.array(nominal, dtype=float)
    except (TypeError, ValueError) as exc:
        raise _input_error(f"nominal: must be a numeric (N, d) array, got {type(nominal).__name__} ({exc})") from None
    if r.ndim != 2 or r.shape[1] not in (2, 3):
        raise _input_error(f"nominal: must have shape (N, d) with d = 2 or 3, got shape {r.shape}")
    if r.shape[0] == 0:
        raise _input_error("nominal: needs at least one agent, got 0 rows")
    bad = np.flatnonzero(~np.isfinite(r).all(axis=1))
    if bad.size:
        raise _input_error(f"nominal[{bad[0]}]: must be finite, got {r[bad[0]].tolist()}")
    extent = float(np.ptp(r, axis=0).max()) if r.shape[0] > 1 else 0.0
    if r.shape[0] > KD_NOMINAL_MIN_AGENTS and extent > 0.0:
        from scipy.spatial import cKDTree

        nearest, _ = cKDTree(r).query(r, k=2)
        if float(nearest[:, 1].min()) > 2e-9 * extent:  # clearly no coincident pair
            return r
    if r.shape[0] > 1:
        dist = np.linalg.norm(r[:, None, :] - r[None, :, :], axis=2)
        dist[np.tril_indices(r.shape[0])] = np.inf
        i, j = np.unravel_index(int(np.argmin(dist)), dist.shape)
        if dist[i, j] <= 1e-9 * extent or extent == 0.0:
            raise _input_error(f"nominal[{i}] and nominal[{j}] coincide ({r[i].tolist()}): agents would collide")
    return r


def _as_index(value: Any, field: str, n: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise _input_error(f"{field}: must be an integer agent index, got {value!r}")
    index = int(value)
    if not 0 <= index < n:
        raise _input_error(f"{field}: index {index} out of range for N = {n} agents (0-based)")
    return index


def _as_edges(edges: Any, n: int) -> list[tuple[int, int]]:
    """Validate undirected 0-based edges: pairs, in range, no self loops, no duplicates."""
    if isinstance(edges, np.ndarray):
        if edges.size == 0:
            return []
        if edges.ndim != 2 or edges.shape[1] != 2:
            raise _input_error(f"edges: must be a sequence of (i, j) pairs, got an array of shape {edges.shape}")
        edges = edges.tolist()
    if isinstance(edges, (str, bytes)) or not isinstance(edges, Sequence):
        raise _input_error(f"edges: must be a sequence of (i, j) pairs, got {type(edges).__name__}")
    seen: dict[tuple[int, int], int] = {}
    out: list[tuple[int, int]] = []
    for k, pair in enumerate(edges):
        if isinstance(pair, (str, bytes)) or not isinstance(pair, (Sequence, np.ndarray)) or len(pair) != 2:
            raise _input_error(f"edges[{k}]: must be a pair (i, j), got {pair!r}")
        i = _as_index(pair[0], f"edges[{k}][0]", n)
        j = _as_index(pair[1], f"edges[{k}][1]", n)
        if i == j:
            raise _input_error(f"edges[{k}] = ({i}, {j}): self loop")
        key = (min(i, j), max(i, j))
        if key in seen:
            first = seen[key]
            raise _input_error(
                f"edges[{k}] = ({i}, {j}) duplicates edges[{first}] = {tuple(edges[first])} (edges are undirected)"
            )
        seen[key] = k
        out.append((i, j))
    return out


def _as_leaders(leaders: Any, n: int, field: str = "leaders") -> list[int]:
    if isinstance(leaders, np.ndarray):
        leaders = leaders.tolist()
    if isinstance(leaders, (str, bytes)) or not isinstance(leaders, Sequence):
        raise _input_error(f"{field}: must be a sequence of agent indices, got {type(leaders).__name__}")
    out: list[int] = []
    for k, value in enumerate(leaders):
        index = _as_index(value, f"{field}[{k}]", n)
        if index in out:
            raise _input_error(f"{field}[{k}] = {index} is listed twice")
        out.append(index)
    return out


def _as_stress(stress: Any, n: int | None = None) -> np.ndarray:
    try:
        omega = np.array(stress, dtype=float)
    except (TypeError, ValueError) as exc:
        raise _input_error(f"stress: must be a numeric (N, N) array ({exc})") from None
    if omega.ndim != 2 or omega.shape[0] != omega.shape[1] or omega.shape[0] == 0:
        raise _input_error(f"stress: must be a square (N, N) array, got shape {omega.shape}")
    if n is not None and omega.shape[0] != n:
        raise _input_error(f"stress: shape {omega.shape} does not match N = {n} agents")
    if not np.isfinite(omega).all():
        raise _input_error("stress: must be finite (contains NaN or inf)")
    scale = float(np.abs(omega).max())
    if not np.allclose(omega, omega.T, rtol=0.0, atol=1e-9 * max(scale, 1e-300)):
        raise _input_error("stress: must be symmetric")
    return 0.5 * (omega + omega.T)


# --------------------------------------------------------------------------- geometry


def _affine_rank(points: np.ndarray) -> int:
    """rank [points, 1] (Lemma 1): 1 + rank of the centred points (relative tolerance)."""
    if points.shape[0] == 0:
        return 0
    centred = points - points.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    if s.size == 0 or s[0] == 0.0:
        return 1
    return 1 + int(np.count_nonzero(s > RANK_TOL * s[0]))


def _check_lemma1(r: np.ndarray) -> int:
    n, d = r.shape
    rank = _affine_rank(r)
    if rank != d + 1:
        if n < d + 1:
            what = f"only {n} point(s)"
        elif rank == 1:
            what = "coincident"
        else:
            what = "collinear" if rank == 2 else _SHAPE_WORD[d]
        raise InfeasibleFormation(
            "lemma1",
            f"rank [r, 1] = {rank} but d + 1 = {d + 1} is needed: nominal points must affinely span R^{d} "
            f"(they are {what})",
        )
    return rank


def _whitened(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Affinely normalised copy of r and an orthonormal basis Q of span[r, 1]^perp.

    Equilibrium stresses are invariant under nonsingular affine maps of r
    (sum_j w_ij (A r_j + b - A r_i - b) = A sum_j w_ij (r_j - r_i)), and so is
    span[r, 1]; whitening only improves the conditioning of the numerics.
    """
    import scipy.linalg

    n, d = r.shape
    u, _, _ = np.linalg.svd(r - r.mean(axis=0), full_matrices=False)
    white = math.sqrt(n) * u[:, :d]
    basis = np.hstack([u[:, :d], np.full((n, 1), 1.0 / math.sqrt(n))])
    q = scipy.linalg.null_space(basis.T)
    return white, q


def _incidence(edges: list[tuple[int, int]], n: int) -> np.ndarray:
    h = np.zeros((len(edges), n))
    for e, (i, j) in enumerate(edges):
        h[e, i] = 1.0
        h[e, j] = -1.0
    return h


def _equilibrium_map(r: np.ndarray, edges: list[tuple[int, int]]) -> np.ndarray:
    """Linear map w -> (sum_j w_ij (r_j - r_i))_i of eq. 9, shape (N d, m)."""
    n, d = r.shape
    m = np.zeros((n * d, len(edges)))
    for e, (i, j) in enumerate(edges):
        m[d * i : d * i + d, e] += r[j] - r[i]
        m[d * j : d * j + d, e] += r[i] - r[j]
    return m


def _clean(omega: np.ndarray) -> np.ndarray:
    """Symmetrise, scale to max diagonal 1 and zero entries below 1e-12 of that scale."""
    omega = 0.5 * (omega + omega.T)
    scale = float(np.max(np.diag(omega)))
    omega = omega / scale
    omega[np.abs(omega) < 1e-12] = 0.0
    return omega


# --------------------------------------------------------------------------- stress matrix


_INSTALLED_SOLVERS: list[frozenset[str]] = []


def _installed_solvers() -> frozenset[str]:
    """``cvxpy.installed_solvers()``, asked once per process (it probes every solver's import: ~0.1 s a call)."""
    if not _INSTALLED_SOLVERS:
        import cvxpy as cp

        _INSTALLED_SOLVERS.append(frozenset(cp.installed_solvers()))
    return _INSTALLED_SOLVERS[0]


def _sdp_weights(blocks: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """Solve max t s.t. sum_k c_k B_k - t I >= 0, trace(sum_k c_k B_k) = n' (see stress_matrix)."""
    import cvxpy as cp

    size = blocks[0].shape[0]
    c = cp.Variable(len(blocks))
    t = cp.Variable()
    s = sum(c[k] * blocks[k] for k in range(len(blocks)))
    s = 0.5 * (s + s.T)
    problem = cp.Problem(cp.Maximize(t), [s - t * np.eye(size) >> 0, cp.trace(s) == size])
    status = "not run"
    for solver in ("CLARABEL", "SCS"):
        if solver not in _installed_solvers():
            continue
        try:
            problem.solve(solver=solver)
        except cp.error.SolverError:
            status = f"{solver} failed"
            continue
        status = str(problem.status)
        if problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and c.value is not None:
            return np.asarray(c.value, dtype=float), float(t.value)
        if problem.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            break
    raise InfeasibleFormation(
        "lemma2",
        f"no equilibrium stress with positive trace exists (SDP status: {status}); "
        "no PSD stress of rank N - d - 1: the graph is not universally rigid",
    )


def stress_matrix(nominal: Any, edges: Any) -> np.ndarray:
    """PSD stress matrix Omega of rank N - d - 1 for the nominal formation (eqs. 9-11, Lemmas 1-2).

    Edge weights w (one per undirected edge) are equilibrium stresses when
    sum_{j in N_i} w_ij (r_j - r_i) = 0 for every agent i (eq. 9); with
    Omega = H^T diag(w) H (eq. 10, H the incidence matrix) this reads
    Omega [r, 1_N] = 0. The stresses form the null space of that linear map:

    * dimension 0: no stress exists, Lemma 2 fails (except N = d + 1, where
      the complete graph, a simplex, has Omega = 0 of rank N - d - 1 = 0);
    * dimension 1: Omega is unique up to scale; the sign is chosen so that
      Omega is PSD, which must then have rank N - d - 1;
    * dimension k > 1: Omega = sum_k c_k Omega_k over a null-space basis and c
      solves the SDP

          maximise t  over c, t
          s.t.  Q^T Omega(c) Q - t I  is PSD,   trace(Omega(c)) = N - d - 1,

      where the columns of Q are an orthonormal basis of span[r, 1_N]^perp
      (so the eigenvalues of Q^T Omega Q are the N - d - 1 nontrivial
      eigenvalues of Omega, and trace Omega = trace Q^T Omega Q because
      Omega [r, 1] = 0). The normalisation makes the mean nontrivial
      eigenvalue 1, so t in (0, 1] measures how well Omega is conditioned;
      t <= 1e-7 means no PSD stress of full rank N - d - 1 exists. The
      equilibrium holds to machine precision whatever the solver accuracy,
      since Omega is built from the null-space basis. Solved with CLARABEL
      (SCS as fallback).

    Args:
        nominal: (N, d) nominal configuration r, d = 2 (paper) or 3.
        edges: 0-based undirected pairs (i, j); no self loops or duplicates
            (including reversed pairs).

    Returns:
        The (N, N) symmetric stress matrix, scaled so that its largest
        diagonal entry (largest gamma_i = sum_j w_ij of eq. 23) is 1, with
        entries below 1e-12 set to 0. Omega = 0 when N = d + 1.

    Raises:
        InfeasibleFormation: ``"input"`` malformed input, ``"lemma1"`` the
            points do not affinely span R^d, ``"lemma2"`` no PSD stress of
            rank N - d - 1 exists (the message gives the best rank / smallest
            nontrivial eigenvalue achieved).
    """
    import scipy.linalg

    r = _as_nominal(nominal)
    n, d = r.shape
    edge_list = _as_edges(edges, n)
    _check_lemma1(r)
    need = n - d - 1
    if need == 0:
        missing = [(i, j) for i in range(n) for j in range(i + 1, n) if (i, j) not in _edge_keys(edge_list)]
        if missing:
            raise InfeasibleFormation(
                "lemma2",
                f"N = d + 1 = {n} agents form a simplex, which is universally rigid only with all edges; "
                f"missing {missing}",
            )
        return np.zeros((n, n))
    if not edge_list:
        raise InfeasibleFormation("lemma2", f"the graph has no edges; a stress of rank N - d - 1 = {need} needs some")

    white, q = _whitened(r)
    equilibrium = _equilibrium_map(white, edge_list)
    basis = scipy.linalg.null_space(equilibrium, rcond=NULLSPACE_TOL)
    if basis.shape[1] == 0:
        raise InfeasibleFormation(
            "lemma2",
            f"the graph ({len(edge_list)} edges) admits no nonzero equilibrium stress, so no PSD stress of rank "
            f"N - d - 1 = {need} exists: it is not universally rigid (add edges)",
        )
    h = _incidence(edge_list, n)
    omegas = [h.T @ (basis[:, k, None] * h) for k in range(basis.shape[1])]
    blocks = [0.5 * (q.T @ om @ q + (q.T @ om @ q).T) for om in omegas]

    if len(blocks) == 1:
        # Unique up to scale: fix the sign (and scale) by trace Omega = N - d - 1 > 0.
        trace = float(np.trace(blocks[0]))
        coeffs = np.array([need / trace if trace != 0.0 else 1.0])
    else:
        coeffs, _ = _sdp_weights(blocks)

    weights = basis @ coeffs
    omega = h.T @ (weights[:, None] * h)
    nontrivial = np.linalg.eigvalsh(q.T @ omega @ q)
    mean = float(np.mean(nontrivial))
    if mean <= 0.0 or nontrivial.min() < -PSD_TOL * mean:
        which = "the only equilibrium stress (up to scale)" if len(blocks) == 1 else "the best equilibrium stress"
        raise InfeasibleFormation(
            "lemma2",
            f"{which} is indefinite (nontrivial eigenvalues span [{nontrivial.min():.3g}, {nontrivial.max():.3g}]), "
            f"so no PSD stress of rank N - d - 1 = {need} exists: the graph is not universally rigid here",
        )
    if nontrivial.min() <= PSD_TOL * mean:
        rank = int(np.count_nonzero(nontrivial > PSD_TOL * mean))
        raise InfeasibleFormation(
            "lemma2",
            f"best PSD stress has rank {rank} < N - d - 1 = {need} (smallest nontrivial eigenvalue "
            f"{nontrivial.min() / mean:.3g} x the mean): the graph is not universally rigid for this nominal "
            "configuration (add edges)",
        )
    return _clean(omega)


def _edge_keys(edges: list[tuple[int, int]]) -> set[tuple[int, int]]:
    return {(min(i, j), max(i, j)) for i, j in edges}


# --------------------------------------------------------------------------- lemma checks


def followers_of(n: int, leaders: Sequence[int]) -> list[int]:
    """Follower indices (0-based, ascending): every agent of 0..n-1 not in ``leaders``."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise _input_error(f"n: must be a non-negative integer, got {n!r}")
    lead = set(_as_leaders(leaders, int(n)))
    return [i for i in range(int(n)) if i not in lead]


def eigenvalue_tolerance(n: int, norm: float) -> float:
    """Rounding error bound of a computed eigenvalue of an n x n symmetric matrix of 2-norm ``norm``.

    A backward-stable symmetric eigensolver (LAPACK's, ``numpy.linalg.eigvalsh``) returns the
    exact eigenvalues of Omega + E with ||E||_2 <= c n eps ||Omega||_2 for a modest constant c,
    so (Weyl) each computed eigenvalue is within that of the exact one; ``numpy.linalg.matrix_rank``
    takes c = 1, and so does this: ``n * eps * norm``. The smallest nontrivial eigenvalue of a
    stress (Lemma 2) must exceed it to count as positive. It scales with the problem: the
    generated grids' smallest nontrivial eigenvalue falls about as 1 / N^2 of the diagonal
    (7.2e-4 at N = 100, 7.9e-8 at N = 10,000), which any fixed relative tolerance such as
    :data:`PSD_TOL` eventually refuses, while n eps ||Omega|| is 2.2e-12 ||Omega|| at N = 10,000.
    """
    return float(n) * float(np.finfo(float).eps) * float(norm)


def _lemma2_metrics(omega: np.ndarray, r: np.ndarray) -> tuple[float, int]:
    """(smallest nontrivial eigenvalue, rank) of a given stress whose Omega [r, 1] = 0 was checked.

    With [r, 1] in its null space (eq. 9, :func:`_check_stress_fits`), Omega's rank is that of
    its nontrivial block Q^T Omega Q: the number of its eigenvalues above
    :func:`eigenvalue_tolerance` of that block's size and 2-norm.
    """
    _, q = _whitened(r)
    nontrivial = np.linalg.eigvalsh(q.T @ omega @ q) if q.shape[1] else np.zeros(0)
    top = float(np.abs(nontrivial).max()) if nontrivial.size else 0.0
    tol = eigenvalue_tolerance(nontrivial.size, top)
    rank = int(np.count_nonzero(nontrivial > tol)) if top > 0.0 else 0
    return (float(nontrivial.min()) if nontrivial.size else math.inf), rank


def _describe_leaders(r: np.ndarray, leaders: list[int]) -> str | None:
    """Reason why the leaders do not affinely span R^d, or None when they do."""
    d = r.shape[1]
    if len(leaders) < d + 1:
        return f"leaders {leaders} are only {len(leaders)} point(s): d + 1 = {d + 1} needed"
    rank = _affine_rank(r[leaders])
    if rank < d + 1:
        word = _SHAPE_WORD[d] if rank == d else "collinear" if rank == 2 else "coincident"
        return f"leaders {leaders} are {word} (rank [r_l, 1] = {rank} < d + 1 = {d + 1}): they must affinely span R^{d}"
    return None


def _ff_condition(omega: np.ndarray, followers: list[int]) -> float:
    if not followers:
        return 1.0
    block = omega[np.ix_(followers, followers)]
    return float(np.linalg.cond(block))


def check_formation(nominal: Any, edges: Any, leaders: Any, stress: Any = None) -> FormationReport:
    """Check Lemmas 1-3 for (G, r) with the given leaders and return the diagnostics.

    Args:
        nominal: (N, d) nominal configuration r.
        edges: 0-based undirected edges of G.
        leaders: 0-based leader indices (Lemma 3 needs at least d + 1 that
            affinely span R^d).
        stress: optional (N, N) stress matrix to check instead of computing
            one with :func:`stress_matrix`; it must vanish off the graph and
            satisfy Omega [r, 1] = 0 (eqs. 9-10). A ``scipy.sparse`` matrix
            (e.g. from :mod:`formation_core.generators`) is checked without
            ever forming an N x N array (:func:`_check_sparse`: O(nnz) tests
            and a sparse factorisation, fine for thousands of agents); the
            report's ``stress`` is then that matrix in CSR form.

    Raises:
        InfeasibleFormation: the first failed condition (``"input"``,
            ``"lemma1"``, ``"lemma2"``, ``"lemma3"``); the lemma3 message names
            the leaders and why they fail (too few, collinear/coplanar, or
            Omega_ff numerically singular).
    """
    r = _as_nominal(nominal)
    n, d = r.shape
    edge_list = _as_edges(edges, n)
    lead = _as_leaders(leaders, n)
    if stress is not None and is_sparse(stress):
        return _check_sparse(r, edge_list, lead, stress)
    if stress is None:
        rank1 = _check_lemma1(r)
        omega = stress_matrix(r, edge_list)
    else:
        omega = _as_stress(stress, n)
        rank1 = _check_lemma1(r)
        _check_stress_fits(omega, r, edge_list)
    min_eig, rank2 = _lemma2_metrics(omega, r)
    need = n - d - 1
    if rank2 != need:  # a nontrivial eigenvalue at or below the rounding error (or negative)
        raise InfeasibleFormation(
            "lemma2",
            f"stress has rank {rank2} and smallest nontrivial eigenvalue {min_eig:.3g}; Lemma 2 needs a PSD "
            f"stress of rank N - d - 1 = {need}",
        )
    reason = _describe_leaders(r, lead)
    if reason is not None:
        raise InfeasibleFormation("lemma3", reason)
    followers = followers_of(n, lead)
    cond = _ff_condition(omega, followers)
    return _report(rank1, min_eig, rank2, cond, followers, lead, omega)


def _report(rank1, min_eig, rank2, cond, followers, lead, omega) -> FormationReport:
    """The FormationReport of a passed check, after the last Lemma 3 test (Omega_ff conditioning)."""
    if not cond < COND_LIMIT:
        raise InfeasibleFormation(
            "lemma3", f"Omega_ff for leaders {lead} is numerically singular (condition number {cond:.3g})"
        )
    return FormationReport(
        lemma1_rank=rank1,
        lemma2_min_nontrivial_eigenvalue=min_eig,
        lemma2_rank=rank2,
        lemma3_condition_number=cond,
        followers=tuple(followers),
        leaders=tuple(lead),
        stress=omega,
    )


def _check_stress_fits(omega: np.ndarray, r: np.ndarray, edges: list[tuple[int, int]]) -> None:
    """A supplied stress must live on G (eq. 10) and satisfy Omega [r, 1] = 0 (eq. 9)."""
    n = r.shape[0]
    scale = float(np.abs(omega).max())
    if scale == 0.0:
        return
    allowed = np.eye(n, dtype=bool)
    for i, j in edges:
        allowed[i, j] = allowed[j, i] = True
    off = np.abs(np.where(allowed, 0.0, omega))
    if off.max() > 1e-9 * scale:
        i, j = np.unravel_index(int(np.argmax(off)), off.shape)
        raise _input_error(f"stress[{i}][{j}] = {omega[i, j]:.3g} but ({i}, {j}) is not an edge (eq. 10)")
    rbar = np.hstack([r - r.mean(axis=0), np.ones((n, 1))])
    residual = np.abs(omega @ rbar).max() / (scale * np.abs(rbar).max())
    if residual > 1e-8:
        raise _input_error(f"stress: Omega [r, 1] != 0 (relative residual {residual:.3g}); not an equilibrium stress")


def _as_sparse_stress(stress: Any, n: int) -> scipy.sparse.csr_matrix:
    """A sparse stress as symmetric CSR, with the checks of :func:`_as_stress`."""
    import scipy.sparse

    omega = scipy.sparse.csr_matrix(stress, dtype=float)
    if omega.shape != (n, n):
        raise _input_error(f"stress: shape {omega.shape} does not match N = {n} agents")
    if not np.isfinite(omega.data).all():
        raise _input_error("stress: must be finite (contains NaN or inf)")
    scale = float(np.abs(omega.data).max()) if omega.nnz else 0.0
    asym = abs(omega - omega.T)
    if asym.nnz and float(asym.max()) > 1e-9 * max(scale, 1e-300):
        raise _input_error("stress: must be symmetric")
    out = (0.5 * (omega + omega.T)).tocsr()
    out.sort_indices()
    return out


def _check_sparse(r: np.ndarray, edges: list[tuple[int, int]], lead: list[int], stress: Any) -> FormationReport:
    """:func:`check_formation` for a ``scipy.sparse`` stress, without N x N arrays.

    Same conditions and tolerances as the dense path, established differently:

    * support and equilibrium (eqs. 9-10): Omega vanishes off the graph, Omega [r, 1] = 0;
    * Lemmas 2 and 3 together: with Omega [r, 1] = 0 and a set L' of d + 1 affinely
      independent leaders, Omega is PSD of rank N - d - 1 if and only if the block
      Omega_F'F' of the other agents is positive definite (write any x as [r, 1] c + y with
      y_L' = 0: x^T Omega x = y_F'^T Omega_F'F' y_F'). That is decided by a sparse LU
      factorisation with symmetric, diagonal pivoting (SuperLU): all pivots positive;
      Omega_ff of the followers is a principal block of it, hence nonsingular too;
    * the report's numbers: the smallest nontrivial eigenvalue of Omega is 1 / the largest
      eigenvalue of its pseudo-inverse, applied through that factorisation; the condition
      number of Omega_ff is lambda_max / lambda_min (ARPACK to a relative
      :data:`SPARSE_EIG_TOL`, shift-invert for lambda_min).

    Up to :data:`DENSE_CHECK_MAX_AGENTS` agents the dense checks run instead (on a dense copy).
    """
    import scipy.sparse
    import scipy.sparse.linalg

    n, d = r.shape
    omega = _as_sparse_stress(stress, n)
    if n <= DENSE_CHECK_MAX_AGENTS:  # small: the dense checks, exact eigenvalues
        report = check_formation(r, edges, lead, stress=omega.toarray())
        return dataclasses.replace(report, stress=omega)
    rank1 = _check_lemma1(r)
    scale = float(np.abs(omega.data).max()) if omega.nnz else 0.0
    if scale > 0.0:
        rows = np.array([i for i, _ in edges] + [j for _, j in edges], dtype=np.intp)
        cols = np.array([j for _, j in edges] + [i for i, _ in edges], dtype=np.intp)
        allowed = scipy.sparse.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
        allowed = (allowed + scipy.sparse.identity(n, format="csr")).astype(bool)
        off = abs(omega - omega.multiply(allowed)).tocoo()
        if off.nnz and float(off.data.max()) > 1e-9 * scale:
            k = int(np.argmax(off.data))
            i, j = int(off.row[k]), int(off.col[k])
            raise _input_error(f"stress[{i}][{j}] = {omega[i, j]:.3g} but ({i}, {j}) is not an edge (eq. 10)")
        rbar = np.hstack([r - r.mean(axis=0), np.ones((n, 1))])
        residual = np.abs(omega @ rbar).max() / (scale * np.abs(rbar).max())
        if residual > 1e-8:
            raise _input_error(
                f"stress: Omega [r, 1] != 0 (relative residual {residual:.3g}); not an equilibrium stress"
            )
    need = n - d - 1
    reason = _describe_leaders(r, lead)
    diag_scale = float(np.abs(omega.diagonal()).max()) if n else 0.0
    # d + 1 affinely independent leaders (greedy, in the order given); without them Lemma 3
    # fails anyway, and Lemma 2 is then decided on any affinely independent agents.
    basis_set: list[int] = []
    for i in [*lead, *range(n)]:
        if i not in basis_set and _affine_rank(r[[*basis_set, i]]) == len(basis_set) + 1:
            basis_set.append(i)
        if len(basis_set) == d + 1:
            break
    rest = np.setdiff1d(np.arange(n), basis_set)
    block = omega[rest][:, rest].tocsc()

    def lemma2_fail(detail: str) -> InfeasibleFormation:
        return InfeasibleFormation(
            "lemma2",
            f"stress is not PSD of rank N - d - 1 = {need} ({detail}); Lemma 2 needs a PSD stress of that rank",
        )

    if diag_scale == 0.0:
        raise lemma2_fail("Omega = 0")
    try:
        lu = scipy.sparse.linalg.splu(
            block, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True}
        )
    except RuntimeError as exc:  # exactly singular
        raise lemma2_fail(f"the block off {d + 1} affinely independent agents is singular: {exc}") from None
    pivots = lu.U.diagonal()
    if not np.array_equal(lu.perm_r, lu.perm_c):
        raise lemma2_fail("the sparse factorisation had to pivot off the diagonal: not positive definite")
    if pivots.min() <= 0.0:
        raise lemma2_fail(f"a negative or zero pivot {pivots.min():.3g} in the block off the affine basis")
    q, _ = np.linalg.qr(np.hstack([r - r.mean(axis=0), np.ones((n, 1))]))

    def project(x: np.ndarray) -> np.ndarray:
        return x - q @ (q.T @ x)

    def pseudo_inverse(b: np.ndarray) -> np.ndarray:
        b = project(np.asarray(b, dtype=float).ravel())
        x = np.zeros(n)
        x[rest] = lu.solve(b[rest])
        return project(x)

    op = scipy.sparse.linalg.LinearOperator((n, n), matvec=pseudo_inverse, dtype=float)
    top = scipy.sparse.linalg.eigsh(op, k=1, which="LA", tol=SPARSE_EIG_TOL, return_eigenvectors=False)
    min_eig = 1.0 / float(top[0])
    # ||Omega||_2 <= its largest absolute row sum (symmetric): the rounding error of the pivots'
    # eigenvalue estimate is below eigenvalue_tolerance of that bound.
    row_sum = float(np.abs(omega).sum(axis=1).max())
    if min_eig <= eigenvalue_tolerance(n, row_sum):
        raise InfeasibleFormation(
            "lemma2",
            f"stress has smallest nontrivial eigenvalue {min_eig:.3g}; Lemma 2 needs a PSD stress of rank "
            f"N - d - 1 = {need}",
        )
    if reason is not None:
        raise InfeasibleFormation("lemma3", reason)
    followers = followers_of(n, lead)
    cond = 1.0
    if followers:
        ff = omega[followers][:, followers].tocsc()
        ff_lu = lu if sorted(followers) == rest.tolist() else scipy.sparse.linalg.splu(ff)
        inv = scipy.sparse.linalg.LinearOperator((len(followers),) * 2, matvec=ff_lu.solve, dtype=float)
        small = scipy.sparse.linalg.eigsh(inv, k=1, which="LA", tol=SPARSE_EIG_TOL, return_eigenvectors=False)
        large = scipy.sparse.linalg.eigsh(ff, k=1, which="LA", tol=SPARSE_EIG_TOL, return_eigenvectors=False)
        cond = float(large[0]) * float(small[0])
    return _report(rank1, min_eig, need, cond, followers, lead, omega)


# --------------------------------------------------------------------------- targets and leaders


def follower_targets(stress: Any, leaders: Any, leader_positions: Any) -> np.ndarray:
    """Follower positions fixed by the leaders: p_f = -Omega_ff^{-1} Omega_fl p_l (Lemma 3).

    Args:
        stress: (N, N) PSD stress matrix (e.g. from :func:`stress_matrix`).
        leaders: 0-based leader indices.
        leader_positions: (n_l, d) positions, row k for ``leaders[k]``.

    Returns:
        (N - n_l, d) positions, rows in ascending follower index order (see
        :func:`followers_of`). If the leader positions are an affine image
        A r_l + b of the nominal leaders, the result is A r_f + b.

    Raises:
        InfeasibleFormation: ``"input"`` malformed arguments, ``"lemma3"``
            Omega_ff not positive definite / numerically singular.
    """
    import scipy.linalg

    omega = _as_stress(stress)
    n = omega.shape[0]
    lead = _as_leaders(leaders, n)
    try:
        p_l = np.array(leader_positions, dtype=float)
    except (TypeError, ValueError) as exc:
        raise _input_error(f"leader_positions: must be a numeric (n_l, d) array ({exc})") from None
    if p_l.ndim != 2 or p_l.shape[0] != len(lead) or p_l.shape[1] == 0:
        raise _input_error(
            f"leader_positions: must have shape ({len(lead)}, d), one row per leader, got shape {p_l.shape}"
        )
    bad = np.flatnonzero(~np.isfinite(p_l).all(axis=1))
    if bad.size:
        raise _input_error(f"leader_positions[{bad[0]}]: must be finite, got {p_l[bad[0]].tolist()}")
    followers = followers_of(n, lead)
    if not followers:
        return np.zeros((0, p_l.shape[1]))
    omega_ff = omega[np.ix_(followers, followers)]
    omega_fl = omega[np.ix_(followers, lead)]
    try:
        factor = scipy.linalg.cho_factor(omega_ff)
    except np.linalg.LinAlgError:
        raise InfeasibleFormation(
            "lemma3", f"Omega_ff for leaders {lead} is not positive definite (leaders must affinely span R^d)"
        ) from None
    diag = np.abs(np.diag(factor[0]))
    if diag.min() ** 2 < diag.max() ** 2 / COND_LIMIT:
        raise InfeasibleFormation("lemma3", f"Omega_ff for leaders {lead} is numerically singular")
    return -scipy.linalg.cho_solve(factor, omega_fl @ p_l)


def select_leaders(
    nominal: Any,
    stress: Any,
    candidates: Any,
    count: int | None = None,
    exhaustive_limit: int = EXHAUSTIVE_LIMIT,
) -> list[int]:
    """Choose ``count`` leaders among ``candidates`` keeping Lemma 3, best conditioned Omega_ff first.

    Used when a leader is lost: the replacement set must still affinely span
    R^d so that Omega_ff stays nonsingular. Subsets whose points do not
    affinely span R^d are rejected; among the others the one with the
    smallest 2-norm condition number of Omega_ff wins (values within a
    relative 1e-9 count as ties, broken by the lexicographically lowest
    sorted index tuple). The search is exhaustive while
    C(len(candidates), count) <= ``exhaustive_limit``; beyond that it is
    greedy (grow the subset by the candidate farthest from the affine hull of
    those chosen until it spans R^d, then by the one giving the best
    condition number) followed by single-swap local search, which is
    deterministic but not guaranteed optimal.

    Args:
        nominal: (N, d) nominal configuration.
        stress: (N, N) stress matrix.
        candidates: 0-based indices of the agents allowed to lead.
        count: number of leaders, default d + 1 (must be >= d + 1).
        exhaustive_limit: largest number of subsets searched exhaustively.

    Returns:
        The chosen leader indices, ascending.

    Raises:
        InfeasibleFormation: ``"input"`` malformed arguments, ``"lemma3"`` no
            subset of the candidates satisfies Lemma 3.
    """
    r = _as_nominal(nominal)
    n, d = r.shape
    omega = _as_stress(stress, n)
    cands = sorted(_as_leaders(candidates, n, field="candidates"))
    if count is None:
        count = d + 1
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)):
        raise _input_error(f"count: must be an integer, got {count!r}")
    count = int(count)
    if count < d + 1:
        raise InfeasibleFormation(
            "lemma3", f"count = {count} leaders cannot affinely span R^{d}: d + 1 = {d + 1} needed"
        )
    if count > len(cands):
        raise InfeasibleFormation(
            "lemma3", f"count = {count} leaders requested but only {len(cands)} candidates {cands}"
        )

    def cost(subset: Sequence[int]) -> float:
        if _affine_rank(r[list(subset)]) < d + 1:
            return math.inf
        cond = _ff_condition(omega, followers_of(n, subset))
        return cond if cond < COND_LIMIT else math.inf

    def better(a: float, b: float) -> bool:
        return a < b * (1.0 - 1e-9)

    best: tuple[int, ...] | None = None
    best_cost = math.inf
    if math.comb(len(cands), count) <= exhaustive_limit:
        for subset in itertools.combinations(cands, count):
            c = cost(subset)
            if better(c, best_cost) or (best is None and c < math.inf):
                best, best_cost = subset, c
    else:
        best, best_cost = _greedy_leaders(r, cands, count, cost, better)
    if best is None or best_cost == math.inf:
        raise InfeasibleFormation(
            "lemma3",
            f"no {count} of the candidates {cands} affinely span R^{d} with a nonsingular Omega_ff "
            f"(candidates are {_SHAPE_WORD[d]} or too few)",
        )
    return sorted(best)


def _greedy_leaders(
    r: np.ndarray,
    cands: list[int],
    count: int,
    cost: Any,
    better: Any,
) -> tuple[tuple[int, ...] | None, float]:
    d = r.shape[1]
    centre = r[cands].mean(axis=0)
    chosen = [max(cands, key=lambda i: (float(np.linalg.norm(r[i] - centre)), -i))]
    while len(chosen) < d + 1:
        base = r[chosen[0]]
        span = (r[chosen[1:]] - base).T
        proj = span @ np.linalg.pinv(span) if span.size else np.zeros((d, d))

        def dist(i: int, base: np.ndarray = base, proj: np.ndarray = proj) -> float:
            v = r[i] - base
            return float(np.linalg.norm(v - proj @ v))

        rest = [i for i in cands if i not in chosen]
        chosen.append(max(rest, key=lambda i: (dist(i), -i)))
    while len(chosen) < count:
        rest = [i for i in cands if i not in chosen]
        chosen.append(min(rest, key=lambda i: (cost([*chosen, i]), i)))
    current = tuple(sorted(chosen))
    current_cost = cost(current)
    improved = True
    while improved:
        improved = False
        for out, inn in itertools.product(current, [i for i in cands if i not in current]):
            trial = tuple(sorted([*(i for i in current if i != out), inn]))
            trial_cost = cost(trial)
            if better(trial_cost, current_cost):
                current, current_cost, improved = trial, trial_cost, True
                break
    return (current if current_cost < math.inf else None), current_cost


# --------------------------------------------------------------------------- example


def zhao_example() -> tuple[np.ndarray, list[tuple[int, int]], list[int]]:
    """Zhao (IEEE TAC 2018) 7-agent planar example: nominal r, 0-based edges, leaders [0, 1, 2].

    r = [[2,0],[1,1],[1,-1],[0,1],[0,-1],[-1,1],[-1,-1]] with the 12 edges of
    Zhao's Fig. 3 (his incidence matrix, 1-based: 1-2, 1-3, 3-5, 5-7, 6-7,
    4-6, 2-4, 2-7, 3-6, 1-4, 4-5, 1-5). Its equilibrium stress is unique up
    to scale; the PSD sign has weights proportional to
    1, 1, 2, 1, 0.5, 1, 2, -0.5, -0.5, -0.5, 0.25, -0.5 in that edge order
    (Omega_ij = -w_ij, rank N - 3 = 4).
    """
    nominal = np.array([[2, 0], [1, 1], [1, -1], [0, 1], [0, -1], [-1, 1], [-1, -1]], dtype=float)
    edges = [(0, 1), (0, 2), (2, 4), (4, 6), (5, 6), (3, 5), (1, 3), (1, 6), (2, 5), (0, 3), (3, 4), (0, 4)]
    return nominal, edges, [0, 1, 2]
