"""The distributed control law of one or many agents (eqs. 15, 19-21, 23) and its RK4 step (16-18).

Everything here is written from one agent's point of view: an agent knows its own state, the
*held* samples of the other agents (position, velocity, effective acceleration, as last
received), the obstacles it was told about, the virtual-leader sample and, for leaders only,
the affine maneuver sample. The functions are vectorised over a set of "self" agents, so the
batch simulator evaluates all agents at once and an agent node evaluates itself, through the
very same code.

Proposed method (eq. 19: ``u_i = f_i^p + f_i^v + f_i^d``):

* ``f_i^p`` — potential-field forces (eqs. 13-15, see :mod:`formation_core.potentials`);
* ``f_i^v = -C1 sum_{j in N_i} (v_i - v_j) - c_vl (v_i - v_vl)`` — velocity consensus with
  the sensed neighbours N_i (eq. 6) and the virtual leader. The paper prints it with a plus
  sign, which pumps energy in; the minus sign makes it damp (and is what the Lyapunov
  derivative of eq. 31 needs);
* ``f_i^d`` — navigational feedback. Leaders: ``a_i* + C2 (p_i* - p_i) + C3 (v_i* - v_i)``
  (eq. 21 with u_d = a_i*, the maneuver's acceleration). Followers: Zhao's double-integrator
  stress law ``-(1/gamma_i) sum_j w_ij [kp (p_i - p_j) + kv (v_i - v_j) - a_j]`` — the paper's
  eq. 23 ``-(1/gamma_i) sum_j Omega_ij (pdot_id - pdot_jd)`` vanishes identically under its own
  assumption pdot_1d = ... = pdot_Nd, so we use the law it cites (Zhao, IEEE TAC 2018).

Affine baseline: ``f_i^d`` alone (no potentials, no consensus, no virtual leader).

Both are saturated (eq. 18): ``|u_i| <= u_max``, and after each RK4 step
``v_min <= |v_i| <= v_max`` (a fixed-wing aircraft cannot hover).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from formation_core.gains import ControllerGains
from formation_core.integrate import (
    _all_finite,
    _saturate_rows,
    _speed_within,
    rk4_step_with_slope,
    saturate_norm,
    saturate_speed,
)
from formation_core.lazy_scipy import is_sparse
from formation_core.potentials import (
    D_FLOOR,
    _add_detour,
    _damping,
    _disc_margins,
    _discs,
    _interagent,
    _obstacle_forces,
    _row_norm,
    _rows_within,
    _scatter_rows,
    _separation,
    _steering,
    brake_constraint,
    virtual_leader_forces,
)

METHODS = ("proposed", "affine")

#: Above this many candidate pairs (agents stepped x agents sensed) the sensed-neighbour search
#: uses KD-trees (the compiled kernels a uniform grid) instead of testing every pair.
BRUTE_FORCE_PAIRS = 4096
#: Above this many agents the stress products use a CSR copy of Omega (O(edges) per product
#: instead of O(N^2)); below it they stay dense, bit for bit as before.
_SPARSE_MIN_AGENTS = 256
#: Row blocks of the stress kept per law (the followers' rows, by index set).
_ROW_CACHE_SIZE = 4


@dataclass(frozen=True)
class FormationLaw:
    """What every agent knows of the formation as a whole (sent by the planner).

    Attributes:
        method: "proposed" (eq. 19) or "affine" (baseline).
        gains: controller gains and potential parameters.
        stress: (N, N) stress matrix Omega (eq. 10): a numpy array, or a ``scipy.sparse``
            matrix (kept sparse: a large generated formation never needs the dense N x N).
            The products of the control law use a CSR copy above ``_SPARSE_MIN_AGENTS``
            agents and a dense one below, whatever the input format.
        leader_mask: (N,) True for leaders.
        u_max, v_min, v_max: limits of eq. 18.
        agent_radius: collision radius [m] (obstacle clearance is measured from it).
        u_along: optional (brake, accelerate) limits of the command's component along the
            agent's velocity [m/s^2] (deviation D19: a fixed-wing aircraft turns far harder than
            its thrust and drag change its speed); None: the norm bound of eq. 18 only.
    """

    method: str
    gains: ControllerGains
    stress: np.ndarray
    leader_mask: np.ndarray
    u_max: float
    v_min: float
    v_max: float
    agent_radius: float
    u_along: tuple[float, float] | None = None
    _offdiag: np.ndarray = field(init=False, repr=False, compare=False)
    _diag: np.ndarray = field(init=False, repr=False, compare=False)
    _rows: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method: must be one of {METHODS}, got {self.method!r}")
        if is_sparse(self.stress):
            import scipy.sparse

            stress = scipy.sparse.csr_matrix(self.stress, dtype=float)
            diag = stress.diagonal().copy()
            if stress.shape[0] > _SPARSE_MIN_AGENTS:
                offdiag = (stress - scipy.sparse.diags(diag)).tocsr()
                offdiag.eliminate_zeros()
            else:
                offdiag = stress.toarray()
                np.fill_diagonal(offdiag, 0.0)
        else:
            stress = np.asarray(self.stress, dtype=float)
            diag = np.diag(stress).copy()
            offdiag = stress.copy()
            np.fill_diagonal(offdiag, 0.0)
            if stress.shape[0] > _SPARSE_MIN_AGENTS:
                import scipy.sparse

                offdiag = scipy.sparse.csr_matrix(offdiag)
        object.__setattr__(self, "stress", stress)
        object.__setattr__(self, "leader_mask", np.asarray(self.leader_mask, dtype=bool))
        object.__setattr__(self, "_offdiag", offdiag)
        object.__setattr__(self, "_diag", diag)
        object.__setattr__(self, "_rows", {})

    def offdiag_rows(self, rows: np.ndarray):
        """Rows ``rows`` of Omega without its diagonal (dense or CSR), cached per index set.

        The batch simulator asks for the same followers' rows several times per step; slicing
        an N x N matrix each time costs more than the product itself.
        """
        key = np.asarray(rows, dtype=np.intp).tobytes()
        block = self._rows.get(key)
        if block is None:
            block = self._offdiag[rows]
            if len(self._rows) >= _ROW_CACHE_SIZE:
                self._rows.pop(next(iter(self._rows)))
            self._rows[key] = block
        return block

    @property
    def proposed(self) -> bool:
        return self.method == "proposed"

    @property
    def offdiag(self):
        """Omega without its diagonal (eq. 10): dense (N, N) up to ``_SPARSE_MIN_AGENTS`` agents, else CSR."""
        return self._offdiag

    @property
    def stress_diagonal(self) -> np.ndarray:
        """(N,) the diagonal of Omega, gamma_i = sum_j w_ij (eq. 10)."""
        return self._diag


@dataclass(frozen=True)
class WorldSample:
    """Held samples of every agent at the start of a step (what a node last received).

    ``a`` is the effective acceleration each agent reported for its previous step; ``alive``
    is False for agents that crashed, timed out or never reported.
    """

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    alive: np.ndarray


@dataclass(frozen=True)
class Reference:
    """External references at the start of a step, extrapolated over it to second order.

    ``p_star``, ``v_star``, ``a_star``: (N, d) affine targets (eq. 22); only the rows of
    leaders are read. ``vl_*``: virtual-leader sample (eq. 12). ``obstacles``: active
    obstacles (objects with ``signed_distance`` and ``closest_points``).
    """

    p_star: np.ndarray
    v_star: np.ndarray
    a_star: np.ndarray
    vl_p: np.ndarray
    vl_v: np.ndarray
    vl_a: np.ndarray
    obstacles: tuple = ()


@dataclass(frozen=True)
class StepResult:
    """Outcome of one RK4 step of the agents in ``idx``."""

    p: np.ndarray
    v: np.ndarray
    a_eff: np.ndarray  # RK4 mean slope of the velocity (eqs. 16-17) [m/s^2]
    u: np.ndarray  # saturated command at the start of the step [m/s^2]
    apf_force: np.ndarray  # |f_i^p| at the start of the step [m/s^2]
    ff: np.ndarray  # filtered feed-forward of Zhao's law used over the step [m/s^2]


def sensed_pairs(
    p_self: np.ndarray, idx: np.ndarray, p_world: np.ndarray, alive: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (row in p_self, index in p_world) closer than ``radius``: the neighbour sets N_i (eq. 6).

    Sorted by row, then by index (the order of every sum over N_i). The agent itself and agents
    that are not alive are excluded.
    """
    m, n = p_self.shape[0], p_world.shape[0]
    if m * n <= BRUTE_FORCE_PAIRS:
        dist = np.linalg.norm(p_self[:, None, :] - p_world[None, :, :], axis=2)
        mask = (dist < radius) & alive[None, :]
        mask[np.arange(m), idx] = False
        pi, pj = np.nonzero(mask)
        return pi, pj
    from scipy.spatial import cKDTree  # here, not at import (formation_core.lazy_scipy)

    alive_idx = np.flatnonzero(alive)
    tree_world = cKDTree(p_world[alive_idx])
    tree_self = cKDTree(p_self)
    # "ndarray" lists the pairs in the same order as "coo_matrix", without building a matrix.
    found = tree_self.sparse_distance_matrix(tree_world, radius, output_type="ndarray")
    pi, pj = found["i"].astype(np.intp), alive_idx[found["j"]]
    keep = (pj != idx[pi]) & (found["v"] < radius)
    pi, pj = pi[keep], pj[keep]
    # In the brute force's order (by row, then neighbour index): every per-agent sum then adds
    # its terms in neighbour order whatever the search, and the compiled grid search does too.
    order = np.lexsort((pj, pi))
    return pi[order], pj[order]


def zhao_feed_forward(law: FormationLaw, followers: np.ndarray, a_world: np.ndarray) -> np.ndarray:
    """``-(k_ff / gamma_i) sum_{j != i} Omega_ij a_j``: Zhao's feed-forward of the neighbours' accelerations."""
    off = law.offdiag_rows(followers)
    return -law.gains.k_ff * (off @ a_world) / law._diag[followers][:, None]


def filtered_feed_forward(law: FormationLaw, idx: np.ndarray, a_world: np.ndarray, ff_prev: np.ndarray) -> np.ndarray:
    """Zhao's feed-forward through a first-order filter, ``ff += beta (target - ff)`` per step.

    The neighbours' accelerations are one step old, so each follower effectively runs one
    Jacobi sweep of Omega_ff a_f = -Omega_fl a_l per step. For Zhao's example the sweep's
    spectral radius is 0.93 and its most negative eigenvalue, amplified by the velocity
    feedback (1 + kv dt), exceeds 1 in magnitude: unfiltered, the followers' commands
    alternate sign every step at saturation. The filter maps the sweep's eigenvalues lambda to
    1 - beta + beta lambda, inside the unit circle for beta = ff_filter <= 0.5 (1 = unfiltered).
    """
    out = np.zeros((idx.shape[0], a_world.shape[1]))
    fol = ~law.leader_mask[idx]
    if np.any(fol):
        target = zhao_feed_forward(law, idx[fol], a_world)
        beta = law.gains.ff_filter
        out[fol] = ff_prev[fol] + beta * (target - ff_prev[fol])
    return out


class _Frame:
    """What one step of the agents ``idx`` shares between its four RK4 stages.

    Everything here depends on the step's inputs only (law, held samples, references, filtered
    feed-forward), not on the stage state: the index sets of leaders and followers, the rows of
    the stress, the neighbours' fixed velocity term of Zhao's law, the references' constant
    parts. :func:`_accelerations` then evaluates a stage with exactly the arithmetic of
    :func:`accelerations`, so the results are the same bit for bit.
    """

    __slots__ = (
        "a_ref",
        "alive",
        "brake",
        "detour",
        "diag",
        "discs",
        "fa_star",
        "feed",
        "fp_star",
        "frows",
        "fv_star",
        "g",
        "half_a",
        "half_vl_a",
        "idx",
        "law",
        "lrows",
        "m",
        "obstacle_push",
        "obstacles",
        "off",
        "off_wv",
        "others",
        "p_star",
        "radius",
        "recall",
        "recall_limit",
        "steer",
        "v_star",
        "vl_a",
        "vl_p",
        "vl_v",
        "world_p",
        "world_v",
    )


def _frame(law: FormationLaw, idx: np.ndarray, world: WorldSample, ref: Reference, ff: np.ndarray | None) -> _Frame:
    g = law.gains
    f = _Frame()
    f.law, f.g, f.idx, f.m = law, g, idx, idx.shape[0]
    f.world_p, f.world_v, f.alive = world.p, world.v, world.alive
    is_leader = law.leader_mask[idx]
    lrows = is_leader.nonzero()[0]
    frows = (~is_leader).nonzero()[0]
    # Rows as slices when they are a contiguous run (a view instead of a gather: same values).
    f.lrows, f.frows = _as_slice(lrows), _as_slice(frows)
    if lrows.size:
        li = idx[lrows]
        f.a_ref = ref.a_star[li]
        f.v_star = ref.v_star[li]
        f.p_star = ref.p_star[li]
        f.half_a = 0.5 * f.a_ref
    if frows.size:
        fi = idx[frows]
        f.off = law.offdiag_rows(fi)
        f.diag = law._diag[fi][:, None]
        f.off_wv = f.off @ world.v
        f.feed = zhao_feed_forward(law, fi, world.a) if ff is None else ff[frows]
    # The followers' fallback to their own affine target and the bounded recall (proposed only).
    f.recall = law.proposed and g.follower_recall > 0.0 and frows.size > 0
    f.recall_limit = g.recall_limit if law.proposed and g.recall_limit > 0.0 else 0.0
    if f.recall:
        fi = idx[frows]
        f.fp_star, f.fv_star, f.fa_star = ref.p_star[fi], ref.v_star[fi], ref.a_star[fi]
    if law.proposed:
        f.vl_a = ref.vl_a
        f.vl_v = ref.vl_v
        f.vl_p = ref.vl_p
        f.half_vl_a = 0.5 * ref.vl_a
        f.obstacles = ref.obstacles
        f.radius = max(g.sensing_range, g.d_agent)
        if f.m * world.p.shape[0] <= BRUTE_FORCE_PAIRS:
            # The candidates of sensed_pairs' brute-force search: alive and not the agent itself.
            others = np.broadcast_to(world.alive, (f.m, world.p.shape[0])).copy()
            others[np.arange(f.m), idx] = False
            f.others = others
        else:
            f.others = None
        f.obstacle_push = bool(ref.obstacles) and g.lambda_io != 0.0
        f.steer = bool(ref.obstacles) and g.steer_horizon > 0.0
        f.discs = _discs(ref.obstacles) if ref.obstacles else None
        f.detour = bool(ref.obstacles) and g.detour > 0.0
        f.brake = bool(ref.obstacles) and g.obstacle_brake > 0.0
    return f


def _as_slice(rows: np.ndarray):
    """``rows`` (ascending indices) as a slice when they form one contiguous run, else unchanged."""
    if rows.size and rows[-1] - rows[0] == rows.size - 1:
        return slice(int(rows[0]), int(rows[-1]) + 1)
    return rows


def _has_rows(rows) -> bool:
    return isinstance(rows, slice) or rows.size > 0


def _accelerations(f: _Frame, p: np.ndarray, v: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`accelerations` of the frame's agents at stage state (p, v), time t_k + tau."""
    law, g = f.law, f.g
    # The neighbours are known only by their last sample; dead-reckon it over the step at the
    # sample's velocity (holding positions still would make every agent see itself pull ahead
    # of its neighbours by v * tau, a bias of order v dt). Their accelerations are deliberately
    # not extrapolated: they already enter Zhao's law as a feed-forward, and feeding them a
    # second time closes a loop a_i(k) <- a_j(k-1) whose gain exceeds 1 (docs/algorithm.md).
    world_p = f.world_p + f.world_v * tau
    world_v = f.world_v
    u = np.empty_like(p, dtype=float)
    goal = np.empty_like(p, dtype=float)  # where each agent's tracking term leads it (the detour's side)

    # Navigational feedback of the leaders (eq. 21), references extrapolated over the step.
    lrows = f.lrows
    if _has_rows(lrows):
        a_ref = f.a_ref
        v_ref = f.v_star + a_ref * tau
        p_ref = f.p_star + f.v_star * tau + f.half_a * tau * tau
        if f.recall_limit:
            e_ref = _saturate_rows(p_ref - p[lrows], f.recall_limit)
            u[lrows] = a_ref + g.kp_leader * e_ref + g.kv_leader * (v_ref - v[lrows])
        else:
            u[lrows] = a_ref + g.kp_leader * (p_ref - p[lrows]) + g.kv_leader * (v_ref - v[lrows])
        goal[lrows] = p_ref

    # Zhao's double-integrator stress law for the followers.
    frows = f.frows
    if _has_rows(frows):
        diag = f.diag
        e_off = f.off @ world_p
        e_p = diag * p[frows] + e_off
        e_v = diag * v[frows] + f.off_wv
        u[frows] = f.feed - (g.kp_follower * e_p + g.kv_follower * e_v) / diag
        goal[frows] = -e_off / diag  # the point where the stress term (Omega p)_i vanishes
        if f.recall:
            _recall_followers(f, frows, p, v, tau, u, goal)

    if not law.proposed:
        return _along_track(_saturate_rows(u, law.u_max), v, law.u_along), np.zeros(f.m)

    vl_a = f.vl_a
    vl_v = f.vl_v + vl_a * tau
    vl_p = f.vl_p + f.vl_v * tau + f.half_vl_a * tau * tau
    m = f.m
    others = f.others
    # The sensed pairs N_i (eq. 6) and their geometry once for every pair term (the same
    # arithmetic as each term's own). The barrier and the approach damping vanish beyond
    # d_agent, so they get only the close pairs: dropping exact-zero contributions leaves every
    # sum unchanged bit for bit.
    if others is not None and p.shape[1] == 2:
        # As sensed_pairs' brute-force search, keeping the differences it computes (its norm
        # over the last axis of length 2 is one addition, x0^2 + x1^2, in any order).
        grid = p[:, None, :] - world_p[None, :, :]
        norms = np.sqrt(np.add.reduce(grid * grid, axis=2))
        mask = (norms < f.radius) & others
        pi, pj = mask.nonzero()
        rel_p = grid[pi, pj]
        dist = norms[pi, pj]
    else:
        pi, pj = sensed_pairs(p, f.idx, world_p, f.alive, f.radius)
        rel_p = np.take(p, pi, axis=0) - np.take(world_p, pj, axis=0)  # np.take: a faster p[pi]
        dist = _row_norm(rel_p)
    rel_v = np.take(v, pi, axis=0) - np.take(world_v, pj, axis=0)
    close = (np.maximum(dist, D_FLOOR) < g.d_agent).nonzero()[0]
    # Separation: the potentials of eqs. 13-14, then the predictive obstacle steering and the
    # proximity-weighted approach damping (which are not potentials: they do not count in
    # |f_i^p|, the force the virtual leader slows down for).
    if close.size and g.lambda_ij != 0.0:
        f_pot = _interagent(rel_p[close], dist[close], pi[close], m, g.d_agent, g.apf_a, g.lambda_ij)
    else:
        f_pot = np.zeros_like(p, dtype=float)
    obstacles = f.obstacles
    if obstacles:
        xy = p[:, :2]
        known, gap = _disc_margins(obstacles, xy, f.discs)
    if f.obstacle_push:
        intent = v + g.intent_time * u  # where the agent is going plus where its target pulls it
        rows = _rows_within(len(obstacles), known, gap, law.agent_radius + g.d_react, m)
        f_pot += _obstacle_forces(
            p, v, obstacles, rows, law.agent_radius, g.d_react, g.apf_a, g.lambda_io, g.tangential, intent
        )
    f_vl = virtual_leader_forces(p, vl_p, g.d_vl, g.apf_a, g.lambda_iv)
    apf = _row_norm(f_pot + f_vl)
    steer = None
    if f.steer:
        speed = _row_norm(v[:, :2])
        steer = _steering(
            p, v, speed, obstacles, known, gap, law.agent_radius, g.steer_horizon, g.steer_margin, centre=vl_p
        )
    if f.detour:  # boundary following round an obstacle between the agent and its goal
        steer = np.zeros_like(p, dtype=float) if steer is None else steer
        rows = _rows_within(len(obstacles), known, gap, law.agent_radius + g.d_react, m)
        speed = _row_norm(v[:, :2])
        vl_speed = math.sqrt(vl_v[0] * vl_v[0] + vl_v[1] * vl_v[1])
        want = np.maximum(np.maximum(speed, vl_speed), 0.5 * law.v_max)
        radius, reach = law.agent_radius, g.d_react
        _add_detour(steer, p[:, :2], v[:, :2], goal, want, obstacles, rows, radius, reach, g.steer_margin, g.detour)
    # (without steering or detour: as adding zero steering, a new array with the same values)
    f_safe = f_pot + steer if steer is not None else f_pot + 0.0
    if close.size and g.k_damp != 0.0:
        f_safe += _damping(rel_p[close], dist[close], rel_v[close], pi[close], m, g.d_agent, g.k_damp)
    if pi.size and g.separation_horizon > 0.0:
        f_safe += _separation(rel_p, rel_v, pi, m, g.separation_horizon, g.separation_distance)
    # Velocity consensus with the sensed neighbours and the virtual leader (eq. 15's f_i^v,
    # sign corrected so that it damps).
    in_range = dist < g.sensing_range
    if not in_range.all():  # (radius > sensing_range: some pairs are only avoided, not matched)
        pi, rel_v = pi[in_range], rel_v[in_range]
    rel = _scatter_rows(pi, rel_v, m)
    f_rest = u + f_vl - g.c1 * rel - g.c_vl * (v - vl_v[None, :])
    # Prioritised saturation (eq. 18): separation gets the acceleration budget first, and the
    # tracking and consensus terms share what is left without pushing against it (their
    # component opposite the separation command is removed), so |u| <= u_max never clips
    # safety and a target behind an obstacle cannot cancel the avoidance.
    u_safe = _saturate_rows(f_safe, law.u_max)
    safe_norm = _row_norm(u_safe)
    s_hat = u_safe / np.maximum(safe_norm, 1e-12)[:, None]
    against = np.minimum(np.einsum("ij,ij->i", f_rest, s_hat), 0.0)
    f_rest = f_rest - against[:, None] * s_hat
    budget = np.maximum(law.u_max - safe_norm, 0.0)
    u_out = u_safe + _saturate_rows(f_rest, budget)
    if f.brake:  # stopping-distance constraint at obstacles, after everything else
        u_out = brake_constraint(
            u_out, p, v, obstacles, law.agent_radius, g.steer_margin, g.obstacle_brake, law.u_max, known, gap
        )
    return _along_track(u_out, v, law.u_along), apf


def _recall_followers(
    f: _Frame, frows, p: np.ndarray, v: np.ndarray, tau: float, u: np.ndarray, goal: np.ndarray
) -> None:
    """The followers' fallback to their own affine target (gain ``follower_recall``, not in the paper).

    Zhao's stress law has no absolute reference: it carries follower i to the point where its
    stress term vanishes, the affine image of its neighbours (eq. 22 for the neighbours' current
    positions). When the leaders are displaced or split (phase2: round both ends of a wall),
    that image extrapolates their spread (Zhao's 7-agent example weights some leaders by -2) and
    the followers fly off, tens to hundreds of metres. Every agent knows the broadcast A(t), b(t)
    (eq. 22), so a follower can compute its own target p_i* = A r_i + b: with e = |rest_i - p_i*|
    and d_r = ``follower_recall``, its command is blended towards eq. 21's navigational feedback
    on p_i* (as a leader's, with ``recall_limit``) with weight w = clip((e - d_r) / d_r, 0, 1),
    and so is the goal its detour steers round obstacles for. Rows with w = 0 keep Zhao's law
    bit for bit (in formation, where the rest point is the target, nothing changes).
    """
    g = f.g
    ps = f.fp_star + f.fv_star * tau + (0.5 * f.fa_star) * tau * tau
    vs = f.fv_star + f.fa_star * tau
    d_r = g.follower_recall
    w = np.clip((_row_norm(goal[frows] - ps) - d_r) / d_r, 0.0, 1.0)
    rows = w > 0.0
    if not rows.any():
        return
    e_ref = ps[rows] - p[frows][rows]
    if f.recall_limit:
        e_ref = _saturate_rows(e_ref, f.recall_limit)
    nav = f.fa_star[rows] + g.kp_leader * e_ref + g.kv_leader * (vs[rows] - v[frows][rows])
    sel = np.arange(p.shape[0])[frows][rows]
    wr = w[rows][:, None]
    u[sel] = u[sel] + wr * (nav - u[sel])
    goal[sel] = goal[sel] + wr * (ps[rows] - goal[sel])


def needs_affine(law: FormationLaw, index: int) -> bool:
    """Whether agent ``index`` needs the affine sample (A, b and derivatives) of each step.

    Leaders always (eq. 21); followers when the proposed law's ``follower_recall`` is on.
    """
    return bool(law.leader_mask[index]) or (law.proposed and law.gains.follower_recall > 0.0)


def _along_track(u: np.ndarray, v: np.ndarray, limits: tuple[float, float] | None) -> np.ndarray:
    """Deviation D19: the component of each command along its agent's velocity clipped to
    ``limits`` = (brake, accelerate) [m/s^2]; the perpendicular part (turning) is kept. None:
    ``u`` unchanged (the same array)."""
    if limits is None:
        return u
    speed = _row_norm(v)
    moving = speed > 1e-9
    e = np.where(moving[:, None], v / np.maximum(speed, 1e-12)[:, None], 0.0)
    along = np.einsum("ij,ij->i", u, e)
    clipped = np.clip(along, limits[0], limits[1])
    return u + (clipped - along)[:, None] * e


def limits_ok(law: FormationLaw) -> bool:
    """The law's limits pass the checks of saturate_norm / saturate_speed (else those raise)."""
    return law.u_max >= 0.0 and 0.0 <= law.v_min <= law.v_max and math.isfinite(law.v_min)


def accelerations(
    law: FormationLaw,
    idx: np.ndarray,
    p: np.ndarray,
    v: np.ndarray,
    world: WorldSample,
    ref: Reference,
    tau: float,
    ff: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Saturated control ``u_i`` (eq. 19/20) of the agents ``idx`` at state (p, v), time t_k + tau.

    Args:
        idx: (M,) global indices of the agents being evaluated.
        p, v: (M, d) their current (RK4 stage) position and velocity.
        world: held samples of all agents (rows ``idx`` are ignored in favour of p, v).
        ref: references sampled at t_k; extrapolated by ``tau`` to second order.
        ff: (M, d) feed-forward of the neighbours' accelerations in Zhao's law for these agents
            (see :func:`zhao_feed_forward`); None computes it unfiltered from ``world.a``.
    Returns:
        (u (M, d), |f_i^p| (M,)).

    Raises:
        formation_core.errors.FormationError: a non-finite command (NaN or inf in the inputs)
            or invalid limits (as :func:`~formation_core.integrate.saturate_norm`).
    """
    idx = np.asarray(idx, dtype=np.intp)
    p = np.asarray(p, dtype=float)
    v = np.asarray(v, dtype=float)
    if not limits_ok(law):
        saturate_norm(np.zeros((1, p.shape[1])), law.u_max)  # raises the limit's error
    u, apf = _accelerations(_frame(law, idx, world, ref, ff), p, v, float(tau))
    if not _all_finite(u):
        saturate_norm(u, law.u_max)  # raises naming the non-finite command
    return u, apf


def step_agents(
    law: FormationLaw,
    idx: np.ndarray,
    world: WorldSample,
    ref: Reference,
    dt: float,
    ff_prev: np.ndarray | None = None,
) -> StepResult:
    """One local-planning step of the agents ``idx`` (Algorithm 1): RK4 over [t_k, t_k + dt].

    The agent's own state evolves through the four RK4 stages (eqs. 16-17); the neighbours are
    dead-reckoned from their samples (the only thing a distributed agent can know) and the
    references are extrapolated. The velocity is then held within [v_min, v_max] (eq. 18).

    Args:
        ff_prev: (M, d) the agents' filtered feed-forward of the previous step (zeros if None).

    The stages are :func:`~formation_core.integrate.rk4_step_with_slope`'s arithmetic on the
    stacked state (p, v), computed once per step what the stages share (:class:`_Frame`); an
    unusual input (non-finite state or command, invalid limits) goes through the checked
    functions instead, which raise FormationError exactly as before.
    """
    idx = np.asarray(idx, dtype=np.intp)
    p0 = world.p[idx]
    v0 = world.v[idx]
    if ff_prev is None:
        ff_prev = np.zeros_like(p0)
    ff = filtered_feed_forward(law, idx, world.a, ff_prev)
    h = float(dt)
    x = _pair(p0, v0)
    if limits_ok(law) and math.isfinite(h) and _all_finite(x):
        frame = _frame(law, idx, world, ref, ff)
        u0, apf0 = _accelerations(frame, p0, v0, 0.0)
        k1 = _pair(v0, u0)
        x2 = x + 0.5 * h * k1
        k2 = _pair(x2[1], _accelerations(frame, x2[0], x2[1], 0.5 * h)[0])
        x3 = x + 0.5 * h * k2
        k3 = _pair(x3[1], _accelerations(frame, x3[0], x3[1], 0.5 * h)[0])
        x4 = x + h * k3
        k4 = _pair(x4[1], _accelerations(frame, x4[0], x4[1], h)[0])
        slope = (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
        x1 = x + h * slope
        if _all_finite(x1) and _all_finite(apf0):
            v1 = x1[1]
            if not _speed_within(v1, law.v_min, law.v_max):
                v1 = saturate_speed(v1, law.v_min, law.v_max)
            return StepResult(p=x1[0], v=v1, a_eff=slope[1], u=u0, apf_force=apf0, ff=ff)
    return _step_agents_checked(law, idx, world, ref, h, ff, p0, v0)


def _pair(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.stack((a, b))`` of two float arrays of one shape (a copy of each, faster)."""
    out = np.empty((2, *a.shape))
    out[0] = a
    out[1] = b
    return out


def _step_agents_checked(
    law: FormationLaw,
    idx: np.ndarray,
    world: WorldSample,
    ref: Reference,
    dt: float,
    ff: np.ndarray,
    p0: np.ndarray,
    v0: np.ndarray,
) -> StepResult:
    """:func:`step_agents` through the checked functions (they raise on what the fast path refused)."""
    u0, apf0 = accelerations(law, idx, p0, v0, world, ref, 0.0, ff)

    def rhs(tau: float, x: np.ndarray) -> np.ndarray:
        if tau == 0.0 and np.array_equal(x[0], p0) and np.array_equal(x[1], v0):
            return np.stack((x[1], u0))
        u, _ = accelerations(law, idx, x[0], x[1], world, ref, tau, ff)
        return np.stack((x[1], u))

    x1, slope = rk4_step_with_slope(rhs, 0.0, np.stack((p0, v0)), dt)
    v1 = saturate_speed(x1[1], law.v_min, law.v_max)
    return StepResult(p=x1[0], v=v1, a_eff=slope[1], u=u0, apf_force=apf0, ff=ff)
