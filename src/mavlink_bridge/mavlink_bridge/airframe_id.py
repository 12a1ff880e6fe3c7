"""The bridge's point-mass airframe (paper eqs. 1-2) identified from a JSBSim aircraft.

The bridge inverts the point-mass model of "Affine Formation Maneuver Control for Multi-Agent
Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292), eqs.
1-2, as :mod:`formation_core.flight` implements it: lift ``CL = cl0 + cl_alpha alpha``, drag
``D = q S (cd0 + k CL^2)``, thrust ``T`` along the velocity, load factor ``n = L / (m g)``.
Flown against a JSBSim 6-DOF aircraft, those numbers must be the aircraft's. :func:`identify`
measures them with JSBSim's own trim routine at one altitude:

* the **stall speed**: the lowest airspeed JSBSim trims in level flight (to 0.05 m/s);
  v_min = 1.3 x stall; the highest level trim likewise;
* on a speed grid from v_min to the highest level trim: level flight, climbs and descents of
  2 and 4 deg, level turns at 30, 45 and 60 deg bank (those JSBSim can trim), and the same
  halfway between the grid speeds for validation;
* **thrust available** (full throttle) and **idle thrust** vs airspeed from JSBSim's engine
  and propeller flown in time at a held airspeed (:meth:`_Trimmer.engine_thrust`).

Every trim point is a steady state, so the total non-gravitational force ``F`` (aerodynamic
plus propeller, JSBSim's body-axis ``forces/fb*-aero-lbs`` and ``forces/fb*-prop-lbs``)
balances gravity. Its component normal to the air velocity is the model's lift, its component
along it is ``T - D``. With JSBSim's own dynamic pressure ``q``, thrust ``T`` and angle of
attack ``alpha``::

    CL = |F normal to v| / (q S)             (the model's CL = n m g / (q S))
    CD = (T - F . v / |v|) / (q S)           (the drag the model's thrust has to balance)

so thrust misalignment and propeller normal force are folded into the effective lift and drag
the bridge's model needs. Least squares fit ``CL = cl0 + cl_alpha alpha`` and
``CD = cd0 + k CL^2`` over all grid trims. ``alpha_max`` is set so that the model's
``CL_max = cl0 + cl_alpha alpha_max`` reproduces JSBSim's stall speed; ``thrust_max`` /
``thrust_min`` are the full-throttle / idle thrust at the cruise speed (the level speed that
needs 75 % of the thrust available; the tables hold the rest). v_max, the sustained load
factor (-> the scenario's u_max) and the along-track acceleration available follow from the
fitted model with the thrust tables (:class:`Limits`).

The residuals are those of the model *as the bridge uses it* (:mod:`formation_core.flight`,
ISA density, standard gravity) against JSBSim's trims, in physical units: angle of attack
[deg], trim thrust [N] and its acceleration equivalent [m/s^2], over the fitted trims, the
validation trims and the turns, and the thrust tables' interpolation error between their
speeds [N].

No ROS here; ``formation airframe identify`` (formation_bringup) is the command line and
docs/jsbsim.md shows the results.
"""

from __future__ import annotations

import itertools
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from formation_core.errors import ScenarioError
from formation_core.flight import Airframe, G, angle_of_attack, drag

from formation_core import validation
from mavlink_bridge.jsbsim_fdm import LBF, JsbsimAircraft, TrimError, _quiet_output, check_aircraft

#: Default identification altitude [m AMSL]: where ``formation launch`` starts its vehicles.
DEFAULT_ALTITUDE = 300.0
#: Default number of grid speeds from v_min to v_max.
DEFAULT_POINTS = 8
#: v_min = V_MIN_FACTOR x stall speed (the usual 1.3 V_S approach-speed margin).
V_MIN_FACTOR = 1.3
#: Cruise: the level speed needing this fraction of the thrust available (light-aircraft
#: "75 % power" cruise; at one airspeed the power ratio equals the thrust ratio, P = T V).
CRUISE_THRUST_FRACTION = 0.75
#: Limits that are not identified (certification / autopilot values, the same for every
#: aircraft identified here): ArduPlane's default roll limit, FAR 23.337 normal category.
BANK_MAX = math.radians(45.0)
N_MAX = 3.8
N_MIN = -1.52
#: Warn when an airframe's mass or wing area differs from the aircraft's by more than this.
MISMATCH_TOLERANCE = 0.20


# --------------------------------------------------------------------------- data


@dataclass(frozen=True)
class TrimPoint:
    """One steady flight condition JSBSim trimmed (SI units, radians).

    Attributes:
        kind: what was flown (``level``, ``climb``, ``descent``, ``turn``; ``limit`` for the
            stall / top-speed search; ``validation_`` prefixed off the fit grid).
        airspeed: true airspeed [m/s]. gamma: flight-path angle [rad]. phi: bank [rad].
        alpha: JSBSim's angle of attack [rad]. throttle: trimmed throttle command [0..1].
        thrust: engine thrust [N]. qbar: dynamic pressure [Pa].
        lift: total non-gravitational force normal to the air velocity [N].
        along: its component along the air velocity (T - D of the model) [N].
    """

    kind: str
    airspeed: float
    gamma: float
    phi: float
    alpha: float
    throttle: float
    thrust: float
    qbar: float
    lift: float
    along: float

    def cl(self, wing_area: float) -> float:
        """Effective lift coefficient |F_normal| / (q S)."""
        return self.lift / (self.qbar * wing_area)

    def cd(self, wing_area: float) -> float:
        """Effective drag coefficient (T - F_along) / (q S)."""
        return (self.thrust - self.along) / (self.qbar * wing_area)

    @property
    def load_factor(self) -> float:
        """Load factor of the point-mass model, cos(gamma) / cos(phi) (a steady coordinated turn)."""
        return math.cos(self.gamma) / math.cos(self.phi)


@dataclass(frozen=True)
class Curve:
    """A table y(airspeed), linearly interpolated (clamped at its ends)."""

    airspeed_mps: tuple[float, ...]
    values: tuple[float, ...]

    def __call__(self, airspeed: float | np.ndarray) -> Any:
        return np.interp(airspeed, self.airspeed_mps, self.values)


#: Throttle settings of the thrust map (0 = idle, 1 = full; dense where level flight trims).
MAP_THROTTLES = (0.0, 0.25, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)


@dataclass(frozen=True)
class ThrustMap:
    """Engine thrust vs (airspeed, throttle) from JSBSim's engine flown in time, for the plant's
    "throttle from the thrust setpoint": :meth:`throttle_for` inverts it at one airspeed.

    Attributes:
        airspeed_mps: the table's airspeeds (increasing). throttle: its throttle settings
            (increasing, 0..1). thrust_n: one row per throttle setting, one entry per airspeed [N].
    """

    airspeed_mps: tuple[float, ...]
    throttle: tuple[float, ...]
    thrust_n: tuple[tuple[float, ...], ...]

    def column(self, airspeed: float) -> np.ndarray:
        """Thrust at each throttle setting at ``airspeed`` (linear in airspeed, clamped at the ends)."""
        return np.array([np.interp(airspeed, self.airspeed_mps, row) for row in self.thrust_n])

    def thrust(self, airspeed: float, throttle: float) -> float:
        """Thrust [N] at ``airspeed`` [m/s] and ``throttle`` [0..1] (bilinear)."""
        return float(np.interp(throttle, self.throttle, self.column(airspeed)))

    def throttle_for(self, airspeed: float, thrust: float) -> float:
        """The throttle [0..1] giving ``thrust`` [N] at ``airspeed`` (clipped to idle / full)."""
        col = np.maximum.accumulate(self.column(airspeed))  # thrust rises with throttle
        return float(np.interp(thrust, col, self.throttle))


@dataclass(frozen=True)
class Limits:
    """Flight limits a scenario flown by this aircraft should use (at the identification altitude).

    Attributes:
        stall_speed_mps: lowest level trim. v_min_mps: 1.3 x stall.
        v_max_mps: the lower of v_max_thrust_mps (full-throttle thrust = the model's level drag)
        and v_max_trim_mps (the highest level flight JSBSim's trim finds).
        cruise_speed_mps: the level speed at 75 % of the thrust available.
        sustained_load_factor: steady level turn at full throttle at the cruise speed (the model
            with the thrust table: T_full = q S cd0 + k (n W)^2 / (q S), capped at CL_max).
        u_max_sustained_mps2: its lateral acceleration g sqrt(n^2 - 1).
        u_max_mps2: the scenario's u_max: g sqrt(n^2 - 1) with n the sustained load factor or
            1 / cos(bank_max), whichever is less (the bridge banks no further than bank_max).
        along_track_accel_max_mps2: level acceleration at full throttle at cruise, (T_full - D) / m.
        along_track_brake_mps2: level acceleration at idle at cruise, (T_idle - D) / m (< 0).
    """

    stall_speed_mps: float
    v_min_mps: float
    v_max_mps: float
    v_max_thrust_mps: float
    v_max_trim_mps: float
    cruise_speed_mps: float
    sustained_load_factor: float
    u_max_sustained_mps2: float
    u_max_mps2: float
    along_track_accel_max_mps2: float
    along_track_brake_mps2: float


@dataclass(frozen=True)
class IdentifiedData:
    """What an identified airframe file records besides the Airframe fields (its ``identified:`` key).

    Attributes:
        aircraft: JSBSim aircraft name. altitude_m: identification altitude [m AMSL].
        jsbsim_version: the JSBSim that flew the trims.
        thrust_curve: thrust available (full throttle) vs airspeed [N].
        idle_thrust_curve: thrust at idle vs airspeed [N] (negative: the windmilling propeller).
        sustained_turn: sustained load factor (full throttle, level) vs airspeed [-].
        limits: see :class:`Limits`.
        thrust_map: thrust vs airspeed and throttle (:class:`ThrustMap`).
        residuals: per fitted relation, ``{"rms": .., "max": .., "unit": .., "points": ..}``.
    """

    aircraft: str
    altitude_m: float
    jsbsim_version: str
    thrust_curve: Curve
    idle_thrust_curve: Curve
    sustained_turn: Curve
    limits: Limits
    residuals: dict[str, dict[str, Any]] = field(default_factory=dict)
    thrust_map: ThrustMap | None = None

    def to_mapping(self) -> dict[str, Any]:
        """The ``identified:`` mapping as written to YAML (plain floats, rounded)."""

        def curve(c: Curve, name: str) -> dict[str, list[float]]:
            return {"airspeed_mps": [_r(v) for v in c.airspeed_mps], name: [_r(v) for v in c.values]}

        return {
            "aircraft": self.aircraft,
            "altitude_m": _r(self.altitude_m),
            "jsbsim_version": self.jsbsim_version,
            "thrust_curve": curve(self.thrust_curve, "thrust_n"),
            "idle_thrust_curve": curve(self.idle_thrust_curve, "thrust_n"),
            "sustained_turn": curve(self.sustained_turn, "load_factor"),
            "thrust_map": None
            if self.thrust_map is None
            else {
                "airspeed_mps": [_r(v) for v in self.thrust_map.airspeed_mps],
                "throttle": [_r(v) for v in self.thrust_map.throttle],
                "thrust_n": [[_r(v) for v in row] for row in self.thrust_map.thrust_n],
            },
            "limits": {k: _r(v) for k, v in asdict(self.limits).items()},
            "residuals": {
                k: {kk: (_r(vv) if isinstance(vv, float) else vv) for kk, vv in v.items()}
                for k, v in self.residuals.items()
            },
        }

    @classmethod
    def from_mapping(cls, data: Any, where: str = "identified", source: str = "") -> IdentifiedData:
        """Parse and validate an ``identified:`` mapping.

        Raises:
            ScenarioError: ``field`` names the missing or bad entry (e.g. ``identified.limits.v_max_mps``).
        """
        suffix = f" (in {source})" if source else ""
        m = _mapping(data, where, suffix)
        aircraft = m.get("aircraft")
        if not isinstance(aircraft, str) or not aircraft:
            raise ScenarioError(f"{where}.aircraft", f"must be a JSBSim aircraft name, got {aircraft!r}{suffix}")
        version = m.get("jsbsim_version", "unknown")
        lim = _mapping(m.get("limits"), f"{where}.limits", suffix)
        limits = Limits(**{k: _number(lim.get(k), f"{where}.limits.{k}", suffix) for k in Limits.__dataclass_fields__})
        residuals = m.get("residuals", {})
        if not isinstance(residuals, Mapping):
            raise ScenarioError(f"{where}.residuals", f"must be a mapping, got {type(residuals).__name__}{suffix}")
        return cls(
            aircraft=aircraft,
            altitude_m=_number(m.get("altitude_m"), f"{where}.altitude_m", suffix),
            jsbsim_version=str(version),
            thrust_curve=_curve(m.get("thrust_curve"), "thrust_n", f"{where}.thrust_curve", suffix),
            idle_thrust_curve=_curve(m.get("idle_thrust_curve"), "thrust_n", f"{where}.idle_thrust_curve", suffix),
            sustained_turn=_curve(m.get("sustained_turn"), "load_factor", f"{where}.sustained_turn", suffix),
            limits=limits,
            residuals={str(k): dict(v) for k, v in residuals.items()},
            thrust_map=_thrust_map(m.get("thrust_map"), f"{where}.thrust_map", suffix),
        )


@dataclass(frozen=True)
class IdentifiedAirframe:
    """Result of :func:`identify`: the bridge's airframe, the record, and the trims behind both."""

    airframe: Airframe
    data: IdentifiedData
    points: tuple[TrimPoint, ...]
    validation: tuple[TrimPoint, ...]
    trims_flown: int = 0
    skipped_speeds: tuple[float, ...] = ()


def _r(value: float) -> float:
    """Round for the YAML file: 6 significant digits."""
    return float(f"{float(value):.6g}")


def _mapping(data: Any, where: str, suffix: str) -> Mapping[str, Any]:
    """formation_core.validation.mapping, naming the file (``suffix``)."""
    try:
        return validation.mapping(data, where)
    except ScenarioError as exc:
        raise validation.in_source(exc, suffix) from None


def _number(value: Any, where: str, suffix: str) -> float:
    """formation_core.validation.number, naming the file (``suffix``)."""
    try:
        return validation.number(value, where)
    except ScenarioError as exc:
        raise validation.in_source(exc, suffix) from None


def _curve(data: Any, name: str, where: str, suffix: str) -> Curve:
    m = _mapping(data, where, suffix)
    xs, ys = m.get("airspeed_mps"), m.get(name)
    for key, seq in (("airspeed_mps", xs), (name, ys)):
        if not isinstance(seq, list) or not seq:
            raise ScenarioError(f"{where}.{key}", f"must be a non-empty list of numbers{suffix}")
    if len(xs) != len(ys):
        raise ScenarioError(where, f"airspeed_mps has {len(xs)} entries but {name} has {len(ys)}{suffix}")
    x = tuple(_number(v, f"{where}.airspeed_mps[{i}]", suffix) for i, v in enumerate(xs))
    y = tuple(_number(v, f"{where}.{name}[{i}]", suffix) for i, v in enumerate(ys))
    if any(b <= a for a, b in itertools.pairwise(x)) or x[0] <= 0.0:
        raise ScenarioError(f"{where}.airspeed_mps", f"must be positive and strictly increasing{suffix}")
    return Curve(x, y)


def _thrust_map(data: Any, where: str, suffix: str) -> ThrustMap | None:
    if data is None:
        return None
    m = _mapping(data, where, suffix)
    speeds = _curve({"airspeed_mps": m.get("airspeed_mps"), "x": m.get("airspeed_mps")}, "x", where, suffix)
    throttles = m.get("throttle")
    rows = m.get("thrust_n")
    if not isinstance(throttles, list) or len(throttles) < 2:
        raise ScenarioError(f"{where}.throttle", f"must be a list of at least 2 throttle settings{suffix}")
    th = tuple(_number(v, f"{where}.throttle[{i}]", suffix) for i, v in enumerate(throttles))
    if any(b <= a for a, b in itertools.pairwise(th)) or th[0] < 0.0 or th[-1] > 1.0:
        raise ScenarioError(f"{where}.throttle", f"must increase within [0, 1]{suffix}")
    if not isinstance(rows, list) or len(rows) != len(th):
        raise ScenarioError(f"{where}.thrust_n", f"must hold one row per throttle setting ({len(th)}){suffix}")
    table = []
    for i, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != len(speeds.airspeed_mps):
            raise ScenarioError(
                f"{where}.thrust_n[{i}]", f"must hold one thrust per airspeed ({len(speeds.airspeed_mps)}){suffix}"
            )
        table.append(tuple(_number(v, f"{where}.thrust_n[{i}][{j}]", suffix) for j, v in enumerate(row)))
    return ThrustMap(speeds.airspeed_mps, th, tuple(table))


# --------------------------------------------------------------------------- trimming


class _Trimmer:
    """JSBSim's trim routine at one altitude, returning :class:`TrimPoint` (``None`` if it fails)."""

    def __init__(self, aircraft: str, altitude: float) -> None:
        self.ac = JsbsimAircraft(aircraft, rate_hz=120.0)
        # The engine is flown in time on its own instance: JSBSim's trim starts from the engine's
        # current RPM (its steady-state solver has several branches), so the trims must not
        # depend on where those runs left it.
        self.engine_ac = JsbsimAircraft(aircraft, rate_hz=120.0)
        self.altitude = float(altitude)
        self.mass, self.wing_area = self.ac.mass_properties()
        self.count = 0

    def trim(
        self, V: float, gamma: float = 0.0, phi: float = 0.0, kind: str = "level", retry: bool = False
    ) -> TrimPoint | None:
        """JSBSim's trim at airspeed ``V``, climb angle ``gamma``, bank ``phi``; ``None`` if it fails.
        ``retry``: after a failure, once more on a freshly loaded aircraft (JSBSim's trim starts
        from the engine state the previous one left, and a failed trim can leave it unusable)."""
        point = self._trim(V, gamma, phi, kind)
        if point is None and retry:
            self.ac = JsbsimAircraft(self.ac.name, rate_hz=self.ac.rate_hz)
            point = self._trim(V, gamma, phi, kind)
        return point

    def _trim(self, V: float, gamma: float, phi: float, kind: str) -> TrimPoint | None:
        import jsbsim

        self.count += 1
        f = self.ac.fdm
        self.ac.initialise(0.0, 0.0, self.altitude, V, 0.0, gamma=gamma, trim=False)
        f["ic/phi-rad"] = phi
        try:
            with _quiet_output():  # JSBSim prints its trim diagnostics to stdout
                f["simulation/do_simple_trim"] = 5 if phi else 1  # tTurn (bank from ic/phi) / tFull
        except jsbsim.TrimFailureError:
            return None
        return self._point(kind)

    def _point(self, kind: str) -> TrimPoint:
        f = self.ac.fdm
        force = np.array([f[f"forces/fb{a}-aero-lbs"] + f[f"forces/fb{a}-prop-lbs"] for a in "xyz"]) * LBF
        air = np.array((f["velocities/u-aero-fps"], f["velocities/v-aero-fps"], f["velocities/w-aero-fps"]))
        e_v = air / np.linalg.norm(air)
        along = float(force @ e_v)
        return TrimPoint(
            kind=kind,
            airspeed=float(f["velocities/vt-fps"]) * 0.3048,
            gamma=float(f["flight-path/gamma-rad"]),
            phi=float(f["attitude/phi-rad"]),
            alpha=float(f["aero/alpha-rad"]),
            throttle=float(f["fcs/throttle-cmd-norm"]),
            thrust=float(f["propulsion/engine/thrust-lbs"]) * LBF,
            qbar=float(f["aero/qbar-psf"]) * LBF / 0.3048**2,
            lift=float(np.linalg.norm(force - along * e_v)),
            along=along,
        )

    def engine_thrust(self, V: float, throttle: float, alpha: float = 0.0) -> float:
        """Engine thrust [N] at airspeed ``V`` and ``throttle`` once the engine has settled, from
        JSBSim's own engine and propeller dynamics with the airspeed held: the aircraft is put
        back at its initial condition every 0.05 s (``run_ic`` keeps the engine's RPM) while the
        engine integrates, until the thrust changes < 0.5 N per second (at most 15 s).

        Not ``FGPropulsion::GetSteadyState`` (what JSBSim's trim uses): for the c172x's piston
        engine it lands on an over-speed branch near full throttle (e.g. 1904 N at 2947 rpm at
        60 m/s, where the engine flown in time settles at 2062 N, 2880 rpm), which presumably is also why
        JSBSim's trim fails near full throttle.
        """
        ac = self.engine_ac
        f = ac.fdm
        ac.initialise(0.0, 0.0, self.altitude, V, 0.0, trim=False)
        f["ic/alpha-rad"] = alpha
        f["fcs/throttle-cmd-norm"] = throttle
        steps = max(1, round(0.05 * ac.rate_hz))
        window: list[float] = []
        previous = math.nan
        sys.stdout.flush()
        with _quiet_output():  # run_ic's console chatter, silenced once for the whole run
            for k in range(1, 301):
                f.run_ic()
                for _ in range(steps):
                    f.run()
                window.append(float(f["propulsion/engine/thrust-lbs"]) * LBF)
                if k % 20 == 0:
                    mean = float(np.mean(window))
                    if abs(mean - previous) < 0.5:
                        return mean
                    previous, window = mean, []
        return previous

    def speed_limit(self, V: float, step: float) -> TrimPoint:
        """The last airspeed (to 0.05 m/s) JSBSim trims in level flight, walking from ``V`` (which
        must trim) by ``step`` (< 0: the stall speed; > 0: the highest level trim)."""
        p = self.trim(V, kind="limit")
        if p is None:
            raise TrimError(
                f"aircraft {self.ac.name}: JSBSim trims no level flight at {V:.1f} m/s, {self.altitude:g} m"
            )
        good, good_p, bad = V, p, None
        while bad is None:
            V = good + step
            if V <= 1.0 or V > 400.0:
                return good_p
            p = self.trim(V, kind="limit")
            if p is None:
                bad = V
            else:
                good, good_p = V, p
        while abs(bad - good) > 0.05:
            V = 0.5 * (good + bad)
            p = self.trim(V, kind="limit")
            if p is None:
                bad = V
            else:
                good, good_p = V, p
        return good_p

    def first_level_speed(self) -> float:
        """A speed JSBSim trims in level flight: 10, 15, 20, ... m/s, the first that trims."""
        for V in np.arange(10.0, 150.0, 5.0):
            if self.trim(float(V)) is not None:
                return float(V)
        raise TrimError(f"aircraft {self.ac.name}: JSBSim trims no level flight in 10-150 m/s at {self.altitude:g} m")


# --------------------------------------------------------------------------- fitting


def _rms_max(err: Any, unit: str) -> dict[str, Any]:
    """RMS and max |err| (``None`` for both when there are no points)."""
    err = np.asarray(err, dtype=float)
    if err.size == 0:
        return {"rms": None, "max": None, "unit": unit, "points": 0}
    return {
        "rms": float(np.sqrt(np.mean(err**2))),
        "max": float(np.max(np.abs(err))),
        "unit": unit,
        "points": int(err.size),
    }


def predicted_trim(af: Airframe, point: TrimPoint, altitude: float) -> tuple[float, float]:
    """(alpha [rad], thrust [N]) the point-mass model predicts for ``point``'s steady flight
    (airspeed, climb angle, bank) at ``altitude``: n = cos(gamma) / cos(phi),
    alpha = (CL - cl0) / cl_alpha, T = D(V, h, n) + m g sin(gamma) (eq. 2 with Vdot = 0)."""
    n = point.load_factor
    alpha = float(angle_of_attack(point.airspeed, altitude, n, af))
    thrust = float(drag(point.airspeed, altitude, n, af)) + af.mass * G * math.sin(point.gamma)
    return alpha, thrust


def sustained_load_factor(af: Airframe, airspeed: Any, thrust: Any, altitude: float) -> Any:
    """Load factor of a steady level turn with thrust ``thrust`` (eq. 2 with Vdot = gammadot = 0):
    T = q S cd0 + k (n W)^2 / (q S), so n = sqrt((T - q S cd0) q S / k) / W, capped by CL_max
    (n <= CL_max q S / W). Below 1 (at least 0) where the thrust cannot hold level flight."""
    from formation_core.atmosphere import density

    qS = 0.5 * density(altitude) * np.asarray(airspeed, dtype=float) ** 2 * af.wing_area
    spare = np.maximum(np.asarray(thrust, dtype=float) - qS * af.cd0, 0.0)
    n = np.sqrt(spare * qS / af.k_induced) / af.weight if af.k_induced > 0 else np.full_like(qS, np.inf)
    return np.minimum(n, af.cl_max * qS / af.weight)


def identify(
    aircraft: str,
    altitude: float = DEFAULT_ALTITUDE,
    *,
    points: int = DEFAULT_POINTS,
    cruise_speed: float | None = None,
    bank_max: float = BANK_MAX,
) -> IdentifiedAirframe:
    """Fly JSBSim trims of ``aircraft`` at ``altitude`` and fit the bridge's :class:`Airframe`.

    Args:
        aircraft: a JSBSim aircraft the wheel ships (``mavlink_bridge.jsbsim_fdm.available_aircraft``).
        altitude: identification altitude [m AMSL] (ISA: the bridge's model sees ISA density).
        points: grid speeds from v_min to the highest level trim (>= 3).
        cruise_speed: the speed the limits refer to [m/s]; default: the level speed needing
            75 % of the thrust available.
        bank_max: the airframe's bank limit [rad] (not identified; ArduPlane's default 45 deg);
            u_max is the lateral acceleration of the sustained turn, or of a level turn at
            bank_max where that is less.

    Raises:
        UnknownAircraft: ``aircraft`` is not shipped (the message lists those that are).
        TrimError: JSBSim trims no level flight, or the fit is degenerate.
        ValueError: altitude, points or cruise_speed out of range.
    """
    import jsbsim
    from formation_core.atmosphere import density

    check_aircraft(aircraft)
    if not (isinstance(altitude, (int, float)) and math.isfinite(altitude) and 0.0 <= altitude <= 10000.0):
        raise ValueError(f"altitude: must be in [0, 10000] m AMSL, got {altitude!r}")
    if isinstance(points, bool) or not isinstance(points, int) or not 3 <= points <= 40:
        raise ValueError(f"points: must be an integer in [3, 40], got {points!r}")
    if not (math.isfinite(bank_max) and 0.0 < bank_max < math.pi / 2):
        raise ValueError(f"bank_max: must be in (0, 90) deg, got {math.degrees(bank_max)!r} deg")
    tr = _Trimmer(aircraft, altitude)
    mass, S = tr.mass, tr.wing_area
    name = aircraft

    v0 = tr.first_level_speed()
    v_stall = tr.speed_limit(v0, -5.0).airspeed
    v_up = max(v0, 1.5 * v_stall)
    v_trim_max = tr.speed_limit(v_up if tr.trim(v_up) is not None else v0, 5.0).airspeed
    v_min = V_MIN_FACTOR * v_stall
    if v_min >= v_trim_max:
        raise TrimError(f"aircraft {name}: v_min {v_min:.1f} m/s >= highest level trim {v_trim_max:.1f} m/s")

    grid = np.linspace(v_min, v_trim_max, points)
    mids = 0.5 * (grid[1:] + grid[:-1])
    levels, mid_levels = [], []
    skipped: list[float] = []  # grid speeds JSBSim did not trim level (twice): left out
    for speeds, out, prefix in ((grid, levels, ""), (mids, mid_levels, "validation_")):
        for V in speeds:
            p = tr.trim(float(V), kind=prefix + "level", retry=True)
            if p is None:
                skipped.append(float(V))
            else:
                out.append(p)
    if len(levels) < 3:
        raise TrimError(
            f"aircraft {name}: JSBSim trimmed level flight at only {len(levels)} of {points} speeds in "
            f"[{v_min:.1f}, {v_trim_max:.1f}] m/s at {altitude:g} m (at least 3 needed)"
        )

    # Thrust tables from the stall speed to 15 % beyond the highest level trim.
    table_v = np.linspace(v_stall, 1.15 * v_trim_max, points + 4)
    alpha_level = np.interp(table_v, [p.airspeed for p in levels], [p.alpha for p in levels])
    t_full = [tr.engine_thrust(float(V), 1.0, float(a)) for V, a in zip(table_v, alpha_level, strict=True)]
    t_idle = [tr.engine_thrust(float(V), 0.0, float(a)) for V, a in zip(table_v, alpha_level, strict=True)]
    thrust_curve = Curve(tuple(map(float, table_v)), tuple(t_full))
    idle_curve = Curve(tuple(map(float, table_v)), tuple(t_idle))
    rows = {0.0: t_idle, 1.0: t_full}
    for th in MAP_THROTTLES[1:-1]:
        rows[th] = [tr.engine_thrust(float(V), th, float(a)) for V, a in zip(table_v, alpha_level, strict=True)]
    thrust_map = ThrustMap(tuple(map(float, table_v)), MAP_THROTTLES, tuple(tuple(rows[th]) for th in MAP_THROTTLES))

    # A first polar from the level trims only, to skip the climbs, descents and turns that JSBSim
    # cannot trim (beyond 85 % of the thrust available, below idle, or near the stall): a failing
    # trim near full throttle costs JSBSim seconds.
    cl_lv = np.array([p.cl(S) for p in levels])
    cd_lv = np.array([p.cd(S) for p in levels])
    (k_first, _), *_ = np.linalg.lstsq(np.column_stack((cl_lv**2, np.ones_like(cl_lv))), cd_lv, rcond=None)
    k_first = max(float(k_first), 0.0)
    cl_stall = mass * G / (0.5 * float(density(altitude)) * v_stall**2 * S)

    def trims_at(level: TrimPoint, prefix: str = "") -> list[TrimPoint]:
        """The level trim, climbs / descents of +-2 and +-4 deg and level turns at 30, 45 and 60 deg
        bank at its speed: those expected to trim."""
        V = level.airspeed
        out = [level]
        qS = level.qbar * S
        for kind, gamma, phi in (
            ("climb", 2.0, 0.0),
            ("climb", 4.0, 0.0),
            ("descent", -2.0, 0.0),
            ("descent", -4.0, 0.0),
            ("turn", 0.0, 30.0),
            ("turn", 0.0, 45.0),
            ("turn", 0.0, 60.0),
        ):
            g, ph = math.radians(gamma), math.radians(phi)
            n = math.cos(g) / math.cos(ph)
            need = level.thrust + level.lift * math.sin(g) + k_first * level.lift**2 * (n**2 - 1.0) / qS
            full, idle = float(thrust_curve(V)), float(idle_curve(V))
            if n * level.cl(S) > 0.9 * cl_stall or need > 0.85 * full or need < idle + 0.1 * (full - idle):
                continue
            p = tr.trim(V, g, ph, kind=prefix + kind)
            if p is not None:
                out.append(p)
        return out

    fit_points = [p for lv in levels for p in trims_at(lv)]

    # Lift: CL = cl0 + cl_alpha alpha; drag: CD = cd0 + k CL^2 (linear least squares).
    cl = np.array([p.cl(S) for p in fit_points])
    cd = np.array([p.cd(S) for p in fit_points])
    alpha = np.array([p.alpha for p in fit_points])
    (cl_alpha, cl0), *_ = np.linalg.lstsq(np.column_stack((alpha, np.ones_like(alpha))), cl, rcond=None)
    (k_induced, cd0), *_ = np.linalg.lstsq(np.column_stack((cl**2, np.ones_like(cl))), cd, rcond=None)
    if cl_alpha <= 0.0 or cd0 <= 0.0 or k_induced < 0.0:
        raise TrimError(f"aircraft {name}: degenerate fit (cl_alpha {cl_alpha:.3g}, cd0 {cd0:.3g}, k {k_induced:.3g})")
    # CL_max so that the model's stall speed at this altitude is JSBSim's (ISA density, weight m g).
    alpha_max = (cl_stall - cl0) / cl_alpha

    partial = Airframe(
        mass=mass, wing_area=S, cd0=float(cd0), k_induced=float(k_induced), cl_alpha=float(cl_alpha),
        cl0=float(cl0), alpha_max=float(alpha_max), thrust_max=float(max(t_full)), bank_max=BANK_MAX,
        n_max=N_MAX, n_min=N_MIN, name=f"jsbsim-{aircraft}",
    )  # fmt: skip
    # v_max: full-throttle thrust = the model's level drag (on the thrust table), and no faster than JSBSim trims.
    excess = np.array(t_full) - drag(table_v, altitude, 1.0, partial)
    v_max_thrust = float(table_v[-1])
    for i in range(1, len(table_v)):
        if excess[i - 1] > 0.0 >= excess[i]:
            v_max_thrust = float(np.interp(0.0, [excess[i], excess[i - 1]], [table_v[i], table_v[i - 1]]))
            break
    v_max = min(v_max_thrust, v_trim_max)

    if cruise_speed is None:
        v_lv = np.array([p.airspeed for p in levels])
        ratio = np.array([p.thrust for p in levels]) / thrust_curve(v_lv)
        cruise_speed = float(v_lv[-1])
        for i in range(len(v_lv) - 1, 0, -1):  # from the top speed down: the first crossing of 75 %
            if ratio[i - 1] <= CRUISE_THRUST_FRACTION < ratio[i]:
                cruise_speed = float(np.interp(CRUISE_THRUST_FRACTION, ratio[i - 1 : i + 1], v_lv[i - 1 : i + 1]))
                break
    elif not (math.isfinite(cruise_speed) and v_min <= cruise_speed <= v_max):
        raise ValueError(
            f"cruise_speed: must be within [v_min, v_max] = [{v_min:.1f}, {v_max:.1f}] m/s, got {cruise_speed!r}"
        )
    t_max, t_min = float(thrust_curve(cruise_speed)), float(idle_curve(cruise_speed))
    af = Airframe(
        mass=mass, wing_area=S, cd0=float(cd0), k_induced=float(k_induced), cl_alpha=float(cl_alpha),
        cl0=float(cl0), alpha_max=float(alpha_max), thrust_max=t_max, thrust_min=max(-t_max, min(0.0, t_min)),
        bank_max=bank_max, n_max=N_MAX, n_min=N_MIN, name=f"jsbsim-{aircraft}",
    )  # fmt: skip
    sustained = sustained_load_factor(af, table_v, np.array(t_full), altitude)
    turn_curve = Curve(tuple(map(float, table_v)), tuple(float(n) for n in sustained))
    n_sust = float(sustained_load_factor(af, cruise_speed, t_max, altitude))
    d_cruise = float(drag(cruise_speed, altitude, 1.0, af))
    limits = Limits(
        stall_speed_mps=v_stall,
        v_min_mps=v_min,
        v_max_mps=v_max,
        v_max_thrust_mps=v_max_thrust,
        v_max_trim_mps=v_trim_max,
        cruise_speed_mps=float(cruise_speed),
        sustained_load_factor=n_sust,
        u_max_sustained_mps2=G * math.sqrt(max(n_sust**2 - 1.0, 0.0)),
        u_max_mps2=G * math.sqrt(max(min(n_sust, 1.0 / math.cos(bank_max)) ** 2 - 1.0, 0.0)),
        along_track_accel_max_mps2=(t_max - d_cruise) / mass,
        along_track_brake_mps2=(t_min - d_cruise) / mass,
    )

    # Validation: trims halfway between the grid speeds, and thrust between the table's speeds.
    validation = [p for lv in mid_levels for p in trims_at(lv, "validation_")]
    residuals = fit_residuals(af, altitude, fit_points, prefix="fit")
    residuals.update(fit_residuals(af, altitude, validation, prefix="validation"))
    turns = [p for p in [*fit_points, *validation] if p.kind.endswith("turn")]
    residuals.update(fit_residuals(af, altitude, turns, prefix="turn"))
    table_mid = 0.5 * (table_v[1:] + table_v[:-1])
    alpha_mid = np.interp(table_mid, [p.airspeed for p in levels], [p.alpha for p in levels])
    for key, curve, throttle in (("thrust_curve_n", thrust_curve, 1.0), ("idle_thrust_curve_n", idle_curve, 0.0)):
        err = [
            curve(V) - tr.engine_thrust(float(V), throttle, float(a)) for V, a in zip(table_mid, alpha_mid, strict=True)
        ]
        residuals[key] = _rms_max(err, "N (the table between its speeds vs JSBSim's engine)")
    trims = [p for p in [*fit_points, *validation] if p.airspeed <= thrust_map.airspeed_mps[-1]]
    residuals["thrust_map_throttle"] = _rms_max(
        [thrust_map.throttle_for(p.airspeed, p.thrust) - p.throttle for p in trims],
        "- (throttle the map gives for a trim's thrust vs JSBSim's trimmed throttle)",
    )
    data = IdentifiedData(
        aircraft=aircraft,
        altitude_m=float(altitude),
        jsbsim_version=str(getattr(jsbsim, "__version__", "unknown")),
        thrust_curve=thrust_curve,
        idle_thrust_curve=idle_curve,
        sustained_turn=turn_curve,
        limits=limits,
        residuals=residuals,
        thrust_map=thrust_map,
    )
    return IdentifiedAirframe(af, data, tuple(fit_points), tuple(validation), tr.count, tuple(skipped))


def fit_residuals(af: Airframe, altitude: float, pts: Sequence[TrimPoint], prefix: str) -> dict[str, dict[str, Any]]:
    """RMS / max of the model's angle of attack [deg] and trim thrust [N] (and thrust / m [m/s^2])
    against JSBSim's trims ``pts``, keys ``<prefix>_alpha_deg``, ``<prefix>_thrust_n``,
    ``<prefix>_thrust_accel_mps2``."""
    pred = np.array([predicted_trim(af, p, altitude) for p in pts], dtype=float).reshape(-1, 2)
    d_alpha = np.degrees(pred[:, 0] - [p.alpha for p in pts])
    d_thrust = pred[:, 1] - np.array([p.thrust for p in pts])
    return {
        f"{prefix}_alpha_deg": _rms_max(d_alpha, "deg (model alpha at the trim's n vs JSBSim's alpha)"),
        f"{prefix}_thrust_n": _rms_max(d_thrust, "N (model D + m g sin(gamma) vs JSBSim's thrust)"),
        f"{prefix}_thrust_accel_mps2": _rms_max(d_thrust / af.mass, "m/s^2 (thrust residual / m)"),
    }


# --------------------------------------------------------------------------- files


AIRFRAME_KEYS = (
    "name",
    "mass",
    "wing_area",
    "cd0",
    "k_induced",
    "cl_alpha",
    "cl0",
    "alpha_max",
    "thrust_max",
    "thrust_min",
    "bank_max",
    "n_max",
    "n_min",
)


def to_yaml(result: IdentifiedAirframe, command: str) -> str:
    """The identified airframe file: a header naming ``command``, the Airframe fields, ``identified:``."""
    af, lim = result.airframe, result.data.limits
    header = [
        f"# Point-mass airframe of the JSBSim {result.data.aircraft} (paper eqs. 1-2), identified from JSBSim",
        f"# {result.data.jsbsim_version}'s own trims at {result.data.altitude_m:g} m AMSL (ISA) by",
        f"#   {command}",
        "# (mavlink_bridge.airframe_id; docs/jsbsim.md explains the method and shows the residuals).",
        "# Fitted: cd0, k_induced, cl_alpha, cl0 (least squares over level/climb/descent/turn trims),",
        "# alpha_max (reproduces JSBSim's stall speed), thrust_max / thrust_min (full-throttle / idle",
        f"# thrust at the cruise speed {lim.cruise_speed_mps:.1f} m/s). mass and wing_area are JSBSim's.",
        f"# Not identified: bank_max {math.degrees(af.bank_max):.0f} deg (ArduPlane's default roll limit 45 deg"
        " unless --bank-max-deg),",
        f"# n_max {af.n_max:g} / n_min {af.n_min:g} (FAR 23.337 normal category).",
        f"# Scenario limits (identified.limits): v_min {lim.v_min_mps:.1f} m/s, v_max {lim.v_max_mps:.1f} m/s,",
        f"# u_max {lim.u_max_mps2:.2f} m/s^2 (sustained level turn at full throttle at cruise: n = "
        f"{lim.sustained_load_factor:.3f},",
        f"# g sqrt(n^2 - 1) = {lim.u_max_sustained_mps2:.2f} m/s^2, or a level turn at bank_max where less).",
        "",
    ]
    body: dict[str, Any] = {}
    for key in AIRFRAME_KEYS:
        value = getattr(af, key)
        body[key] = value if isinstance(value, str) else _r(value)
    body["identified"] = result.data.to_mapping()
    return "\n".join(header) + yaml.safe_dump(body, sort_keys=False, default_flow_style=None, width=110)


def write_yaml(result: IdentifiedAirframe, path: str | Path, command: str) -> Path:
    """Write :func:`to_yaml` to ``path`` (parent folders created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(to_yaml(result, command), encoding="utf-8")
    return path


def load_identified(path: str | Path) -> tuple[Airframe, IdentifiedData]:
    """Load an identified airframe file: the :class:`Airframe` and its ``identified:`` record.

    Raises:
        ScenarioError: unreadable file, YAML error, a bad Airframe field (``airframe.<key>``) or a
            missing / bad ``identified`` entry (``identified.<path>``); messages name the file.
    """
    path = Path(path)
    af = Airframe.from_yaml(path)
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    if "identified" not in data:
        raise ScenarioError("identified", f"missing: {path} is not an identified airframe file")
    return af, IdentifiedData.from_mapping(data["identified"], source=str(path))


def check_airframe_matches(airframe: Airframe, aircraft: str, tolerance: float = MISMATCH_TOLERANCE) -> list[str]:
    """Warnings (empty if none) when ``airframe``'s mass or wing area is more than ``tolerance``
    (relative) off those of the JSBSim ``aircraft``: the bridge would invert a different aircraft.

    Raises:
        UnknownAircraft: ``aircraft`` is not shipped.
    """
    check_aircraft(aircraft)
    mass, S = JsbsimAircraft(aircraft).mass_properties()
    warnings = []
    for key, ours, theirs, unit in (("mass", airframe.mass, mass, "kg"), ("wing_area", airframe.wing_area, S, "m^2")):
        off = ours / theirs - 1.0
        if abs(off) > tolerance:
            warnings.append(
                f"airframe.{key}: {ours:.4g} {unit} in airframe {airframe.name!r} is {abs(off) * 100:.0f} % "
                f"{'above' if off > 0 else 'below'} the JSBSim {aircraft}'s {theirs:.4g} {unit} (more than "
                f"{tolerance * 100:.0f} % off): the bridge's model does not match the aircraft; use "
                f"`formation airframe identify --aircraft {aircraft}`"
            )
    return warnings


def summary(result: IdentifiedAirframe) -> str:
    """Human-readable fit, limits and residual tables (what the CLI prints)."""
    af, d, lim = result.airframe, result.data, result.data.limits
    lines = [
        f"JSBSim {d.jsbsim_version} {d.aircraft} at {d.altitude_m:g} m AMSL: {len(result.points)} fit trims, "
        f"{len(result.validation)} validation trims, {result.trims_flown} trims flown",
        "",
        "airframe (formation_core.flight.Airframe)",
        f"  mass        {af.mass:10.2f} kg      wing_area {af.wing_area:8.3f} m^2   (JSBSim's)",
        f"  cl_alpha    {af.cl_alpha:10.4f} /rad    cl0       {af.cl0:8.4f}",
        f"  alpha_max   {math.degrees(af.alpha_max):10.2f} deg     CL_max    {af.cl_max:8.4f}",
        f"  cd0         {af.cd0:10.5f}         k_induced {af.k_induced:8.5f}",
        f"  thrust_max  {af.thrust_max:10.1f} N       thrust_min {af.thrust_min:7.1f} N  (at cruise)",
        f"  bank_max    {math.degrees(af.bank_max):10.1f} deg     n_max {af.n_max:g}  n_min {af.n_min:g}"
        "  (not identified)",
        "",
        "limits",
        f"  stall {lim.stall_speed_mps:.2f} m/s   v_min {lim.v_min_mps:.2f} m/s   v_max {lim.v_max_mps:.2f} m/s   "
        f"cruise {lim.cruise_speed_mps:.2f} m/s",
        f"  (v_max: thrust-limited {lim.v_max_thrust_mps:.2f} m/s, highest level trim JSBSim finds "
        f"{lim.v_max_trim_mps:.2f} m/s)",
        f"  sustained load factor at cruise {lim.sustained_load_factor:.3f} -> g sqrt(n^2 - 1) = "
        f"{lim.u_max_sustained_mps2:.3f} m/s^2; u_max {lim.u_max_mps2:.3f} m/s^2 "
        f"(bank_max {math.degrees(af.bank_max):.0f} deg)",
        f"  along-track acceleration at cruise: full throttle {lim.along_track_accel_max_mps2:+.3f} m/s^2, "
        f"idle {lim.along_track_brake_mps2:+.3f} m/s^2",
        "",
        "thrust / sustained turn vs airspeed",
        "  V [m/s]   T_full [N]   T_idle [N]   n_sustained",
    ]
    for V, tf, ti, n in zip(
        d.thrust_curve.airspeed_mps,
        d.thrust_curve.values,
        d.idle_thrust_curve.values,
        d.sustained_turn.values,
        strict=True,
    ):
        lines.append(f"  {V:7.2f}   {tf:10.1f}   {ti:10.1f}   {n:11.3f}")
    if result.skipped_speeds:
        speeds = ", ".join(f"{v:.1f}" for v in result.skipped_speeds)
        lines += ["", f"JSBSim did not trim level flight at {speeds} m/s (twice): those speeds left out"]
    lines += ["", "residuals (model - JSBSim)", f"  {'relation':30s} {'rms':>10s} {'max':>10s}  points  unit"]
    for key, r in d.residuals.items():
        if "rms" in r:
            if r["rms"] is None:
                lines.append(f"  {key:30s} {'-':>10s} {'-':>10s}  {0:6d}  {r['unit']}")
            else:
                lines.append(f"  {key:30s} {r['rms']:10.4g} {r['max']:10.4g}  {r['points']:6d}  {r['unit']}")
    return "\n".join(lines)


def load_bridge_airframe(path: str | Path) -> tuple[Airframe, Callable[[float, float], float] | None]:
    """What a bridge inverts eq. 4 with: the :class:`Airframe` of ``path`` and, when the file is an
    identified one with an engine map, the throttle for (airspeed, thrust) (``ThrustMap.throttle_for``);
    a plain airframe file gives None (throttle = thrust / thrust_max, the point-mass model's)."""
    path = Path(path)
    af = Airframe.from_yaml(path)
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    if not isinstance(data, Mapping) or "identified" not in data:
        return af, None
    identified = IdentifiedData.from_mapping(data["identified"], source=str(path))
    return af, (identified.thrust_map.throttle_for if identified.thrust_map is not None else None)
