"""Navigation sensing: what an aircraft's autopilot knows of its own position and velocity.

A real autopilot never sees its true state. It fuses position/velocity fixes of a GNSS receiver
(noisy, a few per second, each arriving ``latency_s`` after the instant it describes) with the
accelerations of its IMU (fast, nearly noise-free over a short horizon). :class:`NavigationFilter`
does the same for one aircraft, in the stack's world frame, ROS-free:

* **fixes**: at ``rate_hz`` (the first telemetry instant at or after each scheduled time
  ``t0 + m / rate_hz``) the true position and velocity are sampled and Gaussian noise of
  standard deviation ``position_sigma_m`` / ``velocity_sigma_mps`` (per axis) is added; the fix
  becomes available ``latency_s`` later (at the first telemetry instant at or after that);
* **propagation** (every telemetry step h): the estimate is advanced with the measured
  acceleration over the step, ``p += h v + h^2/2 a``, ``v += h a`` (an ideal IMU unless
  ``accel_sigma_mps2`` > 0 adds white noise per step);
* **delayed fusion**: when a fix arrives, the innovation is formed against the estimate *stored
  at the fix's time* (not the current one), that past estimate is corrected with a fixed gain K
  and the stored accelerations since then are replayed up to now. With latency 0 this is an
  ordinary predict/correct cycle.

K is the steady-state Kalman gain of the per-axis model x = (p, v), x+ = F x + G w over one fix
period (F = [[1, T], [0, 1]], w the acceleration noise of standard deviation
``max(accel_sigma_mps2, DESIGN_ACCEL_NOISE)`` per telemetry step, measurement noise
R = diag(sigma_p^2, sigma_v^2)), from the solution of its discrete algebraic Riccati equation.
With both sigmas 0 K = I: the estimate *is* the fix. :func:`predicted_error` gives the stationary RMS error of
the estimate at the telemetry instants under this model, computed from the covariance recursion
of the filter with the gains it actually uses (its stationary point, a discrete Lyapunov
equation); the tests check it against a Monte-Carlo run.

Deterministic: the noise comes from a ``numpy`` Generator seeded with
``SeedSequence((seed, agent_id))``; the same inputs give the same estimates bit for bit.
"""

from __future__ import annotations

import math
import warnings
from collections import deque
from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

__all__ = [
    "DESIGN_ACCEL_NOISE",
    "MAX_ACCEL_SIGMA",
    "MAX_LATENCY",
    "MAX_POSITION_SIGMA",
    "MAX_VELOCITY_SIGMA",
    "MIN_RATE",
    "NavigationFilter",
    "SensorSpec",
    "fusion_gain",
    "predicted_error",
]

DESIGN_ACCEL_NOISE = 0.5
"""Least acceleration noise [m/s^2 per telemetry step] the filter assumes (its process noise).

An ideal IMU has none, but the estimate's propagation model (constant acceleration over a
step) is not the aircraft's: the filter must keep trusting the fixes a little. Our choice."""

MIN_RATE = 0.01
"""Fewest fixes per second a sensor may give [Hz] (one per 100 s)."""
MAX_POSITION_SIGMA = 1000.0  #: largest position noise [m]
MAX_VELOCITY_SIGMA = 100.0  #: largest velocity noise [m/s]
MAX_ACCEL_SIGMA = 100.0  #: largest IMU noise [m/s^2]
MAX_LATENCY = 2.0  #: largest latency of a fix [s]

_TIME_EPS = 1e-9  # telemetry instants are sums of dt: compare times with this slack [s]


@dataclass(frozen=True)
class SensorSpec:
    """The ``sensors:`` block of a scenario (docs/scenarios.md).

    Attributes:
        position_sigma_m: standard deviation of a position fix, per axis [m].
        velocity_sigma_mps: standard deviation of a velocity fix, per axis [m/s].
        rate_hz: fixes per second; None means one per telemetry step (1 / dt).
        latency_s: age of a fix when it arrives [s].
        seed: seed of the noise (combined with the agent id).
        accel_sigma_mps2: white noise of the IMU's acceleration per telemetry step [m/s^2]
            (0: an ideal IMU).
    """

    position_sigma_m: float = 0.0
    velocity_sigma_mps: float = 0.0
    rate_hz: float | None = None
    latency_s: float = 0.0
    seed: int = 0
    accel_sigma_mps2: float = 0.0

    def __post_init__(self) -> None:
        bounds = {
            "position_sigma_m": (self.position_sigma_m, MAX_POSITION_SIGMA),
            "velocity_sigma_mps": (self.velocity_sigma_mps, MAX_VELOCITY_SIGMA),
            "accel_sigma_mps2": (self.accel_sigma_mps2, MAX_ACCEL_SIGMA),
            "latency_s": (self.latency_s, MAX_LATENCY),
        }
        for name, (value, top) in bounds.items():
            if not 0.0 <= value <= top:
                raise ValueError(f"sensors.{name}: must be in [0, {top:g}], got {value!r}")
        if self.rate_hz is not None and not MIN_RATE <= self.rate_hz < math.inf:
            raise ValueError(f"sensors.rate_hz: must be >= {MIN_RATE:g} Hz, got {self.rate_hz!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"sensors.seed: must be an integer >= 0, got {self.seed!r}")

    def fix_rate(self, dt: float) -> float:
        """Fixes per second at telemetry step ``dt`` (``rate_hz``, or 1 / dt when None)."""
        return 1.0 / dt if self.rate_hz is None else float(self.rate_hz)

    def to_spec(self) -> dict:
        """The mapping form of the scenario file (``rate_hz`` omitted when None)."""
        out = asdict(self)
        if out["rate_hz"] is None:
            del out["rate_hz"]
        return out


def _steps_per_fix(spec: SensorSpec, dt: float) -> int:
    return max(1, round(1.0 / (spec.fix_rate(dt) * dt)))


def _period(n: int, h: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """F and Q of n telemetry steps h, white acceleration noise q held over each step.

    Closed form of Q = sum_k F^k G G^T F^kT q^2 with F^k G = h [h (k + 1/2), 1] (k = 0 .. n - 1),
    written with the period T = n h so that it stays finite for any step count.
    """
    T = float(n) * h
    F = np.array([[1.0, T], [0.0, 1.0]])
    Q = (q * q * h) * np.array([[T**3 / 3.0 - T * h * h / 12.0, 0.5 * T * T], [0.5 * T * T, T]])
    return F, Q


def fusion_gain(spec: SensorSpec, dt: float) -> np.ndarray:
    """The filter's (2, 2) gain K on the innovation (position, velocity) of one axis (a copy)."""
    return _gain(spec, float(dt)).copy()


@lru_cache(maxsize=64)
def _gain(spec: SensorSpec, dt: float) -> np.ndarray:
    """Steady state of the Kalman recursion over one fix period (module docstring); exactly the
    identity when both sigmas are 0.
    """
    if spec.position_sigma_m == 0.0 and spec.velocity_sigma_mps == 0.0:
        return np.eye(2)
    q = max(float(spec.accel_sigma_mps2), DESIGN_ACCEL_NOISE)
    F, Q = _period(_steps_per_fix(spec, dt), dt, q)
    R = np.diag([spec.position_sigma_m**2, spec.velocity_sigma_mps**2])
    import scipy.linalg  # here, not at import (formation_core.lazy_scipy)

    try:  # the prior covariance P- of the filter's algebraic Riccati equation (H = I)
        with warnings.catch_warnings():  # a degenerate case warns, then raises: handled below
            warnings.simplefilter("ignore", RuntimeWarning)
            Pm = scipy.linalg.solve_discrete_are(F.T, np.eye(2), Q, R)
        K = Pm @ np.linalg.inv(Pm + R)
        if np.all(np.isfinite(K)):
            return K
    except (np.linalg.LinAlgError, ValueError):
        pass
    P = Q + R  # degenerate (a step far below the fix period): iterate the recursion instead
    K = np.eye(2)
    for _ in range(2000):
        Pm = F @ P @ F.T + Q
        K_new = Pm @ np.linalg.inv(Pm + R)
        I_K = np.eye(2) - K_new
        P = I_K @ Pm @ I_K.T + K_new @ R @ K_new.T
        if np.allclose(K_new, K, rtol=1e-12, atol=1e-15):
            return K_new
        K = K_new
    return K


def predicted_error(spec: SensorSpec, dt: float) -> tuple[float, float]:
    """Stationary RMS error (position [m], velocity [m/s]) of one axis of the estimate.

    Averaged over the telemetry instants of a fix period, for fixes exactly every
    ``round(1 / (rate dt))`` steps, latency rounded up to whole steps, and the *actual* IMU
    noise ``accel_sigma_mps2`` (an ideal IMU: 0), the truth integrated with piecewise-constant
    acceleration. It is the covariance recursion of the filter with its gain
    :func:`fusion_gain`: P+ = (I - K) P- (I - K)^T + K R K^T, P- = F P+ F^T + Q.
    """
    K = fusion_gain(spec, dt)
    m = _steps_per_fix(spec, dt)
    if m > 10**6:
        raise ValueError(f"predicted_error: {m} telemetry steps per fix is beyond this estimate")
    lag = math.ceil(spec.latency_s / dt - _TIME_EPS)
    F, Q = _period(m, dt, float(spec.accel_sigma_mps2))
    R = np.diag([spec.position_sigma_m**2, spec.velocity_sigma_mps**2])
    I_K = np.eye(2) - K
    # error covariance at the fix instants after the (delayed) correction: P = A P A^T + W
    A = I_K @ F
    W = I_K @ Q @ I_K.T + K @ R @ K.T
    import scipy.linalg  # here, not at import (formation_core.lazy_scipy)

    P = scipy.linalg.solve_discrete_lyapunov(A, W)
    # The correction of a fix taken at step 0 reaches the estimate at step `lag` and holds until
    # the next fix's correction at step m + lag: the estimate at step n in [lag, lag + m) has the
    # error F(n) e+ + noise, of variance (F(n) P F(n)^T + Q(n)) - averaged over those n here.
    q2 = float(spec.accel_sigma_mps2) ** 2
    n = np.arange(lag, lag + m, dtype=float)
    h = float(dt)
    var_p = P[0, 0] + 2.0 * n * h * P[0, 1] + (n * h) ** 2 * P[1, 1] + q2 * h**4 * (n**3 / 3.0 - n / 12.0)
    var_v = P[1, 1] + q2 * h * h * n
    var = np.array([var_p.mean(), var_v.mean()])
    return float(math.sqrt(var[0])), float(math.sqrt(var[1]))


class NavigationFilter:
    """One aircraft's position/velocity estimate from delayed noisy fixes and its IMU.

    Args:
        spec: the sensor model.
        agent_id: 0-based agent index (mixed into the noise seed).
        dim: dimension of the world (2 or 3).
        dt: telemetry step [s]; :meth:`update` must be called every ``dt`` (the gain is tuned
            for it; ``rate_hz`` may not exceed 1 / dt).

    Use: :meth:`reset` at the start, then :meth:`update` at every telemetry instant.
    """

    def __init__(self, spec: SensorSpec, agent_id: int, dim: int, dt: float) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt: must be a finite number > 0, got {dt!r}")
        rate = spec.fix_rate(dt)
        if not rate * dt <= 1.0 + 1e-9:
            raise ValueError(f"sensors.rate_hz: must be <= the telemetry rate 1 / dt = {1.0 / dt:g} Hz, got {rate:g}")
        self.spec, self.agent_id, self.dim, self.dt = spec, int(agent_id), int(dim), float(dt)
        self.period = 1.0 / rate
        self.K = _gain(spec, self.dt)
        self._rng = np.random.default_rng(np.random.SeedSequence((int(spec.seed), int(agent_id))))
        self._t: float | None = None

    def reset(self, t: float, p: np.ndarray, v: np.ndarray) -> None:
        """Start at time ``t`` from a known state (the aircraft on its start position); the
        first fix is taken at ``t``."""
        self._t = float(t)
        self._p = np.array(p, dtype=float)
        self._v = np.array(v, dtype=float)
        # history: (time, p_est, v_est, acceleration applied over the step that ends there)
        self._history: deque = deque([(self._t, self._p.copy(), self._v.copy(), None)])
        self._pending: deque = deque()  # (arrival time, fix time, z_p, z_v)
        self._next_fix = self._t

    @property
    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """The current estimate (copies)."""
        return self._p.copy(), self._v.copy()

    def update(
        self, t: float, p_true: np.ndarray, v_true: np.ndarray, a_true: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance to telemetry instant ``t`` and return the estimate ``(p_est, v_est)`` there.

        Args:
            p_true, v_true: the true state at ``t`` (sampled by the fixes).
            a_true: the true mean acceleration over the step that ends at ``t`` (what the
                IMU integrates); it propagates the estimate from the previous instant.
        """
        if self._t is None:
            raise RuntimeError("NavigationFilter.update before reset")
        t = float(t)
        if t > self._t + _TIME_EPS:
            a = np.array(a_true, dtype=float)
            if self.spec.accel_sigma_mps2 > 0.0:
                a = a + self.spec.accel_sigma_mps2 * self._rng.standard_normal(self.dim)
            self._p, self._v = self._propagate(self._p, self._v, a, t - self._t)
            self._t = t
            self._history.append((t, self._p.copy(), self._v.copy(), a))
        if t >= self._next_fix - _TIME_EPS:  # a fix of the true state now, arriving later
            z_p = np.array(p_true, dtype=float)
            z_v = np.array(v_true, dtype=float)
            if self.spec.position_sigma_m > 0.0:
                z_p = z_p + self.spec.position_sigma_m * self._rng.standard_normal(self.dim)
            if self.spec.velocity_sigma_mps > 0.0:
                z_v = z_v + self.spec.velocity_sigma_mps * self._rng.standard_normal(self.dim)
            self._pending.append((t + self.spec.latency_s, t, z_p, z_v))
            while self._next_fix <= t + _TIME_EPS:
                self._next_fix += self.period
        while self._pending and self._pending[0][0] <= t + _TIME_EPS:
            _, t_fix, z_p, z_v = self._pending.popleft()
            self._fuse(t_fix, z_p, z_v)
        self._trim_history()
        return self._p.copy(), self._v.copy()

    # ------------------------------------------------------------------ internals
    @staticmethod
    def _propagate(p: np.ndarray, v: np.ndarray, a: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        return p + h * v + (0.5 * h * h) * a, v + h * a

    def _fuse(self, t_fix: float, z_p: np.ndarray, z_v: np.ndarray) -> None:
        """Correct the estimate stored at ``t_fix`` with the fix and replay the steps since."""
        hist = self._history
        k = next((i for i, entry in enumerate(hist) if abs(entry[0] - t_fix) <= _TIME_EPS), None)
        if k is None:  # older than the history (cannot happen with update's cadence): drop it
            return
        _, p_f, v_f, a_f = hist[k]
        (k_pp, k_pv), (k_vp, k_vv) = self.K
        if k_pv == 0.0 and k_vp == 0.0 and k_pp == 1.0 and k_vv == 1.0:
            p_c, v_c = z_p.copy(), z_v.copy()  # K = I: the estimate is the fix, exactly
        else:
            y_p, y_v = z_p - p_f, z_v - v_f
            p_c, v_c = p_f + k_pp * y_p + k_pv * y_v, v_f + k_vp * y_p + k_vv * y_v
        hist[k] = (hist[k][0], p_c, v_c, a_f)
        p, v = p_c, v_c
        for i in range(k + 1, len(hist)):
            t_i, _, _, a_i = hist[i]
            p, v = self._propagate(p, v, a_i, t_i - hist[i - 1][0])
            hist[i] = (t_i, p, v, a_i)
        self._p, self._v = p.copy(), v.copy()

    def _trim_history(self) -> None:
        """Keep the estimates a pending or future fix may still need (the oldest pending fix's
        time, or now when none is pending)."""
        keep_from = self._pending[0][1] if self._pending else self._t
        hist = self._history
        while len(hist) > 1 and hist[0][0] < keep_from - _TIME_EPS:
            hist.popleft()
