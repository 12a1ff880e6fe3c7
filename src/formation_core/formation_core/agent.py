"""One UAV's onboard controller, as an agent node runs it (ROS-free).

It holds the agent's own state and, once per step, assembles what the agent knows — held
neighbour samples, obstacles, the virtual leader and, for a leader, the affine sample — into the
arrays of :mod:`formation_core.control`, checks collisions exactly as the batch simulator does,
and runs one RK4 local-planning step (Algorithm 1). The batch simulator and this class call
the same functions with the same inputs, which is what makes a lockstep run reproduce a batch
run to rounding.

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from formation_core.control import FormationLaw, Reference, WorldSample, needs_affine, step_agents
from formation_core.metrics import detect_collisions
from formation_core.obstacles import ObstacleField


@dataclass(frozen=True)
class NeighbourSample:
    """What agent i holds of agent j for one step (0-based index j)."""

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    crashed: bool


def advance_affine(sample, age: float):
    """An affine sample (A, b and derivatives) Taylor-advanced by ``age`` seconds (second order).

    A real-time leader receives the planner's sample some milliseconds after its stamp; it
    integrates from its own state time, so it first ages the reference to that time."""
    from formation_core.maneuver import AffineSample

    h = float(age)
    return AffineSample(
        A=sample.A + sample.dA * h + 0.5 * sample.ddA * h * h,
        b=sample.b + sample.db * h + 0.5 * sample.ddb * h * h,
        dA=sample.dA + sample.ddA * h,
        db=sample.db + sample.ddb * h,
        ddA=sample.ddA,
        ddb=sample.ddb,
    )


def advance_point(p: np.ndarray, v: np.ndarray, a: np.ndarray, age: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity of a sample dead-reckoned ``age`` seconds at constant acceleration."""
    return p + v * age + 0.5 * a * age * age, v + a * age


class LocalAgent:
    """The controller of agent ``index`` (0-based) in a formation of ``n`` agents.

    Attributes:
        p, v: own position and velocity at the current step.
        a: effective acceleration over the previous step (what it reports).
        u: saturated command at the start of the previous step.
        apf_force: |f_i^p| at the start of the previous step.
        crashed: True once it collided (it then stops and no longer tracks).
    """

    def __init__(self, index: int, nominal: np.ndarray, p0: np.ndarray, v0: np.ndarray, agent_radius: float) -> None:
        self.index = int(index)
        self.nominal = np.asarray(nominal, dtype=float)
        self.n, self.dim = self.nominal.shape
        self.agent_radius = float(agent_radius)
        self.p = np.array(p0, dtype=float)
        self.v = np.array(v0, dtype=float)
        self.a = np.zeros(self.dim)
        self.u = np.zeros(self.dim)
        self.apf_force = 0.0
        self.ff = np.zeros(self.dim)
        self.crashed = False
        #: Emulate crashes from the samples (the ideal plant). An agent flying a real or
        #: simulated aircraft (plant: external) sets this False: its aircraft reports its own
        #: crash, and a near miss seen in delayed samples must not ground an aircraft that flies on.
        self.simulate_crashes = True
        self.last_seen: dict[int, NeighbourSample] = {}

    def world(self, others: Mapping[int, NeighbourSample], affine=None) -> WorldSample:
        """Held samples of everyone as arrays.

        Agents without a sample this step are not alive (not sensed, not avoided). Where they
        stand in the arrays matters still: a follower's stress term (Zhao's law) sums over
        them. With the step's affine sample ``affine`` they stand at their place in the
        formation, ``p_j* = A r_j + b`` moving at ``v_j* = dA r_j + db`` (eq. 22 of "Affine
        Formation Maneuver Control for Multi-Agent Based on Optimal Flight System"): the
        position the formation expects, so a neighbour never heard (asymmetric discovery on a
        lossy link) or silent for seconds cannot drag the follower away, until the planner's
        re-plan removes it from the stress matrix. Without one, its last known sample stays,
        frozen; one never heard stays at the origin. Real-time agents pass the latest affine
        sample whatever their role. In lockstep only an agent the virtual leader dropped lacks
        a sample; followers there pass none (frozen, as before, so the run stays the batch
        run's), and a leader's law reads no neighbour position outside the sensed (alive) set.
        """
        p = np.zeros((self.n, self.dim))
        v = np.zeros((self.n, self.dim))
        a = np.zeros((self.n, self.dim))
        alive = np.zeros(self.n, dtype=bool)
        silent = [j for j in range(self.n) if j != self.index and j not in others]
        if silent and affine is not None:
            r = self.nominal[silent]
            p[silent] = r @ affine.A.T + affine.b
            v[silent] = r @ affine.dA.T + affine.db
        else:
            for j in silent:
                if j in self.last_seen:
                    p[j] = self.last_seen[j].p
        for j, s in others.items():
            if j == self.index:
                continue
            self.last_seen[j] = s
            p[j], v[j], a[j], alive[j] = s.p, s.v, s.a, not s.crashed
        p[self.index], v[self.index], a[self.index] = self.p, self.v, self.a
        alive[self.index] = not self.crashed
        return WorldSample(p=p, v=v, a=a, alive=alive)

    def crash(self) -> None:
        self.crashed = True
        self.v = np.zeros(self.dim)
        self.a = np.zeros(self.dim)
        self.u = np.zeros(self.dim)
        self.apf_force = 0.0

    def step(
        self,
        law: FormationLaw,
        others: Mapping[int, NeighbourSample],
        affine,
        vl_p: np.ndarray,
        vl_v: np.ndarray,
        vl_a: np.ndarray,
        obstacles: ObstacleField,
        t: float,
        dt: float,
    ) -> None:
        """Advance one step from the samples of step k (time t) to step k + 1.

        Args:
            others: held samples of the other agents for step k, by 0-based index.
            affine: affine sample (A, b, dA, db, ddA, ddb) of step k; required for leaders.

        Every agent colliding at t — this one or others — is crashed first, exactly as the batch
        simulator does, so the others stop sensing it within the same step.
        """
        if self.crashed:
            return
        world = self.world(others, affine)
        if self.simulate_crashes:
            hit = self.collided(world, obstacles, t)
            if self.index in hit:
                self.crash()
                return
            alive = world.alive.copy()
            alive[hit] = False
            world = WorldSample(p=world.p, v=world.v, a=world.a, alive=alive)
        r = self.nominal[self.index]
        p_star = np.zeros((self.n, self.dim))
        v_star = np.zeros((self.n, self.dim))
        a_star = np.zeros((self.n, self.dim))
        if needs_affine(law, self.index):
            if affine is None:
                raise ValueError("affine: the agent needs the affine sample of the step (a leader, or follower_recall)")
            p_star[self.index] = affine.A @ r + affine.b
            v_star[self.index] = affine.dA @ r + affine.db
            a_star[self.index] = affine.ddA @ r + affine.ddb
        ref = Reference(p_star, v_star, a_star, vl_p, vl_v, vl_a, tuple(obstacles.active_at(t)))
        res = step_agents(law, np.array([self.index]), world, ref, dt, self.ff[None, :])
        self.p, self.v, self.a, self.ff = res.p[0], res.v[0], res.a_eff[0], res.ff[0]
        self.u, self.apf_force = res.u[0], float(res.apf_force[0])

    def collided(self, world: WorldSample, obstacles: ObstacleField, t: float) -> list[int]:
        """Indices of every agent the sample at ``t`` shows colliding (same test as the batch run)."""
        out: set[int] = set()
        for kind, i, j in detect_collisions(world.p, world.alive, obstacles, t, self.agent_radius):
            out.add(int(i))
            if kind == "agent":
                out.add(int(j))
        return sorted(out)
