"""Separation between the *aircraft*, on their measured states (deviation D21).

With plan tracking (deviation D20, :mod:`formation_core.tracking`) the agents of "Affine
Formation Maneuver Control for Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024,
14(6), 2292, DOI 10.3390/app14062292) share and repel their *plans*: the potentials of eqs.
13-15 and the predictive separation (docs/algorithm.md, section 5) keep the plans apart, while
the aircraft, pushed off their plans by gusts, may pass close to each other. This term acts on
what the aircraft do: each agent adds to its tracking command a repulsion from its neighbours'
*measured* aircraft, computed from the measured relative state of each pair,

    r = p_i - p_j,  d = |r|,  n = r / d,  w = -(v_i - v_j) . n   (closing speed, > 0 closing)

and made of two parts, both along n, both reciprocal (agent j runs the same rule on -r):

* **braking** (a stopping-distance barrier on the pair, delayed by the aircraft's lag): two
  aircraft closing at w that start to decelerate their relative motion only after the lag
  ``lag`` (the aircraft's acceleration follows its command with a lag, D20) have closed by
  w lag meanwhile; a relative deceleration of w^2 / (2 h) then stops them at ``d_min`` (two agent
  radii: contact) with h = d - d_min - w lag the room left. Each agent takes half of it, less
  its value where the predicted distance d - w lag enters ``d_act`` (h_act = d_act - d_min), so
  that the push starts from zero (continuous in the states):

      b = (w_+^2 / 4) (1 / h - 1 / h_act)    (0 < h <= h_act),     the full bound when h <= 0;

* **proximity** (a ramp, for pairs that sit close without closing, e.g. each aircraft displaced
  from its plan towards the other): ``u_max (d_act - d) / (d_act - d_min)``, clipped to
  [0, u_max], zero from ``d_act`` (the distance at which the term starts to act) outward and
  u_max at contact.

The sum ``min(b + ramp, u_max) n`` over the neighbours closer than ``d_act`` or closing
towards it is saturated to ``u_max`` (eq. 18's bound, D7) and given priority over the plan's
acceleration and the tracking pull onto the plan as D12 gives it over the law's tracking:
the rest's component opposite the separation command is removed and the rest shares the
budget left (:func:`prioritised`). Far apart (no neighbour within ``d_act`` and none closing
into it within the lag) the term is exactly zero and the command is the D20 command, bit for
bit. ``d_act = 0`` switches it off.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from formation_core.obstacles import ObstacleField

#: Room below which the braking part is taken as unbounded (then saturated) [m].
MIN_ROOM = 1e-3


@dataclass(frozen=True)
class MeasuredSeparation:
    """The aircraft-on-aircraft separation of deviation D21 (see the module docstring).

    Attributes:
        d_act: the distance at which the term starts to act [m]; 0: off; else > ``d_min``.
        d_min: the distance the braking stops a pair at, and the ramp's full push [m] (> 0):
            two agent radii (the collision distance of the record's count).
        lag: the aircraft's acceleration lag the braking allows for [s] (>= 0).
        u_max: bound on the term's norm [m/s^2] (> 0): eq. 18's u_max.
        u_along: the aircraft's along-track envelope (brake < 0 < accelerate) [m/s^2] (the
            scenario's ``limits.u_along``, D19): a push beyond it is turned sideways (see the
            module docstring); None: the push as it is.
    """

    d_act: float = 0.0
    d_min: float = 1.0
    lag: float = 0.0
    u_max: float = 1.0
    u_along: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name, strict in (("d_act", False), ("d_min", True), ("lag", False), ("u_max", True)):
            value = getattr(self, name)
            ok = isinstance(value, (int, float)) and math.isfinite(value) and (value > 0.0 if strict else value >= 0.0)
            if not ok:
                bound = "> 0" if strict else ">= 0"
                raise ValueError(f"measured separation: {name} must be a finite number {bound}, got {value!r}")
        if self.d_act > 0.0 and self.d_act <= self.d_min:
            raise ValueError(
                f"measured separation: d_act ({self.d_act:g} m) must exceed d_min ({self.d_min:g} m), or be 0 (off)"
            )
        if self.u_along is not None:
            ok = len(self.u_along) == 2 and all(isinstance(x, (int, float)) and math.isfinite(x) for x in self.u_along)
            if not ok or not self.u_along[0] < 0.0 < self.u_along[1]:
                raise ValueError(
                    f"measured separation: u_along must be (brake < 0, accelerate > 0) m/s^2, got {self.u_along!r}"
                )

    @property
    def active(self) -> bool:
        """True when the term acts (``d_act > 0``)."""
        return self.d_act > 0.0

    def pair(self, r: np.ndarray, rel_v: np.ndarray) -> float:
        """The push's magnitude on agent i from one neighbour, along ``r / |r|`` [m/s^2].

        ``r = p_i - p_j`` and ``rel_v = v_i - v_j`` (measured). 0 when the pair is farther than
        ``d_act`` and does not close into it within the lag, and when off."""
        if not self.active:
            return 0.0
        d = float(np.linalg.norm(r))
        if d < 1e-9:
            return self.u_max  # (direction undefined: the caller's fallback decides it)
        closing = max(-float(np.dot(rel_v, r)) / d, 0.0)
        if d - closing * self.lag >= self.d_act:
            return 0.0
        ramp = min(max((self.d_act - d) / (self.d_act - self.d_min), 0.0), 1.0) * self.u_max
        room = d - self.d_min - closing * self.lag
        full = self.d_act - self.d_min
        brake = self.u_max if room <= MIN_ROOM else 0.25 * closing * closing * (1.0 / room - 1.0 / full)
        return min(brake + ramp, self.u_max)

    def command(
        self,
        p: np.ndarray,
        v: np.ndarray,
        others: Iterable[tuple[np.ndarray, np.ndarray]],
        obstacles: ObstacleField | None = None,
        t: float = 0.0,
    ) -> np.ndarray:
        """``sat(sum_j pair_j n_j, u_max)``: the separation command of the aircraft at (p, v)
        from its neighbours' measured (p_j, v_j) [m/s^2] (zeros when off or far apart).

        ``obstacles`` (those active at ``t``): within ``d_act`` of the nearest one (clearance:
        signed distance less one agent radius, ``d_min / 2``) the command's component towards
        it is removed, so that one neighbour never pushes an aircraft into an obstacle."""
        p, v = np.asarray(p, dtype=float), np.asarray(v, dtype=float)
        out = np.zeros_like(p)
        if not self.active:
            return out
        for p_j, v_j in others:
            r = p - np.asarray(p_j, dtype=float)
            rel_v = v - np.asarray(v_j, dtype=float)
            push = self.pair(r, rel_v)
            if push == 0.0:
                continue
            d = float(np.linalg.norm(r))
            if d < 1e-9:  # coincident: push to the left of the relative velocity, else +y
                left = np.zeros_like(p)
                left[0], left[1] = -rel_v[1], rel_v[0]
                norm = float(np.linalg.norm(left))
                n_hat = left / norm if norm > 1e-9 else np.eye(p.size)[1]
            else:
                n_hat = r / d
            out = out + push * n_hat
        if self.u_along is not None and out.any():
            out = self._turned(out, v)
        if obstacles is not None and len(obstacles) and out.any():
            out = self._off_obstacles(out, p, obstacles, t)
        norm = float(np.linalg.norm(out))
        return out * (self.u_max / norm) if norm > self.u_max else out

    def _turned(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``u`` with its along-track part clipped to :attr:`u_along` and turned sideways,
        keeping its norm (see the module docstring); ``u`` itself within the envelope."""
        speed = float(np.linalg.norm(v[:2]))
        if speed < 1e-9:
            return u
        e = np.zeros_like(u)
        e[:2] = v[:2] / speed
        brake, accelerate = self.u_along  # type: ignore[misc]
        along = float(u @ e)
        clipped = min(max(along, brake), accelerate)
        if clipped == along:
            return u
        left = np.zeros_like(u)
        left[0], left[1] = -e[1], e[0]
        a_sym = max(-brake, accelerate)
        side = (u - along * e) + math.copysign(max(abs(along) - a_sym, 0.0), along) * left
        norm = float(np.linalg.norm(side))
        side = side / norm if norm > 1e-9 else math.copysign(1.0, along) * left
        lateral = math.sqrt(max(float(u @ u) - clipped * clipped, 0.0))
        return clipped * e + lateral * side

    def _off_obstacles(self, u: np.ndarray, p: np.ndarray, obstacles: ObstacleField, t: float) -> np.ndarray:
        """``u`` without its component into the nearest obstacle within reach (see :meth:`command`)."""
        closest, sd, index = obstacles.nearest(p[None, :2], t)
        if index[0] < 0 or float(sd[0]) - 0.5 * self.d_min >= self.d_act:
            return u
        towards = closest[0] - p[:2]
        dist = float(np.linalg.norm(towards))
        if dist < 1e-9:
            return u
        inward = np.zeros_like(u)
        inward[:2] = towards / dist if float(sd[0]) >= 0.0 else -towards / dist
        into = float(u @ inward)
        return u - into * inward if into > 0.0 else u


def prioritised(u_sep: np.ndarray, rest: np.ndarray, bound: float) -> np.ndarray:
    """``u_sep`` first, then ``rest`` without its component opposite ``u_sep``, saturated to
    the budget ``bound - |u_sep|`` (the prioritised saturation of deviation D12, here for the
    tracking command). ``u_sep`` zero: ``rest`` itself (the same array)."""
    s = float(np.linalg.norm(u_sep))
    if s == 0.0:
        return rest
    s_hat = u_sep / s
    against = min(float(np.dot(rest, s_hat)), 0.0)
    rest = rest - against * s_hat
    budget = max(bound - s, 0.0)
    r = float(np.linalg.norm(rest))
    if r > budget:
        rest = rest * (budget / r)
    return u_sep + rest
