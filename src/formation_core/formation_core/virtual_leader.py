"""Virtual leader (eq. 12, section 3.2 last paragraph, Algorithm 2's ``u_vl``).

The virtual leader owns the *maneuver clock*. It moves along the centroid of the planned
configurations, ``c(tau) = A(tau) r_bar + b(tau)`` (the centroid of ``p*`` because the map is
affine), where the maneuver time ``tau`` advances at the speed scale ``s = dtau/dt``. As the
largest potential-field force reported by the agents grows, ``s`` drops towards ``s_min``::

    s_target = s_min + (1 - s_min) / (1 + (F_max / F_ref)^2),   |ds/dt| <= rate

and the affine planner evaluates the maneuver at ``tau`` with derivatives scaled by ``s``, so the
whole formation — leaders' targets included — slows down while agents squeeze past obstacles
(the local-minimum mitigation the paper asks for; it gives no formula). ``s_min > 0`` keeps the
fixed-wing aircraft above stall speed.

The paper also says the virtual leader *starts* at the leaders' centroid (section 3.1), while
agents start at random: the offset between the two is blended out with a quintic smoothstep
over ``join_time`` so position, velocity and acceleration stay continuous.

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_core.gains import ControllerGains


@dataclass(frozen=True)
class VirtualLeaderSample:
    """Virtual-leader state at one tick (what virtual_leader_node publishes)."""

    t: float
    tau: float  # maneuver time [s]
    speed_scale: float  # dtau/dt [-]
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    max_force: float  # F_max that set the speed scale [m/s^2]


def _smoothstep_down(x: float) -> tuple[float, float, float]:
    """1 - (10x^3 - 15x^4 + 6x^5) on [0, 1] and its first two derivatives in x.

    Float exponents (Python computes ``x**3`` as ``pow(x, 3.0)`` anyway): the compiled tick loop
    (formation_core.kernels) compiles this very function, and numba evaluates an integer power
    by repeated multiplication, which may round differently.
    """
    if x >= 1.0:
        return 0.0, 0.0, 0.0
    x = max(x, 0.0)
    s = 10.0 * x**3.0 - 15.0 * x**4.0 + 6.0 * x**5.0
    ds = 30.0 * x**2.0 - 60.0 * x**3.0 + 30.0 * x**4.0
    dds = 60.0 * x - 180.0 * x**2.0 + 120.0 * x**3.0
    return 1.0 - s, -ds, -dds


class VirtualLeader:
    """Advances the maneuver clock and publishes the virtual leader, one tick at a time.

    Args:
        maneuver: :class:`formation_core.maneuver.Maneuver`.
        nominal: (N, d) nominal configuration r.
        gains: reads ``vl_s_min``, ``vl_force_ref``, ``vl_rate``, ``vl_join_time``.
        start_centroid: (d,) where it starts (the leaders' initial centroid), or None to start
            on the planned centroid.
        adaptive: False keeps ``s = 1`` (the affine baseline, whose maneuver never slows).
    """

    def __init__(
        self,
        maneuver,
        nominal: np.ndarray,
        gains: ControllerGains,
        start_centroid: np.ndarray | None = None,
        adaptive: bool = True,
    ) -> None:
        self.maneuver = maneuver
        self.r_bar = np.asarray(nominal, dtype=float).mean(axis=0)
        self.gains = gains
        self.adaptive = adaptive
        self.tau = 0.0
        self.s = 1.0
        c0, _, _ = self.planned_centroid(0.0, 1.0)
        self.offset = np.zeros_like(c0) if start_centroid is None else np.asarray(start_centroid, float) - c0

    def planned_centroid(self, tau: float, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """c(tau) and its time derivatives when tau advances at rate s (ds/dt neglected)."""
        sample = self.maneuver.time_warped(tau, s)
        p = sample.A @ self.r_bar + sample.b
        v = sample.dA @ self.r_bar + sample.db
        a = sample.ddA @ self.r_bar + sample.ddb
        return p, v, a

    def target_scale(self, max_force: float) -> float:
        """s_target for the largest reported potential-field force."""
        g = self.gains
        ratio = max_force / g.vl_force_ref
        return g.vl_s_min + (1.0 - g.vl_s_min) / (1.0 + ratio * ratio)

    def tick(self, t: float, dt: float, forces: np.ndarray) -> VirtualLeaderSample:
        """The sample for time t (tick k), given the agents' reported |f_i^p|; then advance tau.

        ``forces`` holds the forces of the agents alive at tick k (empty: no slowdown).
        """
        forces = np.asarray(forces, dtype=float).ravel()
        finite = np.isfinite(forces)
        if not finite.all():
            forces = forces[finite]
        max_force = float(np.maximum.reduce(forces)) if forces.size else 0.0
        if self.adaptive:
            target = self.target_scale(max_force)
            step = self.gains.vl_rate * dt
            # np.clip(target, s - step, s + step) on floats (step >= 0, target finite)
            self.s = float(min(max(target, self.s - step), self.s + step))
        p, v, a = self.planned_centroid(self.tau, self.s)
        join = self.gains.vl_join_time
        if join > 0.0 and np.any(self.offset):
            w, dw, ddw = _smoothstep_down(t / join)
            p = p + w * self.offset
            v = v + (dw / join) * self.offset
            a = a + (ddw / join**2) * self.offset
        sample = VirtualLeaderSample(t=t, tau=self.tau, speed_scale=self.s, p=p, v=v, a=a, max_force=max_force)
        self.tau += self.s * dt
        return sample
