"""With no virtual leader left: the reference agents fly on, bounded, then a safe end.

The virtual leader (eq. 12) owns the maneuver clock and, through the planner, the affine
reference A(tau), b(tau) (eq. 22) the leaders track. When every virtual-leader replica has
fallen silent, an agent keeps flying the last plan for a bounded time ``dead_reckon`` [s]: the
virtual leader's last sample dead-reckoned at constant acceleration, the last affine sample
Taylor-advanced (:func:`formation_core.agent.advance_affine`, as a real-time agent ages every
sample). At ``t_end = t_last + dead_reckon`` it freezes that reference and flies the scenario's
safe end (``safe_end:`` in the scenario, :class:`SafeEnd`), a rigid motion of the whole picture
(formation targets ``A r_i + b`` and the virtual leader, the centroid ``A r_bar + b``, together),
so the last formation is held:

* ``straight`` — straight and level: everything translates at the virtual leader's velocity at
  ``t_end``; A is held, its derivatives are zero.
* ``loiter`` — a circle of ``radius`` [m] turned ``left`` (counter-clockwise) or ``right`` at the
  virtual leader's speed at ``t_end``: everything turns rigidly about the circle's centre (beside
  the virtual leader, on the side of the turn), so the formation keeps its shape and its
  orientation relative to the flight direction (``A(t) = R(omega s) A_end``).

Both are deterministic functions of the last samples and time, so every agent of a lockstep
swarm computes the same reference without talking to anyone. Equations are those of the seed
paper, "Affine Formation Maneuver Control for Multi-Agent Based on Optimal Flight System"
(Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from formation_core.agent import advance_affine, advance_point
from formation_core.maneuver import AffineSample

#: The safe ends a scenario may choose (``safe_end.kind``).
KINDS = ("straight", "loiter")
#: Turn directions of a loiter circle (``safe_end.turn``): left = counter-clockwise seen from above.
TURNS = ("left", "right")
#: Default loiter radius [m]: well above a fixed-wing's minimum turn radius at the scenarios' speeds.
DEFAULT_RADIUS = 300.0


@dataclass(frozen=True)
class SafeEnd:
    """What a swarm without a virtual leader flies once the dead-reckoning bound has passed."""

    kind: str = "straight"
    radius: float = DEFAULT_RADIUS
    turn: str = "left"

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind: must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.turn not in TURNS:
            raise ValueError(f"turn: must be one of {', '.join(TURNS)}, got {self.turn!r}")
        if not 0.0 < self.radius < math.inf:
            raise ValueError(f"radius: must be a finite number > 0, got {self.radius!r}")

    def to_spec(self) -> dict:
        """The scenario mapping of this safe end (``load_scenario`` reads it back)."""
        spec: dict = {"kind": self.kind}
        if self.kind == "loiter":
            spec.update(radius=float(self.radius), turn=self.turn)
        return spec

    def describe(self) -> str:
        if self.kind == "straight":
            return "straight and level"
        return f"a loiter circle of {self.radius:g} m to the {self.turn}"


@dataclass(frozen=True)
class LeaderlessReference:
    """The reference of an agent whose virtual leader fell silent after the sample at ``vl_t``.

    ``vl_p``, ``vl_v``, ``vl_a``: that virtual-leader sample; ``affine``: the last affine
    sample (an :class:`~formation_core.maneuver.AffineSample`), stamped ``affine_t`` (None: the
    agent holds none, a follower); ``dead_reckon`` [s]: how long the last plan is flown on before
    the safe end."""

    vl_t: float
    vl_p: np.ndarray
    vl_v: np.ndarray
    vl_a: np.ndarray
    affine: AffineSample | None
    affine_t: float
    dead_reckon: float
    safe_end: SafeEnd

    @property
    def t_end(self) -> float:
        """When the safe end begins [s, scenario time]."""
        return self.vl_t + self.dead_reckon

    def in_safe_end(self, t: float) -> bool:
        return t > self.t_end

    def virtual_leader(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The virtual leader's position, velocity and acceleration at scenario time ``t``."""
        if t <= self.t_end:
            p, v = advance_point(self.vl_p, self.vl_v, self.vl_a, t - self.vl_t)
            return p, v, np.array(self.vl_a, dtype=float)
        p_e, v_e = advance_point(self.vl_p, self.vl_v, self.vl_a, self.dead_reckon)
        s = t - self.t_end
        if self.safe_end.kind == "straight":
            return p_e + v_e * s, v_e.copy(), np.zeros_like(v_e)
        c, omega = self._circle(p_e, v_e)
        rot, rot_dot, rot_ddot = _rotation(omega, s, p_e.size)
        rel = p_e - c
        return c + rot @ rel, rot_dot @ rel, rot_ddot @ rel

    def affine_at(self, t: float) -> AffineSample | None:
        """The affine sample at scenario time ``t`` (None when the agent holds none)."""
        if self.affine is None:
            return None
        if t <= self.t_end:
            return advance_affine(self.affine, t - self.affine_t)
        end = advance_affine(self.affine, self.t_end - self.affine_t)
        p_e, v_e = advance_point(self.vl_p, self.vl_v, self.vl_a, self.dead_reckon)
        s = t - self.t_end
        zeros_a = np.zeros_like(end.A)
        if self.safe_end.kind == "straight":
            w = v_e[: end.b.size]
            return AffineSample(A=end.A, b=end.b + w * s, dA=zeros_a, db=w.copy(), ddA=zeros_a, ddb=np.zeros_like(w))
        c, omega = self._circle(p_e, v_e)
        c = c[: end.b.size]
        rot, rot_dot, rot_ddot = _rotation(omega, s, end.b.size)
        rel = end.b - c
        return AffineSample(
            A=rot @ end.A,
            b=c + rot @ rel,
            dA=rot_dot @ end.A,
            db=rot_dot @ rel,
            ddA=rot_ddot @ end.A,
            ddb=rot_ddot @ rel,
        )

    def _circle(self, p_e: np.ndarray, v_e: np.ndarray) -> tuple[np.ndarray, float]:
        """The loiter circle's centre (in the horizontal plane, beside ``p_e`` on the side of the
        turn) and the signed turn rate omega = +-|v|/radius [rad/s] (+: counter-clockwise)."""
        speed = float(np.hypot(v_e[0], v_e[1]))
        sign = 1.0 if self.safe_end.turn == "left" else -1.0
        if speed < 1e-9:  # no heading to turn from: hold the place (a stopped reference)
            return p_e.copy(), 0.0
        left = np.zeros_like(p_e)
        left[0], left[1] = -v_e[1] / speed, v_e[0] / speed
        radius = self.safe_end.radius
        return p_e + sign * radius * left, sign * speed / radius


def _rotation(omega: float, s: float, dim: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """R(omega s) about the vertical axis (the first two coordinates) and its first two time
    derivatives, as ``dim x dim`` matrices."""
    c, si = math.cos(omega * s), math.sin(omega * s)
    rot, rot_dot, rot_ddot = np.eye(dim), np.zeros((dim, dim)), np.zeros((dim, dim))
    rot[:2, :2] = [[c, -si], [si, c]]
    rot_dot[:2, :2] = omega * np.array([[-si, -c], [c, -si]])
    rot_ddot[:2, :2] = -omega * omega * np.array([[c, -si], [si, c]])
    return rot, rot_dot, rot_ddot
