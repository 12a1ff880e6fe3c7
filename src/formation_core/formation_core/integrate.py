"""Classic Runge-Kutta 4 step for the local trajectory planning (eqs. 16-17) and the limits of eq. 18.

Eqs. 16-17 as printed are garbled (the weights are called ``a_i`` and the stage
arguments ``f(t_s, x_n^j, x_{n+1}^j)`` are not defined); the method the text
describes ("slopes ... at both ends and two midpoints of the interval") is the
classic RK4 with Butcher tableau::

    c = [0, 1/2, 1/2, 1]            k_1 = f(t,         x)
    a_21 = a_32 = 1/2, a_43 = 1     k_2 = f(t + h/2,   x + h/2 k_1)
    b = [1/6, 1/3, 1/3, 1/6]        k_3 = f(t + h/2,   x + h/2 k_2)
                                    k_4 = f(t + h,     x + h k_3)
    x_{n+1} = x_n + h sum_i b_i k_i

Its local error is O(h^5) and its global error O(h^4) (the introduction's
"truncation error O(L^4)" is the global one).  Eq. 18 bounds the speed,
``v_min <= |v_i| <= v_max``, and the acceleration; the printed
``u_min <= u_i <= u_max`` on a vector is read as a norm bound ``|u_i| <= u_max``
(:func:`saturate_norm`), which keeps the commanded direction.

The double integrator of eq. 5 (``pdot = v, vdot = u``) is provided as a
right-hand side builder, :func:`double_integrator_rhs`.

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_core.errors import FormationError

FloatArray = NDArray[np.float64]
RHS = Callable[[float, FloatArray], ArrayLike]
AccelFn = Callable[[float, FloatArray, FloatArray], ArrayLike]

#: Butcher tableau of the classic RK4 method.
RK4_C = (0.0, 0.5, 0.5, 1.0)
RK4_B = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)


def _finite_scalar(value: float, field: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise FormationError(f"{field}: must be a real number, got {value!r}") from None
    if not np.isfinite(out):
        raise FormationError(f"{field}: must be finite, got {value!r}")
    return out


def _finite_array(value: ArrayLike, field: str) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise FormationError(f"{field}: must be a real number or array ({exc})") from None
    if np.any(np.isnan(arr)):
        raise FormationError(f"{field}: contains NaN")
    if not np.all(np.isfinite(arr)):
        raise FormationError(f"{field}: contains inf")
    return arr


def _slope(f: RHS, t: float, x: FloatArray, stage: int) -> FloatArray:
    k = np.asarray(f(t, x), dtype=float)
    if k.shape != x.shape:
        raise FormationError(f"f: stage {stage} returned shape {k.shape}, expected the state shape {x.shape}")
    if not np.all(np.isfinite(k)):
        raise FormationError(f"f: stage {stage} returned NaN or inf at t = {t:g}")
    return k


def rk4_step_with_slope(f: RHS, t: float, x: ArrayLike, h: float) -> tuple[FloatArray, FloatArray]:
    """One classic RK4 step (eqs. 16-17), also returning the weighted mean slope.

    Args:
        f: right-hand side ``f(t, x) -> dx/dt`` of the same shape as ``x``.
        t: current time [s].
        x: current state, any shape.
        h: step size [s] (any finite value; negative integrates backwards).

    Returns:
        ``(x_next, slope)`` with ``slope = sum_i b_i k_i`` and
        ``x_next = x + h * slope``.  For the double integrator the velocity
        part of ``slope`` is the effective acceleration applied over the step.

    Raises:
        FormationError: NaN/inf in ``t``, ``h`` or ``x``, or ``f`` returning a
            wrong shape or a non-finite value.
    """
    t = _finite_scalar(t, "t")
    h = _finite_scalar(h, "h")
    x = _finite_array(x, "x")
    k1 = _slope(f, t, x, 1)
    k2 = _slope(f, t + 0.5 * h, x + 0.5 * h * k1, 2)
    k3 = _slope(f, t + 0.5 * h, x + 0.5 * h * k2, 3)
    k4 = _slope(f, t + h, x + h * k3, 4)
    slope = (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
    return x + h * slope, slope


def rk4_step(f: RHS, t: float, x: ArrayLike, h: float) -> FloatArray:
    """One classic RK4 step ``x_{n+1} = x_n + h sum_i b_i k_i`` (eqs. 16-17); see :func:`rk4_step_with_slope`."""
    return rk4_step_with_slope(f, t, x, h)[0]


def double_integrator_rhs(accel_fn: AccelFn) -> Callable[[float, FloatArray], FloatArray]:
    """Right-hand side of the double integrator of eq. 5, ``pdot = v``, ``vdot = u``.

    State layout: ``x`` has shape ``(2, ...)`` with ``x[0] = p`` and
    ``x[1] = v`` (e.g. ``(2, N, d)`` for N agents in d dimensions, matching
    the ``(N, d)`` arrays of :class:`formation_core.result.FlightRecord`).

    Args:
        accel_fn: ``accel_fn(t, p, v) -> u`` of the shape of ``p``.

    Returns:
        ``f(t, x) -> stack([v, u])``, suitable for :func:`rk4_step`.
    """

    def rhs(t: float, x: FloatArray) -> FloatArray:
        x = np.asarray(x, dtype=float)
        if x.ndim == 0 or x.shape[0] != 2:
            raise FormationError(f"x: double-integrator state must have shape (2, ...) = [p, v], got {x.shape}")
        p, v = x[0], x[1]
        u = np.asarray(accel_fn(t, p, v), dtype=float)
        if u.shape != p.shape:
            try:
                u = np.broadcast_to(u, p.shape)
            except ValueError:
                raise FormationError(
                    f"accel_fn: returned shape {u.shape}, expected the position shape {p.shape}"
                ) from None
        return np.stack((v, u))

    return rhs


# --------------------------------------------------------------------------- eq. 18 limits


def _limit(value: ArrayLike, field: str) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise FormationError(f"{field}: must be a real number or array, got {value!r}") from None
    if np.any(np.isnan(arr)):
        raise FormationError(f"{field}: must not be NaN")
    if np.any(arr < 0.0):
        raise FormationError(f"{field}: must be >= 0, got {arr[arr < 0.0].ravel()[0]!r}")
    return arr


def _rows(value: ArrayLike, field: str) -> FloatArray:
    arr = _finite_array(value, field)
    if arr.ndim == 0:
        raise FormationError(f"{field}: must be an array of vectors (last axis = components), got a scalar")
    return arr


def _row_limit(limit: FloatArray, rows_shape: tuple[int, ...], field: str) -> FloatArray:
    """Broadcast a scalar or per-row limit (shape ``rows_shape[:-1]``) to ``rows_shape[:-1] + (1,)``."""
    try:
        return np.broadcast_to(limit, rows_shape[:-1])[..., None]
    except ValueError:
        raise FormationError(
            f"{field}: shape {limit.shape} does not broadcast to the rows {rows_shape[:-1]} of the vectors"
        ) from None


def saturate_norm(u: ArrayLike, u_max: ArrayLike) -> FloatArray:
    """Scale each row (last axis) of ``u`` so that ``|u| <= u_max``, keeping its direction (eq. 18).

    Rows already within the bound are returned unchanged (bit for bit).
    ``u_max`` is a scalar or one value per row; ``inf`` means unbounded.

    Raises:
        FormationError: NaN/inf in ``u``, NaN or negative ``u_max``, or
            shapes that do not match.
    """
    u = _rows(u, "u")
    u_max_b = _row_limit(_limit(u_max, "u_max"), u.shape, "u_max")
    norm = np.linalg.norm(u, axis=-1, keepdims=True)
    over = norm > u_max_b
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(over, u_max_b / np.where(over, norm, 1.0), 1.0)
    return np.where(over, u * scale, u)


def _row_norms(x: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(x, axis=-1)`` of a 2-D array, bit for bit (sqrt(x0^2 + x1^2) for d = 2)."""
    if x.shape[1] == 2:
        return np.sqrt(np.add.reduce(x * x, axis=1))  # one addition per row: x0^2 + x1^2 exactly
    return np.linalg.norm(x, axis=-1)


def _all_finite(x: np.ndarray) -> bool:
    """True when every entry of the float array ``x`` is finite (one reduction: a NaN or inf
    makes the sum non-finite; a finite sum that overflowed is settled by the exact test)."""
    total = float(np.add.reduce(x, axis=None))
    return math.isfinite(total) or bool(np.isfinite(x).all())


def _saturate_rows(u: np.ndarray, u_max) -> np.ndarray:
    """:func:`saturate_norm` of a finite 2-D float array, bit for bit, without the input checks.

    ``u_max`` is a float >= 0 or one value >= 0 per row (the caller guarantees both). Rows within
    the bound are returned unchanged; the others are scaled by ``u_max / |u|`` exactly as
    :func:`saturate_norm` does. The result may be ``u`` itself when no row is over the bound.
    """
    norm = _row_norms(u)
    over = norm > u_max
    if not np.logical_or.reduce(over):  # over.any(), without the method's Python wrapper
        return u
    out = u.copy()
    limit = u_max[over] if isinstance(u_max, np.ndarray) else u_max
    out[over] = u[over] * (limit / norm[over])[:, None]
    return out


def _speed_within(v: np.ndarray, v_min: float, v_max: float) -> bool:
    """True when every row of the finite 2-D array ``v`` already satisfies v_min <= |v| <= v_max
    and is not stalled: then :func:`saturate_speed` returns it unchanged (default zero_tol)."""
    norm = _row_norms(v)
    return not ((norm < v_min) | (norm > v_max) | (norm <= 1e-9)).any()


def saturate_speed(
    v: ArrayLike,
    v_min: ArrayLike,
    v_max: ArrayLike,
    *,
    fallback: ArrayLike | None = None,
    zero_tol: float = 1e-9,
) -> FloatArray:
    """Scale each velocity row so that ``v_min <= |v| <= v_max``, keeping its direction (eq. 18).

    A fixed-wing aircraft cannot hover, so slow rows are stretched to
    ``v_min`` rather than left short.  A row with ``|v| <= zero_tol`` has no
    direction; it becomes ``v_min`` times the unit vector of ``fallback``
    (one vector, or one per row, e.g. the current heading
    ``(cos chi, sin chi[, 0])``; default: the first axis, +x).  When
    ``v_min = 0`` such rows are left unchanged.  Rows already within the
    bounds are returned unchanged (bit for bit).

    Raises:
        FormationError: NaN/inf in ``v``, NaN or negative limits,
            ``v_min > v_max``, or a zero/non-finite ``fallback``.
    """
    v = _rows(v, "v")
    lo = _row_limit(_limit(v_min, "v_min"), v.shape, "v_min")
    hi = _row_limit(_limit(v_max, "v_max"), v.shape, "v_max")
    if np.any(lo > hi):
        raise FormationError("v_min: must be <= v_max")
    if not np.isfinite(lo).all():
        raise FormationError("v_min: must be finite")
    tol = _finite_scalar(zero_tol, "zero_tol")
    if tol < 0.0:
        raise FormationError("zero_tol: must be >= 0")
    if fallback is None:
        direction = np.zeros(v.shape[-1])
        direction[0] = 1.0
    else:
        direction = _finite_array(fallback, "fallback")
        try:
            direction = np.broadcast_to(direction, v.shape)
        except ValueError:
            raise FormationError(f"fallback: shape {direction.shape} does not broadcast to v {v.shape}") from None
        length = np.linalg.norm(direction, axis=-1, keepdims=True)
        if np.any(length == 0.0):
            raise FormationError("fallback: direction vector must be non-zero")
        direction = direction / length
    direction = np.broadcast_to(direction, v.shape)

    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    zero = norm <= tol
    slow = (norm < lo) & ~zero
    fast = norm > hi
    with np.errstate(divide="ignore", invalid="ignore"):
        safe = np.where(slow | fast, norm, 1.0)
        scaled = np.where(slow, v * (lo / safe), np.where(fast, v * (hi / safe), v))
    stalled = zero & (lo > 0.0)
    return np.where(stalled, lo * direction, scaled)
