"""Point-mass fixed-wing model (paper eqs. 1-2) and its feedback linearisation (eqs. 3-4).

State vector, last axis of length 6 (:data:`STATE_FIELDS`)::

    [x, y, h, V, gamma, chi]

``x, y`` horizontal position [m], ``h`` altitude, positive up [m] (ISA
geopotential, see :mod:`formation_core.atmosphere`), ``V`` airspeed = ground
speed (no wind, as in the paper) [m/s], ``gamma`` flight-path angle [rad],
``chi`` heading measured from the x axis towards the y axis [rad].  Controls
(:class:`Controls`): bank ``phi`` [rad], load factor ``n = L / (m g)`` [-] and
thrust ``T`` along the velocity [N].

Kinematics (eq. 1) and dynamics (eq. 2)::

    xdot = V cos(gamma) cos(chi)      Vdot     = (T - D) / m - g sin(gamma)
    ydot = V cos(gamma) sin(chi)      gammadot = (g / V) (n cos(phi) - cos(gamma))
    hdot = V sin(gamma)               chidot   = g n sin(phi) / (V cos(gamma))

With the path frame ``e_V = (cg cc, cg sc, sg)``, ``e_gamma = (-sg cc, -sg sc, cg)``,
``e_chi = (-sc, cc, 0)`` the inertial acceleration is
``d(V e_V)/dt = Vdot e_V + V gammadot e_gamma + V cos(gamma) chidot e_chi``, i.e.
``g (n sin(phi)) e_chi + g (n cos(phi) - cos(gamma)) e_gamma + ((T - D)/m - g sg) e_V``.
Feedback linearisation (eq. 3, which should read ``xddot = u_x`` etc.) inverts
this map exactly (:func:`accel_to_controls`)::

    n sin(phi) = (u . e_chi) / g
    n cos(phi) = (u . e_gamma) / g + cos(gamma)
    T          = m (u . e_V + g sin(gamma)) + D(V, h, n)

The paper's printed eq. 4 has ``u_x cos(chi) - u_y sin(chi)`` in the ``phi`` and
``n_g`` denominators where ``u . e_V`` projected horizontally,
``u_x cos(chi) + u_y sin(chi)``, belongs; it is kept as
:func:`accel_to_controls_paper_eq4` only so the tests can show that it fails the
round trip whenever ``gamma != 0`` (it agrees at ``gamma = 0``).

All functions are vectorised: scalars or arrays broadcast against each other
(leading batch dimensions).  Bad input raises
:class:`~formation_core.errors.FormationError` naming the field and the reason.

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from formation_core.atmosphere import G0, H_MAX, H_MIN, density, density_unchecked
from formation_core.errors import FormationError, ScenarioError
from formation_core.validation import number, string, suggest

#: Gravitational acceleration used by the model [m/s^2].
G = G0
#: Names of the state components, in order along the last axis.
STATE_FIELDS = ("x", "y", "h", "V", "gamma", "chi")
IX, IY, IH, IV, IGAMMA, ICHI = range(6)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Branch = Literal["upright", "positive_load"]


# --------------------------------------------------------------------------- airframe


#: Airframe fields a YAML file may leave out (their dataclass defaults apply).
OPTIONAL_FIELDS = frozenset({"thrust_min"})


@dataclass(frozen=True)
class Airframe:
    """Mass, aerodynamic and limit data of one fixed-wing aircraft (SI units, radians).

    Attributes:
        mass: take-off mass m [kg].
        wing_area: wing reference area S [m^2].
        cd0: zero-lift drag coefficient CD0 [-].
        k_induced: induced-drag factor k in CD = CD0 + k CL^2 [-].
        cl_alpha: lift-curve slope [1/rad].
        cl0: lift coefficient at zero angle of attack [-].
        alpha_max: stall angle of attack (symmetric about the zero-lift
            direction: CL in [cl0 - cl_alpha alpha_max, cl0 + cl_alpha alpha_max]) [rad].
        thrust_max: maximum thrust [N] (thrust is limited to [thrust_min, thrust_max]).
        bank_max: bank-angle limit |phi| <= bank_max [rad].
        n_max: positive limit load factor [-] (>= 1, so level flight is possible).
        n_min: negative limit load factor [-] (< n_max, <= 1).
        thrust_min: most negative thrust [N]: 0 (default) for a fixed propeller, < 0 for a
            reversible one (reverse thrust, which MAVLink's SET_ATTITUDE_TARGET carries as a
            negative normalised thrust "for vehicles capable of reverse thrust"); at most
            thrust_max in magnitude. Optional in YAML files.
        name: free-text label for logs.

    Raises:
        ScenarioError: on construction, with ``field`` = ``"airframe.<name>"``
            for NaN/inf or out-of-range values.
    """

    mass: float
    wing_area: float
    cd0: float
    k_induced: float
    cl_alpha: float
    cl0: float
    alpha_max: float
    thrust_max: float
    bank_max: float
    n_max: float
    n_min: float
    thrust_min: float = 0.0
    name: str = "unnamed"

    def __post_init__(self) -> None:
        self._validate("airframe")

    @classmethod
    def numeric_fields(cls) -> tuple[str, ...]:
        """Names of the numeric fields (required in a YAML file, but for :data:`OPTIONAL_FIELDS`)."""
        return tuple(f.name for f in fields(cls) if f.name != "name")

    def _validate(self, where: str) -> None:
        for key in self.numeric_fields():
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ScenarioError(f"{where}.{key}", f"must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ScenarioError(f"{where}.{key}", f"must be finite, got {value!r}")
        positive = ("mass", "wing_area", "cd0", "cl_alpha", "thrust_max")
        for key in positive:
            if getattr(self, key) <= 0.0:
                raise ScenarioError(f"{where}.{key}", f"must be > 0, got {getattr(self, key)!r}")
        if self.k_induced < 0.0:
            raise ScenarioError(f"{where}.k_induced", f"must be >= 0, got {self.k_induced!r}")
        if not 0.0 < self.alpha_max < math.pi / 2:
            raise ScenarioError(f"{where}.alpha_max", f"must be in (0, pi/2) rad, got {self.alpha_max!r}")
        if not 0.0 < self.bank_max < math.pi / 2:
            raise ScenarioError(f"{where}.bank_max", f"must be in (0, pi/2) rad, got {self.bank_max!r}")
        if self.n_max < 1.0:
            raise ScenarioError(f"{where}.n_max", f"must be >= 1 (level flight needs n = 1), got {self.n_max!r}")
        if self.n_min >= self.n_max or self.n_min > 1.0:
            raise ScenarioError(f"{where}.n_min", f"must be <= 1 and < n_max, got {self.n_min!r}")
        if not -self.thrust_max <= self.thrust_min <= 0.0:
            raise ScenarioError(f"{where}.thrust_min", f"must be in [-thrust_max, 0] N, got {self.thrust_min!r}")
        if self.cl_max <= 0.0:
            raise ScenarioError(
                f"{where}.cl0", f"cl0 + cl_alpha * alpha_max must be > 0 (got CL_max = {self.cl_max!r})"
            )

    @property
    def cl_max(self) -> float:
        """Stall lift coefficient cl0 + cl_alpha alpha_max [-]."""
        return self.cl0 + self.cl_alpha * self.alpha_max

    @property
    def cl_min(self) -> float:
        """Negative-stall lift coefficient cl0 - cl_alpha alpha_max [-]."""
        return self.cl0 - self.cl_alpha * self.alpha_max

    @property
    def weight(self) -> float:
        """m g [N]."""
        return self.mass * G

    @classmethod
    def from_mapping(cls, data: Any, where: str = "airframe", source: str = "") -> Airframe:
        """Build from a mapping of field names to numbers (e.g. a parsed YAML section).

        ``name`` (string) and ``description`` (ignored) are optional; so is ``identified``
        (ignored here: the record an identified airframe file carries of where its numbers came
        from, read by ``mavlink_bridge.airframe_id``); every numeric field is required and unknown
        keys are rejected.

        Raises:
            ScenarioError: ``field`` = ``"<where>.<key>"`` for a missing,
                unknown, non-numeric, NaN/inf or out-of-range entry.
        """
        suffix = f" (in {source})" if source else ""
        if not isinstance(data, Mapping):
            raise ScenarioError(where, f"must be a mapping of airframe fields, got {type(data).__name__}{suffix}")
        required = cls.numeric_fields()
        known = {*required, "name", "description", "identified"}
        for key in data:
            if key not in known:
                hint = suggest(key, sorted(known))
                raise ScenarioError(
                    f"{where}.{key}", f"unknown airframe field{hint}; known: {', '.join(required)}{suffix}"
                )
        values: dict[str, Any] = {}
        try:
            for key in required:
                if key not in data and key in OPTIONAL_FIELDS:
                    continue
                if key not in data:
                    raise ScenarioError(f"{where}.{key}", "missing required airframe field")
                values[key] = number(data[key], f"{where}.{key}")
            name = string(data.get("name", "unnamed"), f"{where}.name")
            return cls(**values, name=name)
        except ScenarioError as exc:
            key = exc.field.rsplit(".", 1)[-1]
            reason = str(exc)[len(exc.field) + 2 :]
            raise ScenarioError(f"{where}.{key}", f"{reason}{suffix}") from None

    @classmethod
    def from_yaml(cls, path: str | Path, where: str = "airframe") -> Airframe:
        """Load an airframe YAML file (top-level mapping of the fields, see ``airframes/default.yaml``).

        Raises:
            ScenarioError: unreadable file or YAML syntax error (``field`` = ``where``),
                or a bad field (``field`` = ``"<where>.<key>"``); messages name the file.
        """
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ScenarioError(where, f"cannot read airframe file {path}: {exc.strerror or exc}") from None
        return cls._from_text(text, where, str(path))

    @classmethod
    def _from_text(cls, text: str, where: str, source: str) -> Airframe:
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ScenarioError(where, f"invalid YAML in {source}: {exc}") from None
        return cls.from_mapping(data, where=where, source=source)


@lru_cache(maxsize=1)
def default_airframe() -> Airframe:
    """The packaged 25 kg reference airframe, ``formation_core/airframes/default.yaml``."""
    resource = resources.files("formation_core") / "airframes" / "default.yaml"
    return Airframe._from_text(
        resource.read_text(encoding="utf-8"), "airframe", "formation_core/airframes/default.yaml"
    )


# --------------------------------------------------------------------------- validation helpers


def _any(mask: np.ndarray) -> bool:
    """``np.any`` of a boolean array; a 0-d one (a scalar argument) without numpy's reduction
    machinery (several microseconds a call, and the bridge's eq. 4 runs dozens per setpoint)."""
    return bool(mask.item()) if mask.ndim == 0 else bool(mask.any())


def _all_finite(arr: FloatArray) -> bool:
    """``np.all(np.isfinite(arr))``; a 0-d array by :func:`math.isfinite` (same answer, no reduction)."""
    return math.isfinite(arr.item()) if arr.ndim == 0 else bool(np.isfinite(arr).all())


def _array(value: ArrayLike, field: str) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise FormationError(f"{field}: must be a real number or array ({exc})") from None
    if not _all_finite(arr):
        raise FormationError(f"{field}: must be finite (got NaN or inf)")
    return arr


def _speed(V: ArrayLike, field: str = "V") -> FloatArray:
    arr = _array(V, field)
    if _any(arr <= 0.0):
        raise FormationError(f"{field}: airspeed must be > 0 (got {arr[arr <= 0.0].ravel()[0]:g} m/s)")
    return arr


def _flight_path_angle(gamma: ArrayLike, field: str = "gamma") -> FloatArray:
    arr = _array(gamma, field)
    if _any(np.abs(arr) >= math.pi / 2):
        bad = arr[np.abs(arr) >= math.pi / 2].ravel()[0]
        raise FormationError(
            f"{field}: |flight-path angle| must be < 90 deg (got {math.degrees(bad):g} deg; eq. 2 divides by cos gamma)"
        )
    return arr


def _vectors(value: ArrayLike, field: str, dims: tuple[int, ...]) -> FloatArray:
    arr = _array(value, field)
    if arr.ndim == 0 or arr.shape[-1] not in dims:
        want = " or ".join(str(d) for d in dims)
        raise FormationError(f"{field}: last axis must have length {want}, got shape {arr.shape}")
    return arr


def _broadcast(**arrays: FloatArray) -> list[FloatArray]:
    try:
        return list(np.broadcast_arrays(*arrays.values()))
    except ValueError:
        shapes = ", ".join(f"{k}{np.shape(v)}" for k, v in arrays.items())
        raise FormationError(f"shapes do not broadcast: {shapes}") from None


# --------------------------------------------------------------------------- aerodynamics


def drag(V: ArrayLike, h: ArrayLike, n: ArrayLike, airframe: Airframe) -> FloatArray:
    """Drag D = q S (CD0 + k CL^2), CL = n m g / (q S), q = rho(h) V^2 / 2 [N] (eq. 2's D).

    Equivalent to ``q S CD0 + k (n m g)^2 / (q S)``: parasite plus induced drag.
    """
    V = _speed(V)
    n = _array(n, "n")
    qS = 0.5 * density(h) * V**2 * airframe.wing_area
    return qS * airframe.cd0 + airframe.k_induced * (n * airframe.weight) ** 2 / qS


def lift_coefficient(V: ArrayLike, h: ArrayLike, n: ArrayLike, airframe: Airframe) -> FloatArray:
    """CL = n m g / (q S) needed for load factor ``n`` at airspeed ``V`` and altitude ``h``."""
    V = _speed(V)
    n = _array(n, "n")
    return n * airframe.weight / (0.5 * density(h) * V**2 * airframe.wing_area)


def angle_of_attack(V: ArrayLike, h: ArrayLike, n: ArrayLike, airframe: Airframe) -> FloatArray:
    """Angle of attack alpha = (CL - cl0) / cl_alpha [rad] of the linear lift curve."""
    return (lift_coefficient(V, h, n, airframe) - airframe.cl0) / airframe.cl_alpha


def stall_speed(airframe: Airframe, h: ArrayLike = 0.0, n: ArrayLike = 1.0) -> FloatArray:
    """Lowest airspeed at which load factor ``n`` (> 0) is reachable below CL_max [m/s]."""
    n = _array(n, "n")
    if _any(n <= 0.0):
        raise FormationError("n: stall speed needs a positive load factor")
    return np.sqrt(2.0 * n * airframe.weight / (density(h) * airframe.wing_area * airframe.cl_max))


# --------------------------------------------------------------------------- kinematics


def path_to_velocity(V: ArrayLike, gamma: ArrayLike, chi: ArrayLike) -> FloatArray:
    """Inertial velocity (vx, vy, vh) = V e_V (eq. 1); shape ``broadcast + (3,)``."""
    V, gamma, chi = _broadcast(V=_speed(V), gamma=_flight_path_angle(gamma), chi=_array(chi, "chi"))
    cg = np.cos(gamma)
    return np.stack((V * cg * np.cos(chi), V * cg * np.sin(chi), V * np.sin(gamma)), axis=-1)


def velocity_to_path(v: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Airspeed, flight-path angle and heading of inertial velocity rows ``v`` (inverse of eq. 1).

    ``v`` has last axis (vx, vy, vh), or (vx, vy) for planar flight (then
    gamma = 0).  Returns ``(V, gamma, chi)`` with ``gamma = atan2(vh, |v_xy|)``
    in (-pi/2, pi/2) and ``chi = atan2(vy, vx)`` in (-pi, pi] (the paper's
    ``tan chi = ydot / xdot`` and ``sin gamma = hdot / V`` with the quadrant kept).

    Raises:
        FormationError: ``v`` not finite, zero (V <= 0) or vertical
            (|gamma| = 90 deg, heading undefined).
    """
    v = _vectors(v, "v", (2, 3))
    vh = v[..., 2] if v.shape[-1] == 3 else np.zeros(v.shape[:-1])
    v_xy = np.hypot(v[..., 0], v[..., 1])
    V = np.hypot(v_xy, vh)
    if _any(V <= 0.0):
        raise FormationError("v: zero velocity (V <= 0); a fixed-wing path frame needs airspeed > 0")
    if _any(v_xy <= 1e-12 * V):
        raise FormationError("v: vertical velocity (|gamma| = 90 deg); heading chi is undefined")
    return V, np.arctan2(vh, v_xy), np.arctan2(v[..., 1], v[..., 0])


def path_frame(gamma: ArrayLike, chi: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Unit vectors ``(e_V, e_gamma, e_chi)`` of the path frame, each ``broadcast + (3,)``.

    ``e_V`` along the velocity, ``e_gamma = d e_V / d gamma`` (up, normal to the
    velocity in its vertical plane), ``e_chi = d e_V / d chi / cos(gamma)``
    (horizontal, to the left for chi measured x -> y).
    """
    gamma, chi = _broadcast(gamma=_flight_path_angle(gamma), chi=_array(chi, "chi"))
    cg, sg, cc, sc = np.cos(gamma), np.sin(gamma), np.cos(chi), np.sin(chi)
    e_v = np.stack((cg * cc, cg * sc, sg), axis=-1)
    e_gamma = np.stack((-sg * cc, -sg * sc, cg), axis=-1)
    e_chi = np.stack((-sc, cc, np.zeros_like(chi)), axis=-1)
    return e_v, e_gamma, e_chi


# --------------------------------------------------------------------------- model (eqs. 1-2)


class Controls(NamedTuple):
    """Actual control inputs of eq. 2 (scalars or broadcastable arrays).

    Attributes:
        phi: bank angle [rad].
        n: load factor L / (m g) [-].
        thrust: thrust along the velocity [N].
    """

    phi: Any
    n: Any
    thrust: Any


def _controls(controls: Controls | ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    if isinstance(controls, Controls):
        return (
            _array(controls.phi, "controls.phi"),
            _array(controls.n, "controls.n"),
            _array(controls.thrust, "controls.thrust"),
        )
    arr = _vectors(controls, "controls", (3,))
    return arr[..., 0], arr[..., 1], arr[..., 2]


def _path_rates(
    V: FloatArray, gamma: FloatArray, phi: FloatArray, n: FloatArray, T: FloatArray, h: FloatArray, af: Airframe
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(Vdot, gammadot, chidot) of eq. 2 for validated inputs."""
    D = drag(V, h, n, af)
    v_dot = (T - D) / af.mass - G * np.sin(gamma)
    gamma_dot = G / V * (n * np.cos(phi) - np.cos(gamma))
    chi_dot = G * n * np.sin(phi) / (V * np.cos(gamma))
    return v_dot, gamma_dot, chi_dot


def point_mass_derivatives(state: ArrayLike, controls: Controls | ArrayLike, airframe: Airframe) -> FloatArray:
    """Time derivative of the state ``[x, y, h, V, gamma, chi]`` (eqs. 1-2).

    Args:
        state: shape ``(..., 6)``.
        controls: :class:`Controls` of broadcastable arrays, or an array
            ``(..., 3)`` of ``(phi, n, thrust)``.
        airframe: aircraft data (mass, drag polar).

    Returns:
        ``(..., 6)`` array ``[xdot, ydot, hdot, Vdot, gammadot, chidot]``.
    """
    state = _vectors(state, "state", (6,))
    h = state[..., IH]
    V = _speed(state[..., IV], "state.V")
    gamma = _flight_path_angle(state[..., IGAMMA], "state.gamma")
    chi = state[..., ICHI]
    phi, n, T = _controls(controls)
    V, gamma, chi, h, phi, n, T = _broadcast(V=V, gamma=gamma, chi=chi, h=h, phi=phi, n=n, T=T)
    density(h, field="state.h")  # range check with the right field name
    v_dot, gamma_dot, chi_dot = _path_rates(V, gamma, phi, n, T, h, airframe)
    cg = np.cos(gamma)
    return np.stack((V * cg * np.cos(chi), V * cg * np.sin(chi), V * np.sin(gamma), v_dot, gamma_dot, chi_dot), axis=-1)


def point_mass_rates(
    x: tuple[float, ...] | list[float], phi: float, n: float, T: float, airframe: Airframe
) -> tuple[float, float, float, float, float, float]:
    """:func:`point_mass_derivatives` of one aircraft in pure float arithmetic (eqs. 1-2).

    The same formulas (drag polar D = q S CD0 + k (n m g)^2 / (q S), ISA density) without
    numpy's per-call overhead, for the simulated vehicle's RK4 at 50-100 Hz. Unchecked: the
    caller makes sure the state is finite with V > 0, |gamma| < 90 deg and h in the ISA range
    (:func:`in_flight_envelope`), and falls back to :func:`point_mass_derivatives`, which
    raises FormationError naming the field, otherwise.
    """
    _, _, h, V, gamma, chi = x
    af = airframe
    qS = 0.5 * density_unchecked(h) * V * V * af.wing_area
    D = qS * af.cd0 + af.k_induced * (n * af.weight) ** 2 / qS
    cg, sg = math.cos(gamma), math.sin(gamma)
    return (
        V * cg * math.cos(chi),
        V * cg * math.sin(chi),
        V * sg,
        (T - D) / af.mass - G * sg,
        G / V * (n * math.cos(phi) - cg),
        G * n * math.sin(phi) / (V * cg),
    )


def in_flight_envelope(x: tuple[float, ...] | list[float]) -> bool:
    """Whether :func:`point_mass_rates` may be used at state ``x``: finite, V > 0,
    |gamma| < 90 deg and h inside the ISA model's range."""
    _, _, h, V, gamma, _ = x
    return all(math.isfinite(c) for c in x) and V > 0.0 and abs(gamma) < math.pi / 2 and H_MIN <= h <= H_MAX


def controls_to_accel(
    controls: Controls | ArrayLike,
    V: ArrayLike,
    gamma: ArrayLike,
    chi: ArrayLike,
    airframe: Airframe,
    h: ArrayLike = 0.0,
) -> FloatArray:
    """Inertial acceleration d(V e_V)/dt of the model under ``controls`` (forward map of eq. 4).

    ``Vdot e_V + V gammadot e_gamma + V cos(gamma) chidot e_chi`` with the rates
    of eq. 2; shape ``broadcast + (3,)`` (x, y, h components).
    """
    V = _speed(V)
    gamma = _flight_path_angle(gamma)
    chi = _array(chi, "chi")
    h = _array(h, "h")
    phi, n, T = _controls(controls)
    V, gamma, chi, h, phi, n, T = _broadcast(V=V, gamma=gamma, chi=chi, h=h, phi=phi, n=n, T=T)
    v_dot, gamma_dot, chi_dot = _path_rates(V, gamma, phi, n, T, h, airframe)
    e_v, e_gamma, e_chi = path_frame(gamma, chi)
    return (
        v_dot[..., None] * e_v + (V * gamma_dot)[..., None] * e_gamma + (V * np.cos(gamma) * chi_dot)[..., None] * e_chi
    )


# --------------------------------------------------------------------------- feedback linearisation (eqs. 3-4)


def _accel3(u: ArrayLike) -> FloatArray:
    u = _vectors(u, "u", (2, 3))
    if u.shape[-1] == 2:
        u = np.concatenate((u, np.zeros((*u.shape[:-1], 1))), axis=-1)
    return u


def accel_to_controls(
    u: ArrayLike,
    V: ArrayLike,
    gamma: ArrayLike,
    chi: ArrayLike,
    airframe: Airframe,
    h: ArrayLike = 0.0,
    *,
    branch: Branch = "upright",
) -> Controls:
    """Bank, load factor and thrust that make the model's inertial acceleration equal ``u`` (corrected eq. 4).

    Solves ``d(V e_V)/dt = u`` for the controls of eq. 2 (no limits applied;
    see :func:`saturate_controls`)::

        n sin(phi) = (u . e_chi) / g = (u_y cos(chi) - u_x sin(chi)) / g
        n cos(phi) = (u . e_gamma) / g + cos(gamma)
                   = [cos(gamma) (u_h + g) - sin(gamma) (u_x cos(chi) + u_y sin(chi))] / g
        T = m (u . e_V + g sin(gamma)) + D(V, h, n)
          = m [sin(gamma) (u_h + g) + cos(gamma) (u_x cos(chi) + u_y sin(chi))] + D(V, h, n)

    The paper prints ``- u_y sin(chi)`` in the second line (a sign error); the
    thrust line matches the paper.

    Args:
        u: desired inertial acceleration ``(..., 3)`` = (u_x, u_y, u_h)
            [m/s^2], or ``(..., 2)`` for the planar case (u_h = 0: hold the
            climb rate; pass gamma = 0 for level flight).
        V, gamma, chi: current airspeed [m/s], flight-path angle and heading [rad].
        airframe: aircraft data; the thrust includes the drag at ``n``.
        h: altitude [m] for the air density of the drag.
        branch: the two exact solutions differ by (phi + pi, -n).
            ``"upright"`` (default, the paper's principal-value ``tan^-1``):
            |phi| <= 90 deg and ``n`` takes the sign of the needed vertical
            force, so a push-over is flown with negative g, never inverted.
            ``"positive_load"``: ``n = |.| >= 0``, phi in (-180, 180] deg.

    Returns:
        :class:`Controls` of arrays with the broadcast batch shape.
    """
    if branch not in ("upright", "positive_load"):
        raise FormationError(f"branch: must be 'upright' or 'positive_load', got {branch!r}")
    u = _accel3(u)
    V = _speed(V)
    gamma = _flight_path_angle(gamma)
    chi = _array(chi, "chi")
    h = _array(h, "h")
    e_v, e_gamma, e_chi = path_frame(gamma, chi)
    try:
        a_v = np.einsum("...i,...i->...", u, e_v)
        a_gamma = np.einsum("...i,...i->...", u, e_gamma)
        a_chi = np.einsum("...i,...i->...", u, e_chi)
    except ValueError:
        raise FormationError(f"shapes do not broadcast: u{u.shape}, gamma/chi{e_v.shape[:-1]}") from None
    lateral = a_chi / G  # n sin(phi)
    vertical = a_gamma / G + np.cos(gamma)  # n cos(phi)
    magnitude = np.hypot(lateral, vertical)
    if branch == "upright":
        sign = np.where(vertical < 0.0, -1.0, 1.0)
        phi = np.arctan2(sign * lateral, np.abs(vertical))
        n = sign * magnitude
    else:
        phi = np.arctan2(lateral, vertical)
        n = magnitude
    a_v, gamma, V, h, n, phi = _broadcast(a_v=a_v, gamma=gamma, V=V, h=h, n=n, phi=phi)
    thrust = airframe.mass * (a_v + G * np.sin(gamma)) + drag(V, h, n, airframe)
    return Controls(phi=phi, n=n, thrust=thrust)


def accel_to_controls_paper_eq4(
    u: ArrayLike, V: ArrayLike, gamma: ArrayLike, chi: ArrayLike, airframe: Airframe, h: ArrayLike = 0.0
) -> Controls:
    """Eq. 4 exactly as printed in the paper.  For tests and documentation only - do not fly it.

    Printed: ``phi = atan[(u_y cc - u_x sc) / (cg (u_h + g) - sg (u_x cc - u_y sc))]``,
    ``n = [cg (u_h + g) - sg (u_x cc - u_y sc)] / (g cos phi)``,
    ``T = [sg (u_h + g) + cg (u_x cc + u_y sc)] m + D``.  The ``u_x cc - u_y sc``
    terms should be ``u_x cc + u_y sc``; at gamma = 0 they are multiplied by
    zero, so this agrees with :func:`accel_to_controls` only in level flight.
    """
    u = _accel3(u)
    V = _speed(V)
    gamma = _flight_path_angle(gamma)
    chi = _array(chi, "chi")
    ux, uy, uh = u[..., 0], u[..., 1], u[..., 2]
    cg, sg, cc, sc = np.cos(gamma), np.sin(gamma), np.cos(chi), np.sin(chi)
    den = cg * (uh + G) - sg * (ux * cc - uy * sc)
    with np.errstate(divide="ignore", invalid="ignore"):
        phi = np.arctan((uy * cc - ux * sc) / den)
        n = den / (G * np.cos(phi))
    thrust = (sg * (uh + G) + cg * (ux * cc + uy * sc)) * airframe.mass + drag(V, h, n, airframe)
    return Controls(phi=phi, n=n, thrust=thrust)


# --------------------------------------------------------------------------- limits


@dataclass(frozen=True)
class SaturationReport:
    """Which limits :func:`saturate_controls` enforced (boolean arrays of the batch shape).

    Attributes:
        bank: |phi| was clipped to bank_max.
        load: n was clipped to [n_min, n_max] (structural limit).
        stall: n was clipped to the aerodynamic limit q S CL_max/min / (m g)
            (only when an airspeed was given).
        thrust: thrust was clipped to [thrust_min, thrust_max].
    """

    bank: BoolArray
    load: BoolArray
    stall: BoolArray
    thrust: BoolArray

    @property
    def any(self) -> bool:
        """True if any limit was active anywhere in the batch."""
        return bool(np.any(self.bank) | np.any(self.load) | np.any(self.stall) | np.any(self.thrust))


def saturate_controls(
    controls: Controls | ArrayLike,
    airframe: Airframe,
    *,
    V: ArrayLike | None = None,
    h: ArrayLike = 0.0,
) -> tuple[Controls, SaturationReport]:
    """Clip the controls to the airframe's limits.

    Bank to [-bank_max, bank_max], load factor to [n_min, n_max] and, when the
    airspeed ``V`` is given, also to the stall range
    ``[q S CL_min, q S CL_max] / (m g)`` at altitude ``h``; thrust to
    [thrust_min, thrust_max].  Components are clipped independently: the thrust is not
    re-solved for the drag change of a clipped ``n`` (the caller can re-run
    :func:`accel_to_controls` with a saturated ``u`` instead).

    Returns:
        ``(clipped controls, report)``.
    """
    phi, n, T = _controls(controls)
    af = airframe
    phi_c = np.clip(phi, -af.bank_max, af.bank_max)
    n_struct = np.clip(n, af.n_min, af.n_max)
    if V is None:
        n_c = n_struct
        stall = np.zeros(np.shape(n), dtype=bool)
    else:
        qS = 0.5 * density(h) * _speed(V) ** 2 * af.wing_area
        n_hi = np.minimum(af.n_max, qS * af.cl_max / af.weight)
        n_lo = np.minimum(np.maximum(af.n_min, qS * af.cl_min / af.weight), n_hi)
        n_c = np.clip(n, n_lo, n_hi)
        stall = n_c != n_struct
    thrust_c = np.clip(T, af.thrust_min, af.thrust_max)
    report = SaturationReport(
        bank=np.asarray(phi_c != phi),
        load=np.asarray((n_struct != n) & ~stall),
        stall=np.asarray(stall),
        thrust=np.asarray(thrust_c != T),
    )
    return Controls(phi=phi_c, n=n_c, thrust=thrust_c), report
