"""Single-process batch simulator: every agent, the virtual leader and the planner in one loop.

It executes exactly the tick protocol of the distributed lockstep system (docs/architecture.md),
with the same core functions, so the two can be compared sample by sample:

1. tick k, time t_k: every live agent's held sample S_k = (p_k, v_k, a_{k-1}, |f^p|_{k-1});
2. the virtual leader reads the forces in S_k, sets the speed scale s_k and publishes
   (tau_k, s_k, p_vl, v_vl, a_vl) (eq. 12);
3. the planner publishes A(tau_k), b(tau_k) and their derivatives scaled by s_k (eq. 22);
4. collisions at t_k are detected; a colliding agent is crashed (it stops, no longer tracks,
   and the others stop sensing it);
5. every live agent runs one RK4 local-planning step from S_k (Algorithm 1) to S_{k+1}.

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).

A scenario with a ``sensors:`` block (formation_core.sensors) separates what the agents know
from what they are (:class:`_Sensing`): step 5 plans from each agent's navigation estimate (its
own, and the ones the others publish), the true state follows the commanded accelerations, and
the record holds the true track (metrics are on it). Such a scenario always flies the numpy
tick loop: the compiled kernels do not model sensors.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from formation_core.affine import check_formation
from formation_core.centroid_detour import plan_keyframes
from formation_core.control import FormationLaw, Reference, WorldSample, step_agents
from formation_core.errors import FormationError, InfeasibleFormation
from formation_core.integrate import _speed_within, saturate_speed
from formation_core.maneuver import Maneuver
from formation_core.metrics import detect_collisions
from formation_core.obstacles import ObstacleField
from formation_core.replan import replan
from formation_core.result import FlightRecord
from formation_core.sensors import NavigationFilter
from formation_core.virtual_leader import VirtualLeader


@dataclass(frozen=True)
class Plan:
    """Everything the planner derives once from a scenario (stress matrix, law, maneuver)."""

    law: FormationLaw
    maneuver: Maneuver
    nominal: np.ndarray
    leaders: list[int]


def build_law(scenario, stress: np.ndarray, leaders: list[int], method: str) -> FormationLaw:
    """The control law every agent runs: the planner's stress and leaders, the scenario's gains
    and limits. Agent nodes build theirs from the planner's message through this same function."""
    n = scenario.nominal.shape[0]
    mask = np.zeros(n, dtype=bool)
    mask[list(leaders)] = True
    gains = scenario.gains
    if not scenario.virtual_leader:  # no virtual leader: no attraction to it, no velocity matching
        gains = dataclasses.replace(gains, lambda_iv=0.0, c_vl=0.0)
    return FormationLaw(
        method=method,
        gains=gains,
        stress=stress,
        leader_mask=mask,
        u_max=scenario.u_max,
        u_along=getattr(scenario, "u_along", None),
        v_min=scenario.v_min,
        v_max=scenario.v_max,
        agent_radius=scenario.agent_radius,
    )


def make_plan(scenario, method: str, stress=None) -> Plan:
    """Check the formation (Lemmas 1-3) and build the control law of ``method``.

    Args:
        stress: optional precomputed (N, N) stress matrix (numpy or ``scipy.sparse``, e.g.
            from :mod:`formation_core.generators`). It is checked instead of computing one with
            :func:`~formation_core.affine.stress_matrix` (whose SDP is hopeless for thousands of
            agents); None (default) computes it, exactly as before.

    Raises:
        formation_core.errors.InfeasibleFormation: the failing lemma named.
    """
    report = check_formation(scenario.nominal, scenario.edges, scenario.leaders, stress=stress)
    law = build_law(scenario, report.stress, scenario.leaders, method)
    keyframes = plan_keyframes(scenario, method)  # D23: the virtual leader's detour, if switched on
    return Plan(law=law, maneuver=Maneuver(keyframes), nominal=scenario.nominal, leaders=list(scenario.leaders))


def affine_targets(nominal: np.ndarray, sample) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """p*, v*, a* of every agent from an affine sample (eq. 22 and its time derivatives)."""
    return nominal @ sample.A.T + sample.b, nominal @ sample.dA.T + sample.db, nominal @ sample.ddA.T + sample.ddb


def _replanned(scenario, law: FormationLaw, alive: np.ndarray, leaders: list[int]) -> tuple[FormationLaw, list[int]]:
    """The survivors' law after losses (formation_core.replan); the old one if none exists."""
    try:
        new = replan(scenario.nominal, scenario.edges, leaders, alive)
    except InfeasibleFormation:
        return law, leaders
    return build_law(scenario, new.stress, new.leaders, law.method), new.leaders


#: Backends of :func:`simulate`: the compiled kernels (formation_core.kernels) or numpy only.
BACKENDS = ("compiled", "numpy")


def default_backend() -> str:
    """The "compiled" backend when numba is installed, else "numpy"."""
    import importlib.util

    return "compiled" if importlib.util.find_spec("numba") is not None else "numpy"


def simulate(
    scenario,
    method: str = "proposed",
    progress: Callable[[int], None] | None = None,
    stress=None,
    backend: str | None = None,
) -> FlightRecord:
    """Fly ``scenario`` with ``method`` ("proposed" or "affine") and return the full record.

    Args:
        progress: called with the number of steps done since the last call (e.g. tqdm.update).
        stress: optional precomputed stress matrix, see :func:`make_plan`. Re-planning after
            losses still computes the survivors' stress itself (formation_core.replan).
        backend: "compiled" runs the tick loop in the numba kernels of
            :mod:`formation_core.kernels` (the same arithmetic and results, any number of
            agents) or raises :class:`~formation_core.errors.FormationError` naming what they
            cannot fly (never a silent fallback); "numpy" runs the reference implementation;
            None (:func:`default_backend`): compiled when the kernels can fly the scenario, else
            numpy, and ``record.meta["backend"]`` says which flew and why: ``"numpy (sensors)"``
            (the kernels do not model sensors; ``meta["sensing"]`` holds the RMS estimation
            errors), ``"numpy (recall)"`` (the proposed law with ``follower_recall`` or
            ``recall_limit``, D22), ``"numpy (along-track envelope)"`` (``limits.u_along``,
            D19). 2-D and 3-D states both fly compiled.
    """
    if backend is not None and backend not in BACKENDS:
        raise ValueError(f"backend: must be one of {BACKENDS}, got {backend!r}")
    plan = make_plan(scenario, method, stress)
    law = plan.law
    leaders = list(plan.leaders)
    nominal = plan.nominal
    n, d = nominal.shape
    steps = int(scenario.steps)
    dt = float(scenario.dt)
    field = ObstacleField(scenario.obstacles)
    vl = VirtualLeader(
        plan.maneuver,
        nominal,
        scenario.gains,
        start_centroid=scenario.p0[plan.leaders].mean(axis=0),
        adaptive=law.proposed and scenario.virtual_leader,
    )

    p = np.array(scenario.p0, dtype=float)
    v = np.array(scenario.v0, dtype=float)
    a = np.zeros_like(p)
    force = np.zeros(n)
    ff = np.zeros_like(p)
    alive = np.ones(n, dtype=bool)

    k_total = steps + 1
    rec_t = np.arange(k_total) * dt
    rec_p = np.empty((k_total, n, d))
    rec_v = np.empty((k_total, n, d))
    rec_u = np.zeros((k_total, n, d))
    rec_ps = np.empty((k_total, n, d))
    rec_vs = np.empty((k_total, n, d))
    rec_crashed = np.zeros((k_total, n), dtype=bool)
    rec_vl_p = np.empty((k_total, d))
    rec_vl_v = np.empty((k_total, d))
    rec_scale = np.empty(k_total)

    rec = (rec_p, rec_v, rec_u, rec_ps, rec_vs, rec_crashed, rec_vl_p, rec_vl_v, rec_scale)
    state = (p, v, a, force, ff, alive)
    sensing = _Sensing(scenario.sensors, p, v, dt) if getattr(scenario, "sensors", None) is not None else None
    flown = _backend_flown(backend, scenario, law, field, d, sensing is not None)
    if flown == "compiled":  # loaded (or compiled) before the clock starts, as the numpy code is imported
        fly = _CompiledFlight(scenario, law, leaders, nominal, plan.maneuver, vl, field, state, rec_t, rec)
    wall0 = time.perf_counter()
    if flown == "compiled":
        fly.run(progress)  # the numpy loop below is the reference
    else:
        for k in range(k_total):
            t = float(rec_t[k])
            vls = vl.tick(t, dt, force[alive])
            p_star, v_star, a_star = affine_targets(nominal, plan.maneuver.time_warped(vls.tau, vls.speed_scale))

            rec_p[k], rec_v[k], rec_ps[k], rec_vs[k] = p, v, p_star, v_star
            lost = False
            for kind, i, j in detect_collisions(p, alive, field, t, scenario.agent_radius):
                hit = [i, j] if kind == "agent" else [i]
                alive[hit] = False
                v[hit] = 0.0
                a[hit] = 0.0
                lost = True
            rec_crashed[k] = ~alive
            if lost:
                law, leaders = _replanned(scenario, law, alive, leaders)
            rec_vl_p[k], rec_vl_v[k], rec_scale[k] = vls.p, vls.v, vls.speed_scale
            if k == steps:
                break

            idx = np.flatnonzero(alive)
            if idx.size:
                if sensing is None:
                    world = WorldSample(p=p.copy(), v=v.copy(), a=a.copy(), alive=alive.copy())
                else:
                    p_est, v_est = sensing.observe(t, p, v, alive)
                    world = WorldSample(p=p_est, v=v_est, a=a.copy(), alive=alive.copy())
                ref = Reference(p_star, v_star, a_star, vls.p, vls.v, vls.a, tuple(field.active_at(t)))
                res = step_agents(law, idx, world, ref, dt, ff[idx])
                rows = slice(None) if idx.size == n else idx  # all alive: a view, not a scatter
                p_new, v_new = (res.p, res.v) if sensing is None else sensing.true_step(idx, p, v, res, law)
                p[rows], v[rows], a[rows], force[rows], ff[rows] = p_new, v_new, res.a_eff, res.apf_force, res.ff
                rec_u[k, rows] = res.a_eff
            if progress is not None:
                progress(1)
    rec_u[-1] = rec_u[-2] if k_total > 1 else rec_u[-1]
    wall = time.perf_counter() - wall0
    meta = {"scenario": scenario.name, "method": method, "agents": n, "wall_time_s": wall, "backend": flown}
    if sensing is not None:
        meta["sensing"] = sensing.summary()

    return flight_record(scenario, plan.leaders, nominal, rec_t, rec, meta)


def flight_record(scenario, leaders, nominal: np.ndarray, t: np.ndarray, rec: tuple, meta: dict) -> FlightRecord:
    """The :class:`FlightRecord` of a flown scenario from its per-tick arrays ``rec`` = (p, v, u,
    p*, v*, crashed, virtual-leader p, v, speed scale), as :func:`simulate` fills them (also the
    MAVLink chain's batch run, ``mavlink_bridge.batch``)."""
    p, v, u, p_star, v_star, crashed, vl_p, vl_v, speed_scale = rec
    return FlightRecord(
        t=t,
        p=p,
        v=v,
        u=u,
        p_star=p_star,
        v_star=v_star,
        crashed=crashed,
        leaders=list(leaders),
        vl_p=vl_p,
        vl_v=vl_v,
        speed_scale=speed_scale,
        obstacles=list(scenario.obstacles),
        nominal=nominal.copy(),
        edges=list(scenario.edges),
        agent_radius=float(scenario.agent_radius),
        tracking_tolerance=float(scenario.tracking_tolerance),
        meta=meta,
    )


class _Sensing:
    """The sensor model of the ideal plant: what each agent knows of the swarm (formation_core.sensors).

    One :class:`~formation_core.sensors.NavigationFilter` per agent estimates its state from
    noisy, delayed fixes and the true acceleration; the agents plan from the estimates (their
    own, and the ones the others publish, as the distributed agents do). The plant then moves
    the *true* state with what the agent commanded over the step: the planned change of
    velocity, and of position plus the true velocity's drift, ``p1 = p_plan + (p - p_est) +
    dt (v - v_est)``, ``v1 = v_plan + (v - v_est)`` (held within [v_min, v_max], eq. 18).
    With a perfect estimate this is the noise-free step exactly.
    """

    def __init__(self, spec, p0: np.ndarray, v0: np.ndarray, dt: float) -> None:
        n, d = p0.shape
        self.dt = float(dt)
        self.filters = [NavigationFilter(spec, i, d, dt) for i in range(n)]
        for i, f in enumerate(self.filters):
            f.reset(0.0, p0[i], v0[i])
        self.p_est, self.v_est = np.array(p0, dtype=float), np.array(v0, dtype=float)
        self._v_prev = np.array(v0, dtype=float)
        self._t_prev = 0.0
        self._sq = np.zeros(2)
        self._count = 0

    def observe(self, t: float, p: np.ndarray, v: np.ndarray, alive: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every live agent's estimate at tick t (true rows for the others); copies."""
        h = t - self._t_prev
        a_true = (v - self._v_prev) / h if h > 0.0 else np.zeros_like(v)
        for i in np.flatnonzero(alive):
            self.p_est[i], self.v_est[i] = self.filters[i].update(t, p[i], v[i], a_true[i])
        dead = ~alive
        self.p_est[dead], self.v_est[dead] = p[dead], v[dead]
        self._v_prev, self._t_prev = v.copy(), t
        if alive.any():
            self._sq += (
                float(np.sum((self.p_est[alive] - p[alive]) ** 2)),
                float(np.sum((self.v_est[alive] - v[alive]) ** 2)),
            )
            self._count += int(alive.sum())
        return self.p_est.copy(), self.v_est.copy()

    def true_step(self, idx: np.ndarray, p: np.ndarray, v: np.ndarray, res, law) -> tuple[np.ndarray, np.ndarray]:
        """The true (p, v) of the agents ``idx`` after the step ``res`` planned from the estimates."""
        p1 = res.p + (p[idx] - self.p_est[idx]) + self.dt * (v[idx] - self.v_est[idx])
        v1 = res.v + (v[idx] - self.v_est[idx])
        if not _speed_within(v1, law.v_min, law.v_max):
            v1 = saturate_speed(v1, law.v_min, law.v_max, fallback=res.v)
        return p1, v1

    def summary(self) -> dict[str, float]:
        """RMS estimation error over the flight (all live agents and ticks): position per
        agent [m] and velocity [m/s] (vector norms)."""
        count = max(self._count, 1)
        return {
            "position_rms_m": float(np.sqrt(self._sq[0] / count)),
            "velocity_rms_mps": float(np.sqrt(self._sq[1] / count)),
        }


def _recall_law(law: FormationLaw) -> bool:
    """formation_core.kernels.recall_law without importing the kernels (numba may be missing)."""
    return law.proposed and (law.gains.follower_recall > 0.0 or law.gains.recall_limit > 0.0)


def _numpy_only(law: FormationLaw, field: ObstacleField, dim: int, sensors: bool) -> tuple[str, str] | None:
    """(short tag, reason) of what only the numpy loop flies, or None when the kernels fly it all."""
    if sensors:
        return "sensors", "sensors: the kernels do not model sensors"
    if law.u_along is not None:
        return "along-track envelope", "limits.u_along: the along-track envelope (D19) is numpy-only"
    if _recall_law(law):
        return "recall", "gains.follower_recall / recall_limit: the followers' recall (D22) is numpy-only"
    try:
        from formation_core import kernels
    except ImportError:  # pragma: no cover
        return "numba", "numba is not installed"
    reason = kernels.unsupported(law, dim, field.obstacles)
    return None if reason is None else (reason.split(":")[0], reason)


def _backend_flown(backend: str | None, scenario, law: FormationLaw, field: ObstacleField, dim: int, sensors: bool):
    """``meta["backend"]`` of the flight: "compiled", "numpy" or "numpy (<why>)".

    ``backend="compiled"`` flies compiled or raises :class:`FormationError` naming what the
    kernels cannot do (never a silent fallback); None flies compiled when the kernels can and
    says why not otherwise; "numpy" is the reference, asked for.
    """
    if backend == "numpy":
        return "numpy (sensors)" if sensors else "numpy"
    why = _numpy_only(law, field, dim, sensors)
    if why is None:
        return "compiled"
    if backend == "compiled":
        raise FormationError(
            f"backend: 'compiled' cannot fly {getattr(scenario, 'name', 'this scenario')!r}: {why[1]} "
            "(backend='numpy' or the default flies it on the numpy reference)"
        )
    return "numpy" if why[0] == "numba" else f"numpy ({why[0]})"


class _CompiledFlight:
    """The tick loop of :func:`simulate` in :func:`formation_core.kernels._fly`, filling ``rec`` in place.

    The kernel returns to Python for what stays with the numpy code: the collisions it screens
    (detected exactly by :func:`~formation_core.metrics.detect_collisions`, then re-planning),
    a step it refuses (redone by :func:`~formation_core.control.step_agents`, which raises on a
    non-finite state) and, when ``progress`` is given, after every step to report it.
    Constructing it loads the compiled kernel (from numba's cache, or compiles it).
    """

    def __init__(self, scenario, law, leaders, nominal, maneuver, vl, field, state, rec_t, rec) -> None:
        from formation_core import kernels

        self.scenario, self.law, self.leaders, self.field = scenario, law, list(leaders), field
        self.state, self.rec_t, self.rec = state, rec_t, rec
        p = state[0]
        n, d = p.shape
        g = vl.gains
        self.vl_state = np.array([vl.tau, vl.s])
        vlp = np.array([g.vl_s_min, g.vl_force_ref, g.vl_rate, g.vl_join_time, 1.0 if vl.adaptive else 0.0])
        offset = np.ascontiguousarray(vl.offset, dtype=float)
        self.cur = (np.empty((n, d)), np.empty((n, d)), np.empty((n, d)), np.empty((3, d)))
        self.obstacles = kernels.encode_obstacles(field.obstacles)
        self.fp = kernels.law_parameters(law)
        self.law_arrays = kernels.law_arrays(law)
        maneuver_arrays = (maneuver._t, maneuver._y, maneuver._m, maneuver._coef)
        self.geometry = (
            *(np.ascontiguousarray(x, dtype=float) for x in maneuver_arrays),
            vl.r_bar,
            offset,
            vlp,
            np.ascontiguousarray(nominal, dtype=float),
        )
        self.kernels = kernels
        kernels.load(self._args(0, 0, 0))

    def _args(self, k: int, phase: int, stop: int) -> tuple:
        steps = self.rec_t.shape[0] - 1
        dt = float(self.scenario.dt)
        head = (k, phase, stop, steps, self.rec_t, dt, *self.state, self.vl_state, *self.cur)
        return (*head, *self.law_arrays, self.fp, *self.geometry, *self.obstacles, *self.rec)

    def run(self, progress: Callable[[int], None] | None) -> None:
        kernels, scenario, field = self.kernels, self.scenario, self.field
        p, v, a, force, ff, alive = self.state
        rec_t, rec_u = self.rec_t, self.rec[2]
        steps = rec_t.shape[0] - 1
        dt = float(scenario.dt)
        law, leaders = self.law, self.leaders
        k, phase = 0, 0
        while True:
            stop = k + 1 if progress is not None else steps + 1
            k, phase, status = kernels._fly(*self._args(k, phase, stop))
            if status == kernels.DONE:
                return
            if status == kernels.PAUSED:
                progress(1)
            elif status == kernels.SCREENED:
                lost = False
                for kind_, i, j in detect_collisions(p, alive, field, float(rec_t[k]), scenario.agent_radius):
                    hit = [i, j] if kind_ == "agent" else [i]
                    alive[hit] = False
                    v[hit] = 0.0
                    a[hit] = 0.0
                    lost = True
                if lost:
                    law, leaders = _replanned(scenario, law, alive, leaders)
                    self.law_arrays = kernels.law_arrays(law)
                phase = 2
            else:  # REFUSED: this tick's step with the numpy code
                t = float(rec_t[k])
                idx = np.flatnonzero(alive)
                world = WorldSample(p=p.copy(), v=v.copy(), a=a.copy(), alive=alive.copy())
                ps, vs, as_, vls = self.cur
                ref = Reference(ps.copy(), vs.copy(), as_.copy(), vls[0].copy(), vls[1].copy(), vls[2].copy(),
                                tuple(field.active_at(t)))  # fmt: skip
                res = step_agents(law, idx, world, ref, dt, ff[idx])
                p[idx], v[idx], a[idx], force[idx], ff[idx] = res.p, res.v, res.a_eff, res.apf_force, res.ff
                rec_u[k, idx] = res.a_eff
                k, phase = k + 1, 0
                if progress is not None:
                    progress(1)
