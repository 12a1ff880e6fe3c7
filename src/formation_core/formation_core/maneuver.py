"""Time-varying affine maneuver A(t), b(t) from keyframes (eq. 22).

The planned position of agent i is p_i*(t) = A(t) r_i + b(t) (eq. 22), so
the planned velocity and acceleration need the first two time derivatives
of A and b. The paper only says A(t), b(t) "are continuous of t"; this
module makes them C2 from keyframes {t, A, b}:

* Each entry of [A, b] is interpolated separately, segment by segment, by a
  quintic Hermite polynomial matching the keyframe values, knot slopes and
  knot second derivatives (a local scheme, not a global spline).
* Knot slopes are PCHIP-style (Fritsch-Carlson / Fritsch-Butland): the
  weighted harmonic mean of the neighbouring secants where they have the
  same sign, zero at local extrema and next to a flat segment, then limited
  to ``SLOPE_LIMIT`` = 2 times each neighbouring secant.
* Knot second derivatives are zero. This keeps C2 trivially (both segments
  have curvature 0 at the shared knot), reproduces constant and linear data
  exactly, and makes the monotonicity condition simple: on a segment
  normalised to s in [0, 1] with unit rise and end slopes a, b (in units of
  the secant), p'(s) = 30 s^2 (1-s)^2 + a (1-s)^2 (1 + 2s - 15 s^2)
  + b s^2 (1 + 2(1-s) - 15 (1-s)^2) is linear in (a, b), and is >= 0 at the
  four corners of [0, 2]^2 (at (2, 2) it equals 2 - 30 s^2 (1-s)^2 >= 1/8),
  hence on the whole box: every segment is monotone, so no entry leaves the
  range of its two keyframes (the largest such square is [0, 15/7]^2).
  A nonzero curvature estimate would need a 4-parameter monotonicity region
  and could not be limited per segment without breaking C2.

Consequences: an entry is exactly constant between equal keyframes; a
monotone run keeps a nonzero rate through its interior keyframes (a
fixed-wing formation never has to stop at a keyframe); b(t) = b0 + v t
sampled at any knots is reproduced exactly, with constant velocity v.

Outside the keyframes: before the first keyframe the first (A, b) is held
with zero derivatives (the plan starts at t_0; for t >= t_0 the derivatives
are the maneuver's own). After the last keyframe A is held and b continues
with its last knot velocity (constant-velocity cruise). The end slopes of
the A entries are zero so that A is C2 across the last keyframe (and across
the first); the end slopes of b use the one-sided three-point PCHIP formula,
so linear b stays exact up to and beyond the last keyframe.

Entrywise interpolation does not keep intermediate matrices in a group: a
rotation by theta in one segment shrinks the formation mid-way by up to
about 1 - cos(theta/2) (3.4 % for 30 deg) and a 180 deg turn passes through
A = 0. :class:`Maneuver` therefore checks A(t) along every segment and
rejects a segment on which it (nearly) collapses; split large rotations into
several keyframes (a 90 deg turn still shrinks the formation by 29 % mid-way).

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).

Zhao's stress law: S. Zhao, "Affine Formation Maneuver Control of Multiagent Systems",
IEEE Transactions on Automatic Control 63(12), 2018.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from formation_core.errors import ScenarioError

__all__ = [
    "AffineSample",
    "Keyframe",
    "Maneuver",
    "phase1_keyframes",
    "rotation",
    "scaling",
    "shear",
    "translation",
]

#: Knot slopes are limited to this multiple of each neighbouring secant (< 15/7, see module docstring).
SLOPE_LIMIT = 2.0
#: A matrix with a larger 2-norm condition number counts as singular.
SINGULAR_COND = 1e12
#: Samples per segment used to check that A(t) stays nonsingular between keyframes.
SEGMENT_SAMPLES = 65
#: Between keyframes the smallest singular value of A(t) must stay above this share of the
#: smaller of the two keyframes' values (else the formation nearly collapses mid-segment).
COLLAPSE_RATIO = 0.1


# --------------------------------------------------------------------------- value types


def _real(value: Any, field: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ScenarioError(field, f"must be a real number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ScenarioError(field, f"must be finite, got {out!r}")
    return out


def _array(value: Any, field: str, shape_text: str) -> np.ndarray:
    try:
        out = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(field, f"must be a numeric {shape_text} array, got {value!r}") from None
    return out


def _validate_fields(t: Any, A: Any, b: Any, where: str) -> tuple[float, np.ndarray, np.ndarray]:
    """Check one keyframe's fields, naming ``{where}.t`` / ``.A`` / ``.b`` in errors."""
    t_out = _real(t, f"{where}.t")
    a_out = _array(A, f"{where}.A", "(d, d)")
    if a_out.ndim != 2 or a_out.shape[0] != a_out.shape[1] or a_out.shape[0] not in (2, 3):
        raise ScenarioError(f"{where}.A", f"must be a (d, d) matrix with d = 2 or 3, got shape {a_out.shape}")
    if not np.isfinite(a_out).all():
        raise ScenarioError(f"{where}.A", f"must be finite, got {a_out.tolist()}")
    d = a_out.shape[0]
    b_out = _array(b, f"{where}.b", f"({d},)")
    if b_out.shape != (d,):
        raise ScenarioError(f"{where}.b", f"must have shape ({d},) to match A, got shape {b_out.shape}")
    if not np.isfinite(b_out).all():
        raise ScenarioError(f"{where}.b", f"must be finite, got {b_out.tolist()}")
    a_out.setflags(write=False)
    b_out.setflags(write=False)
    return t_out, a_out, b_out


@dataclass(frozen=True, eq=False)
class Keyframe:
    """Affine map (A, b) the formation must take at time t: p_i* = A r_i + b (eq. 22).

    Attributes:
        t: time [s].
        A: (d, d) matrix, d = 2 or 3 (stored as a read-only float array).
        b: (d,) translation [m].
    """

    t: float
    A: np.ndarray
    b: np.ndarray

    def __post_init__(self) -> None:
        t, A, b = _validate_fields(self.t, self.A, self.b, "keyframe")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "b", b)

    @property
    def dim(self) -> int:
        return int(self.A.shape[0])


@dataclass(frozen=True, eq=False)
class AffineSample:
    """A(t), b(t) and their first two time derivatives.

    From :meth:`Maneuver.evaluate` the shapes are (d, d) and (d,); from
    :meth:`Maneuver.evaluate_many` every field gains a leading axis of the
    number of sample times.
    """

    A: np.ndarray
    b: np.ndarray
    dA: np.ndarray
    db: np.ndarray
    ddA: np.ndarray
    ddb: np.ndarray


# --------------------------------------------------------------------------- constructors


def translation(*offset: float) -> np.ndarray:
    """Translation vector b = (x, y) or (x, y, z) [m] for a keyframe."""
    if len(offset) not in (2, 3):
        raise ScenarioError("translation", f"needs 2 or 3 components, got {len(offset)}")
    return np.array([_real(v, f"translation[{k}]") for k, v in enumerate(offset)])


def rotation(theta: float, dim: int = 2) -> np.ndarray:
    """Counter-clockwise rotation by ``theta`` [rad] (about +z in 3D): [[cos, -sin], [sin, cos]]."""
    th = _real(theta, "rotation.theta")
    c, s = math.cos(th), math.sin(th)
    out = np.eye(_dim(dim, "rotation.dim"))
    out[:2, :2] = [[c, -s], [s, c]]
    return out


def scaling(sx: float, sy: float, sz: float | None = None) -> np.ndarray:
    """Axis scaling diag(sx, sy) or diag(sx, sy, sz); factors must be nonzero (negative mirrors)."""
    factors = [sx, sy] if sz is None else [sx, sy, sz]
    axes = "xyz"[: len(factors)]
    values = [_real(v, f"scaling.s{axis}") for v, axis in zip(factors, axes, strict=True)]
    for v, axis in zip(values, axes, strict=True):
        if v == 0.0:
            raise ScenarioError(f"scaling.s{axis}", "must be nonzero: a zero factor collapses the formation")
    return np.diag(values)


def shear(k: float, dim: int = 2) -> np.ndarray:
    """Horizontal shear x' = x + k y (y, z unchanged): [[1, k], [0, 1]]."""
    out = np.eye(_dim(dim, "shear.dim"))
    out[0, 1] = _real(k, "shear.k")
    return out


def _dim(dim: Any, field: str) -> int:
    if isinstance(dim, bool) or dim not in (2, 3):
        raise ScenarioError(field, f"must be 2 or 3, got {dim!r}")
    return int(dim)


# --------------------------------------------------------------------------- interpolation


def _knot_slopes(t: np.ndarray, y: np.ndarray, rest_at_ends: np.ndarray) -> np.ndarray:
    """PCHIP-style knot slopes of every channel (column) of y, limited to keep each segment monotone."""
    h = np.diff(t)[:, None]
    delta = np.diff(y, axis=0) / h
    m = np.zeros_like(y)
    if len(t) == 2:
        m[0] = m[1] = delta[0]
    else:
        d0, d1, h0, h1 = delta[:-1], delta[1:], h[:-1], h[1:]
        w1, w2 = 2.0 * h1 + h0, h1 + 2.0 * h0
        same = d0 * d1 > 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            harmonic = (w1 + w2) / (w1 / d0 + w2 / d1)
        m[1:-1] = np.where(same, harmonic, 0.0)
        m[1:-1] = np.clip(
            m[1:-1], -SLOPE_LIMIT * np.minimum(abs(d0), abs(d1)), SLOPE_LIMIT * np.minimum(abs(d0), abs(d1))
        )
        m[0] = _end_slope(h[0], h[1], delta[0], delta[1])
        m[-1] = _end_slope(h[-1], h[-2], delta[-1], delta[-2])
    m[[0, -1]] = np.where(rest_at_ends, 0.0, m[[0, -1]])
    return m


def _end_slope(h0: np.ndarray, h1: np.ndarray, d0: np.ndarray, d1: np.ndarray) -> np.ndarray:
    """One-sided three-point slope (exact for linear data), zeroed if against the secant, limited."""
    m = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1)
    m = np.where(np.sign(m) != np.sign(d0), 0.0, m)
    return np.clip(m, -SLOPE_LIMIT * abs(d0), SLOPE_LIMIT * abs(d0))


def _quintic_coefficients(h: np.ndarray, y: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Power-basis coefficients (segments, 6, channels) in s = (t - t_k)/h_k, zero knot curvature."""
    y0, y1 = y[:-1], y[1:]
    rise = y1 - y0
    hm0, hm1 = h[:, None] * m[:-1], h[:, None] * m[1:]
    zero = np.zeros_like(y0)
    return np.stack(
        [
            y0,
            hm0,
            zero,
            10.0 * rise - 6.0 * hm0 - 4.0 * hm1,
            -15.0 * rise + 8.0 * hm0 + 7.0 * hm1,
            6.0 * rise - 3.0 * hm0 - 3.0 * hm1,
        ],
        axis=1,
    )


# --------------------------------------------------------------------------- maneuver


class Maneuver:
    """C2 affine maneuver through keyframes (eq. 22); see the module docstring for the scheme.

    Args:
        keyframes: :class:`Keyframe` objects or mappings with keys ``t``,
            ``A``, ``b`` (as read from a scenario file), at least one, with
            strictly increasing t, one dimension d, and nonsingular A.

    Raises:
        ScenarioError: ``field`` names the culprit, e.g. ``"maneuver[3].t"``.
    """

    def __init__(self, keyframes: Sequence[Keyframe | Mapping[str, Any]]) -> None:
        if isinstance(keyframes, (str, bytes, Mapping)) or not isinstance(keyframes, Sequence):
            raise ScenarioError("maneuver", f"must be a list of keyframes, got {type(keyframes).__name__}")
        if len(keyframes) == 0:
            raise ScenarioError("maneuver", "needs at least one keyframe")
        frames = [self._coerce(item, f"maneuver[{k}]") for k, item in enumerate(keyframes)]
        d = frames[0].dim
        for k, frame in enumerate(frames):
            if frame.dim != d:
                raise ScenarioError(f"maneuver[{k}].A", f"is {frame.dim}x{frame.dim} but maneuver[0].A is {d}x{d}")
            if k and not frame.t > frames[k - 1].t:
                raise ScenarioError(
                    f"maneuver[{k}].t", f"must be > maneuver[{k - 1}].t = {frames[k - 1].t}, got {frame.t}"
                )
            cond = float(np.linalg.cond(frame.A))
            if not cond < SINGULAR_COND:
                raise ScenarioError(
                    f"maneuver[{k}].A",
                    f"is singular (det = {np.linalg.det(frame.A):.3g}, condition number {cond:.3g}): "
                    "a singular A collapses the formation",
                )
        self._frames = tuple(frames)
        self._d = d
        self._last_warped: tuple[tuple[float, float, float], AffineSample] | None = None
        self._t = np.array([f.t for f in frames])
        self._y = np.array([np.concatenate([f.A.ravel(), f.b]) for f in frames])
        rest = np.zeros(d * d + d, dtype=bool)
        rest[: d * d] = True  # A is held outside the keyframes: it starts and ends at rest
        if len(frames) == 1:
            self._m = np.zeros_like(self._y)
            self._coef = np.zeros((0, 6, self._y.shape[1]))
        else:
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                self._m = _knot_slopes(self._t, self._y, rest)
                self._coef = _quintic_coefficients(np.diff(self._t), self._y, self._m)
            if not (np.isfinite(self._m).all() and np.isfinite(self._coef).all()):
                raise ScenarioError("maneuver", "keyframe times or values so large that the interpolation overflows")
            self._check_segments()

    @staticmethod
    def _coerce(item: Keyframe | Mapping[str, Any], where: str) -> Keyframe:
        if isinstance(item, Keyframe):
            return item
        if not isinstance(item, Mapping):
            raise ScenarioError(where, f"must be a Keyframe or a mapping with t, A, b; got {type(item).__name__}")
        unknown = sorted(set(item) - {"t", "A", "b"})
        if unknown:
            raise ScenarioError(f"{where}.{unknown[0]}", "unknown keyframe field (expected t, A, b)")
        for key in ("t", "A", "b"):
            if key not in item:
                raise ScenarioError(f"{where}.{key}", "missing")
        t, A, b = _validate_fields(item["t"], item["A"], item["b"], where)
        return Keyframe(t, A, b)

    def _check_segments(self) -> None:
        """Reject a segment along which the interpolated A(t) becomes (nearly) singular.

        A segment fails if det A(t) changes sign, or if the smallest singular
        value of A(t) falls below ``COLLAPSE_RATIO`` times the smaller of the
        two keyframes' smallest singular values (e.g. a single-segment turn
        of more than about 168 deg, whose midpoint shrinks by cos(theta/2)).
        """
        d = self._d
        s = np.linspace(0.0, 1.0, SEGMENT_SAMPLES)
        for k in range(len(self._frames) - 1):
            ts = self._t[k] + s * (self._t[k + 1] - self._t[k])
            mats = self._channels(ts)[0][:, : d * d].reshape(-1, d, d)
            dets = np.linalg.det(mats)
            sigma = np.linalg.svd(mats, compute_uv=False)[:, -1]
            floor = COLLAPSE_RATIO * min(sigma[0], sigma[-1])
            bad = np.flatnonzero((np.sign(dets) != np.sign(dets[0])) | (sigma < floor))
            if bad.size:
                raise ScenarioError(
                    f"maneuver[{k + 1}].A",
                    f"A(t) interpolated from maneuver[{k}] (nearly) collapses near t = {ts[bad[0]]:.3g} s: smallest "
                    f"singular value {sigma[bad[0]]:.3g} vs {min(sigma[0], sigma[-1]):.3g} at the keyframes "
                    "(entrywise interpolation); insert an intermediate keyframe, e.g. rotate < 90 deg per segment",
                )

    # ----------------------------------------------------------------- properties

    @property
    def keyframes(self) -> tuple[Keyframe, ...]:
        return self._frames

    @property
    def dim(self) -> int:
        return self._d

    @property
    def t_start(self) -> float:
        return float(self._t[0])

    @property
    def t_end(self) -> float:
        return float(self._t[-1])

    # ----------------------------------------------------------------- evaluation

    def _channels(self, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Values, first and second derivatives of every channel at times ts, each (len(ts), d^2 + d)."""
        n, channels = ts.shape[0], self._y.shape[1]
        val = np.empty((n, channels))
        d1 = np.zeros((n, channels))
        d2 = np.zeros((n, channels))
        before = ts < self._t[0]
        after = ts >= self._t[-1]
        inside = ~(before | after)
        val[before] = self._y[0]
        val[after] = self._y[-1] + (ts[after] - self._t[-1])[:, None] * self._m[-1]
        d1[after] = self._m[-1]
        if inside.any():
            seg = np.clip(np.searchsorted(self._t, ts[inside], side="right") - 1, 0, len(self._t) - 2)
            h = (self._t[seg + 1] - self._t[seg])[:, None]
            s = ((ts[inside] - self._t[seg]) / h[:, 0])[:, None]
            c = self._coef[seg]
            val[inside] = c[:, 0] + s * (c[:, 1] + s * (c[:, 2] + s * (c[:, 3] + s * (c[:, 4] + s * c[:, 5]))))
            d1[inside] = (c[:, 1] + s * (2 * c[:, 2] + s * (3 * c[:, 3] + s * (4 * c[:, 4] + s * 5 * c[:, 5])))) / h
            d2[inside] = (2 * c[:, 2] + s * (6 * c[:, 3] + s * (12 * c[:, 4] + s * 20 * c[:, 5]))) / h**2
        return val, d1, d2

    def _sample(self, val: np.ndarray, d1: np.ndarray, d2: np.ndarray) -> AffineSample:
        d = self._d
        lead = val.shape[:-1]

        def split(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return x[..., : d * d].reshape(*lead, d, d), x[..., d * d :]

        A, b = split(val)
        dA, db = split(d1)
        ddA, ddb = split(d2)
        return AffineSample(A=A, b=b, dA=dA, db=db, ddA=ddA, ddb=ddb)

    def _channels_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_channels` of the single time ``t``, each (d^2 + d,): the same arithmetic on
        scalars instead of one-row arrays (the batch simulator evaluates one time per tick)."""
        knots, channels = self._t, self._y.shape[1]
        if t < knots[0]:
            return self._y[0].copy(), np.zeros(channels), np.zeros(channels)
        if t >= knots[-1]:
            return self._y[-1] + (t - knots[-1]) * self._m[-1], self._m[-1].copy(), np.zeros(channels)
        seg = min(max(int(np.searchsorted(knots, t, side="right")) - 1, 0), len(knots) - 2)
        h = knots[seg + 1] - knots[seg]
        s = (t - knots[seg]) / h
        c0, c1, c2, c3, c4, c5 = self._coef[seg]
        val = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))))
        d1 = (c1 + s * (2 * c2 + s * (3 * c3 + s * (4 * c4 + s * 5 * c5)))) / h
        d2 = (2 * c2 + s * (6 * c3 + s * (12 * c4 + s * 20 * c5))) / (h * h)
        return val, d1, d2

    def evaluate(self, t: float) -> AffineSample:
        """A, b and their first two derivatives at time ``t`` [s] (shapes (d, d), (d,))."""
        return self._sample(*self._channels_at(_real(t, "t")))

    def evaluate_many(self, ts: Any) -> AffineSample:
        """Vectorised :meth:`evaluate`: fields of shape (K, d, d) and (K, d) for K times."""
        arr = _array(ts, "ts", "(K,)")
        if arr.ndim != 1:
            raise ScenarioError("ts", f"must be a 1-D array of times, got shape {arr.shape}")
        if not np.isfinite(arr).all():
            raise ScenarioError("ts", "must be finite")
        return self._sample(*self._channels(arr))

    def time_warped(self, tau: float, tau_rate: float, tau_acc: float = 0.0) -> AffineSample:
        """Sample at maneuver time ``tau`` when tau advances at dtau/dt = ``tau_rate``, d2tau/dt2 = ``tau_acc``.

        The virtual leader slows the maneuver by scaling its clock; by the
        chain rule dA/dt = A'(tau) tau_rate and
        d2A/dt2 = A''(tau) tau_rate^2 + A'(tau) tau_acc (the same for b).

        The last sample is kept and returned again for the same arguments (the virtual leader and
        the planner both ask for each tick's); its arrays are read-only.
        """
        rate = _real(tau_rate, "tau_rate")
        acc = _real(tau_acc, "tau_acc")
        key = (_real(tau, "t"), rate, acc)
        last = self._last_warped
        if last is not None and last[0] == key:
            return last[1]
        base = self.evaluate(tau)
        sample = AffineSample(
            A=base.A,
            b=base.b,
            dA=base.dA * rate,
            db=base.db * rate,
            ddA=base.ddA * rate**2 + base.dA * acc,
            ddb=base.ddb * rate**2 + base.db * acc,
        )
        # The virtual leader and the planner ask for the same tick's sample in turn: the last one
        # is kept, read-only so that it cannot be changed behind the next caller's back.
        for arr in (sample.A, sample.b, sample.dA, sample.db, sample.ddA, sample.ddb):
            arr.flags.writeable = False
        self._last_warped = (key, sample)
        return sample

    def _nominal(self, nominal: Any) -> np.ndarray:
        r = _array(nominal, "nominal", f"(N, {self._d})")
        if r.ndim != 2 or r.shape[1] != self._d or r.shape[0] == 0:
            raise ScenarioError("nominal", f"must have shape (N, {self._d}), got shape {r.shape}")
        if not np.isfinite(r).all():
            raise ScenarioError("nominal", "must be finite")
        return r

    def targets(self, nominal: Any, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Planned positions, velocities and accelerations p_i* = A r_i + b (eq. 22), each (N, d)."""
        r = self._nominal(nominal)
        s = self.evaluate(t)
        return r @ s.A.T + s.b, r @ s.dA.T + s.db, r @ s.ddA.T + s.ddb

    def centroid(self, nominal: Any, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration of the planned centroid A r_bar + b, each (d,)."""
        r_bar = self._nominal(nominal).mean(axis=0)
        s = self.evaluate(t)
        return s.A @ r_bar + s.b, s.dA @ r_bar + s.db, s.ddA @ r_bar + s.ddb


# --------------------------------------------------------------------------- Phase I


def phase1_keyframes(
    scale: float = 10.0,
    speed: float = 45.0,
    *,
    shrink: float = 0.5,
    angle: float = math.pi / 6,
    shear_k: float = 0.5,
    transition: float = 4.0,
    start: Sequence[float] | None = None,
    dim: int = 2,
) -> list[Keyframe]:
    """Keyframes of the paper's Phase I schedule (section 5.1), 0 s to 40 s.

    The paper gives only the event times; the remaining values are this
    implementation's choice:

    * 0-6 s nominal shape; y scaling (shrink) starting at 6 s and back
      (enlarge) at 13 s; rotation starting at 19 s and back at 24 s; shear
      starting at 28 s and back at 36 s; done at 40 s (Table 1: 40 s).
    * Each change lasts ``transition`` seconds (default 4 s, at most 4 s so
      the 24 s and 36 s changes end by 28 s and 40 s), then the shape is held.
    * shape = diag(1, ``shrink``) (0.5), rotation(``angle``) (30 deg,
      counter-clockwise), shear(``shear_k``) (x' = x + 0.5 y).
    * A(t) = ``scale`` * shape: ``scale`` [m per nominal unit] sizes the
      nominal configuration (10 makes Zhao's 3 x 2 example 30 m x 20 m).
    * b(t) = start + ``speed`` t e_x: constant 45 m/s along +x throughout
      (the paper's v_d = 45 m/s), and the same cruise after 40 s.

    With these values and Zhao's example scaled by 10 the planned
    accelerations stay below 4 m/s^2 and the planned speeds above 40 m/s.

    Args:
        scale: nominal-to-metres factor, > 0.
        speed: cruise speed along +x [m/s].
        shrink: y factor of the shrink phase, > 0.
        angle: rotation angle [rad], |angle| < pi/2.
        shear_k: shear factor.
        transition: duration of each change [s], in (0, 4].
        start: b at t = 0 [m], default the origin.
        dim: 2, or 3 (z unchanged, b_z = start_z).

    Raises:
        ScenarioError: a parameter out of range, named ``phase1.<name>``.
    """
    scale = _real(scale, "phase1.scale")
    speed = _real(speed, "phase1.speed")
    shrink = _real(shrink, "phase1.shrink")
    angle = _real(angle, "phase1.angle")
    shear_k = _real(shear_k, "phase1.shear_k")
    transition = _real(transition, "phase1.transition")
    dim = _dim(dim, "phase1.dim")
    if scale <= 0.0:
        raise ScenarioError("phase1.scale", f"must be > 0, got {scale}")
    if shrink <= 0.0:
        raise ScenarioError("phase1.shrink", f"must be > 0, got {shrink}")
    if not abs(angle) < math.pi / 2:
        raise ScenarioError("phase1.angle", f"must satisfy |angle| < pi/2 (one segment), got {angle}")
    if not 0.0 < transition <= 4.0:
        raise ScenarioError("phase1.transition", f"must be in (0, 4] s to fit the schedule, got {transition}")
    b0 = np.zeros(dim) if start is None else _array(start, "phase1.start", f"({dim},)")
    if b0.shape != (dim,) or not np.isfinite(b0).all():
        raise ScenarioError("phase1.start", f"must be {dim} finite numbers, got {start!r}")

    eye = np.eye(dim)
    squash = eye.copy()
    squash[1, 1] = shrink
    turned = rotation(angle, dim)
    sheared = shear(shear_k, dim)
    T = transition
    events = [
        (0.0, eye),
        (6.0, eye),
        (6.0 + T, squash),
        (13.0, squash),
        (13.0 + T, eye),
        (19.0, eye),
        (19.0 + T, turned),
        (24.0, turned),
        (24.0 + T, eye),
        (28.0, eye),
        (28.0 + T, sheared),
        (36.0, sheared),
        (36.0 + T, eye),
        (40.0, eye),
    ]
    direction = np.zeros(dim)
    direction[0] = 1.0
    frames: list[Keyframe] = []
    for t, shape in events:
        if frames and math.isclose(t, frames[-1].t, abs_tol=1e-12):
            continue  # a change ending exactly when the next one starts
        frames.append(Keyframe(t, scale * shape, b0 + speed * t * direction))
    return frames
