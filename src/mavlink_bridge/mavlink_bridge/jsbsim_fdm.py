"""One JSBSim aircraft as the stack sees it: world-frame state, surfaces in, no ROS, no MAVLink.

JSBSim (PyPI ``jsbsim``, LGPL; the flight dynamics model of FlightGear and of ArduPilot's
plane SITL) integrates a full 6-DOF rigid body over a rotating WGS-84 earth with the
aircraft's own aerodynamic tables, engine, propeller and landing gear. This module only
puts it in the stack's frames:

* world frame x east, y north, z = altitude AMSL (as :mod:`mavlink_bridge.frames`): x and y
  are the east / north components of the aircraft's ECEF position relative to a fixed origin
  (``origin``, the vehicle's ``--home``), rotated into that origin's local tangent plane, so
  there is no flat-earth approximation in the horizontal; z is JSBSim's altitude above sea
  level (the ISA altitude), which is what the bridge reads from GLOBAL_POSITION_INT;
* attitude as MAVLink reports it (roll, pitch, yaw of NED -> body FRD), body rates p, q, r;
* the ground velocity in the world frame and the air-relative one (ground minus wind).

Units inside JSBSim are feet, knots and pounds; nothing outside this module sees them.

The package's data folder (``aircraft/``, ``engine/``, ``systems/``) is passed to
``FGFDMExec`` explicitly: ``jsbsim.get_default_root_dir()`` fails with some wheel installs.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

FT = 0.3048  #: metres per foot
KT = 0.514444  #: m/s per knot
LBF = 4.4482216  #: newtons per pound-force
LB = 0.45359237  #: kilograms per pound
SQFT = FT * FT  #: square metres per square foot


class UnknownAircraft(ValueError):
    """An aircraft name the JSBSim package does not ship; the message lists those it does."""


class TrimError(ValueError):
    """JSBSim could not trim the aircraft at the requested flight condition."""


@lru_cache(maxsize=1)
def jsbsim_root() -> Path:
    """The jsbsim package's data folder (holding ``aircraft/``, ``engine/``, ``systems/``).

    Raises:
        RuntimeError: jsbsim is not installed, or its wheel lacks the data folders.
    """
    try:
        import jsbsim
    except ImportError as exc:  # pragma: no cover - pinned in requirements.txt
        raise RuntimeError(f"jsbsim is not installed ({exc}); run bash ros2_ws/setup.sh") from None
    root = Path(jsbsim.__file__).resolve().parent
    missing = [d for d in ("aircraft", "engine", "systems") if not (root / d).is_dir()]
    if missing:
        raise RuntimeError(f"jsbsim package at {root} lacks its data folder(s) {', '.join(missing)}")
    return root


@lru_cache(maxsize=1)
def available_aircraft() -> tuple[str, ...]:
    """Names of the aircraft the installed JSBSim ships (``aircraft/<name>/<name>.xml``), sorted."""
    folder = jsbsim_root() / "aircraft"
    return tuple(sorted(p.name for p in folder.iterdir() if (p / f"{p.name}.xml").is_file()))


def check_aircraft(name: str) -> str:
    """``name`` if JSBSim ships it; else :class:`UnknownAircraft` listing those it does."""
    known = available_aircraft()
    if name not in known:
        close = [k for k in known if k.lower() == str(name).lower()]
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise UnknownAircraft(f"aircraft: unknown JSBSim aircraft {name!r}{hint}; available: {', '.join(known)}")
    return name


def _quiet_jsbsim():
    import jsbsim

    jsbsim.FGJSBBase().debug_lvl = 0  # no start-up banner on stdout
    return jsbsim


@contextlib.contextmanager
def _quiet_output():
    """Silence JSBSim's C++ console output (file descriptors 1 and 2) for one call: an aircraft
    file's disabled CSV log complains at every initial condition."""
    saved = [os.dup(1), os.dup(2)]
    with open(os.devnull, "w") as null:
        for fd in (1, 2):
            os.dup2(null.fileno(), fd)
        try:
            yield
        finally:
            for fd, copy in zip((1, 2), saved, strict=True):
                os.dup2(copy, fd)
                os.close(copy)


def _enu_rotation(lat: float, lon: float) -> np.ndarray:
    """Rows: east, north, up unit vectors of the local tangent plane at geodetic (lat, lon) [rad], in ECEF."""
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    return np.array(((-so, co, 0.0), (-sl * co, -sl * so, cl), (cl * co, cl * so, sl)))


@dataclass(frozen=True)
class FdmState:
    """The aircraft's true state at time ``t`` in the stack's frames (SI units, radians).

    Attributes:
        t: simulation time [s].
        p: position (x east, y north, z altitude AMSL) [m].
        v: ground velocity (east, north, up) [m/s].
        v_air: air-relative velocity (ground velocity minus the wind, gusts included) [m/s].
        airspeed: true airspeed [m/s].
        roll, pitch, yaw: Euler angles NED -> body FRD (MAVLink ATTITUDE) [rad].
        rates: body rates (p, q, r) [rad/s].
        accel: specific force at the pilot, body FRD (what an IMU measures) [m/s^2].
        alpha, beta: angle of attack and sideslip [rad].
        h_agl: height above the terrain [m].
        load_factor: normal load factor Nz (1 in level flight) [-].
        thrust: engine thrust [N].
    """

    t: float
    p: np.ndarray
    v: np.ndarray
    v_air: np.ndarray
    airspeed: float
    roll: float
    pitch: float
    yaw: float
    rates: np.ndarray
    accel: np.ndarray
    alpha: float
    beta: float
    h_agl: float
    load_factor: float
    thrust: float


class JsbsimAircraft:
    """A JSBSim ``FGFDMExec`` flying one aircraft, placed in a world frame around ``origin``.

    Args:
        aircraft: a name of :func:`available_aircraft` (e.g. ``"c172x"``).
        rate_hz: integration rate [Hz] (JSBSim's ``dt = 1 / rate_hz``).
        origin: geodetic position of the world origin (lat [deg], lon [deg], alt [m AMSL]).
        terrain_alt: terrain elevation AMSL [m] (flat).

    Raises:
        UnknownAircraft: ``aircraft`` is not shipped.
        ValueError: a rate or origin out of range.
    """

    def __init__(
        self,
        aircraft: str,
        rate_hz: float = 200.0,
        origin: tuple[float, float, float] = (-35.363262, 149.165237, 0.0),
        terrain_alt: float = 0.0,
    ) -> None:
        check_aircraft(aircraft)
        if not (math.isfinite(rate_hz) and 50.0 <= rate_hz <= 2000.0):
            raise ValueError(f"rate_hz: JSBSim integration rate must be in [50, 2000] Hz, got {rate_hz!r}")
        lat0, lon0, alt0 = (float(c) for c in origin)
        if not (-89.0 <= lat0 <= 89.0 and -180.0 <= lon0 <= 180.0 and math.isfinite(alt0)):
            raise ValueError(f"origin: latitude/longitude out of range: {origin!r}")
        jsbsim = _quiet_jsbsim()
        self.name = aircraft
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.origin = (lat0, lon0, alt0)
        self.fdm = jsbsim.FGFDMExec(str(jsbsim_root()), None)
        self.fdm.set_debug_level(0)
        if not self.fdm.load_model(aircraft):
            raise UnknownAircraft(f"aircraft: JSBSim could not load {aircraft!r} from {jsbsim_root()}")
        # Some aircraft files declare CSV logs next to the package data (often read-only): off.
        self.fdm.disable_output()
        self.fdm.set_dt(self.dt)
        self.fdm["ic/terrain-elevation-ft"] = terrain_alt / FT
        self.terrain_alt = float(terrain_alt)
        # The origin's ECEF position, as JSBSim itself computes it (its ellipsoid, its units).
        self.fdm["ic/lat-geod-deg"] = lat0
        self.fdm["ic/long-gc-deg"] = lon0
        self.fdm["ic/h-sl-ft"] = max(alt0, terrain_alt + 100.0) / FT
        self.fdm["ic/vc-kts"] = 50.0
        self._run_ic()
        self._ecef0 = self._ecef()
        self._ecef0 -= _enu_rotation(math.radians(lat0), math.radians(lon0))[2] * (
            self.fdm["position/h-sl-ft"] * FT - alt0
        )
        self._R = _enu_rotation(math.radians(lat0), math.radians(lon0))

    # ------------------------------------------------------------------ placement
    def _run_ic(self) -> None:
        sys.stdout.flush()
        sys.stderr.flush()
        with _quiet_output():
            self.fdm.run_ic()

    def _ecef(self) -> np.ndarray:
        f = self.fdm
        return np.array((f["position/ecef-x-ft"], f["position/ecef-y-ft"], f["position/ecef-z-ft"])) * FT

    def local_xy(self) -> tuple[float, float]:
        """(x east, y north) of the aircraft in the origin's tangent plane [m]."""
        enu = self._R @ (self._ecef() - self._ecef0)
        return float(enu[0]), float(enu[1])

    def initialise(
        self, x: float, y: float, h: float, V: float, chi: float, *, gamma: float = 0.0, trim: bool = True
    ) -> None:
        """Place the aircraft at world (x, y, h) flying at airspeed ``V`` on heading ``chi`` (from +x
        towards +y) and climb angle ``gamma``, engine running, trimmed (JSBSim's full trim).

        Raises:
            TrimError: JSBSim found no trim at that condition (speed below stall, above what
                the engine holds, ...), naming the condition.
        """
        values = {"x": x, "y": y, "h": h, "V": V, "chi": chi, "gamma": gamma}
        for key, value in values.items():
            if not math.isfinite(value):
                raise ValueError(f"initial {key}: must be finite, got {value!r}")
        if V <= 0.0:
            raise ValueError(f"initial V: airspeed must be > 0, got {V!r}")
        f = self.fdm
        lat0, lon0, _ = self.origin
        lat, lon = math.radians(lat0), math.radians(lon0)
        a, e2 = 6378137.0, 6.69437999014e-3  # WGS-84: first guess with the local radii of curvature
        w = math.sqrt(1.0 - e2 * math.sin(lat) ** 2)
        m_radius, n_radius = a * (1.0 - e2) / w**3, a / w
        lat_t, lon_t = lat + y / (m_radius + h), lon + x / ((n_radius + h) * math.cos(lat))
        for _ in range(3):  # Newton on the ECEF placement: sub-millimetre after two rounds
            f["ic/lat-geod-rad"] = lat_t
            f["ic/long-gc-rad"] = lon_t
            f["ic/h-sl-ft"] = h / FT
            f["ic/vt-fps"] = V / FT
            f["ic/psi-true-rad"] = math.pi / 2.0 - chi
            f["ic/gamma-rad"] = gamma
            f["ic/phi-rad"] = 0.0
            self._run_ic()
            ex, ey = self.local_xy()
            if abs(ex - x) < 1e-4 and abs(ey - y) < 1e-4:
                break
            lat_t += (y - ey) / (m_radius + h)
            lon_t += (x - ex) / ((n_radius + h) * math.cos(lat))
        f["propulsion/set-running"] = -1
        f["fcs/mixture-cmd-norm"] = 1.0
        f["fcs/throttle-cmd-norm"] = 0.7
        if trim:
            self.trim()

    def trim(self) -> None:
        """JSBSim's full trim (``simulation/do_simple_trim`` = 1) at the current initial condition."""
        jsbsim = _quiet_jsbsim()
        f = self.fdm
        try:
            f["simulation/do_simple_trim"] = 1
        except jsbsim.TrimFailureError:
            raise TrimError(
                f"aircraft {self.name}: JSBSim could not trim at airspeed {f['ic/vt-fps'] * FT:.1f} m/s, "
                f"altitude {f['ic/h-sl-ft'] * FT:.0f} m, climb angle {math.degrees(f['ic/gamma-rad']):.1f} deg "
                "(below stall, beyond the engine, or out of the aircraft's tables)"
            ) from None

    # ------------------------------------------------------------------ running
    def set_controls(self, aileron: float, elevator: float, rudder: float, throttle: float) -> None:
        """Surface commands, normalised as JSBSim's FCS takes them: aileron > 0 rolls right,
        elevator > 0 pitches the nose *down* (trailing edge down), rudder > 0 yaws left, throttle 0..1."""
        f = self.fdm
        f["fcs/aileron-cmd-norm"] = min(1.0, max(-1.0, aileron))
        f["fcs/elevator-cmd-norm"] = min(1.0, max(-1.0, elevator))
        f["fcs/rudder-cmd-norm"] = min(1.0, max(-1.0, rudder))
        f["fcs/throttle-cmd-norm"] = min(1.0, max(0.0, throttle))

    def step(self) -> bool:
        """One integration step of ``dt``; False when JSBSim stops (it terminated the run)."""
        return bool(self.fdm.run())

    @property
    def t(self) -> float:
        return float(self.fdm["simulation/sim-time-sec"])

    def set_wind(self, east: float, north: float, up: float) -> None:
        """Steady wind (the velocity of the air, world frame) [m/s]."""
        f = self.fdm
        f["atmosphere/wind-north-fps"] = north / FT
        f["atmosphere/wind-east-fps"] = east / FT
        f["atmosphere/wind-down-fps"] = -up / FT

    def state(self) -> FdmState:
        """The true state now (see :class:`FdmState`)."""
        f = self.fdm
        x, y = self.local_xy()
        v = np.array((f["velocities/v-east-fps"], f["velocities/v-north-fps"], -f["velocities/v-down-fps"])) * FT
        wind = (
            np.array(
                (
                    f["atmosphere/total-wind-east-fps"],
                    f["atmosphere/total-wind-north-fps"],
                    -f["atmosphere/total-wind-down-fps"],
                )
            )
            * FT
        )
        return FdmState(
            t=float(f["simulation/sim-time-sec"]),
            p=np.array((x, y, f["position/h-sl-ft"] * FT)),
            v=v,
            v_air=v - wind,
            airspeed=float(f["velocities/vt-fps"] * FT),
            roll=float(f["attitude/phi-rad"]),
            pitch=float(f["attitude/theta-rad"]),
            yaw=float(math.remainder(f["attitude/psi-rad"], 2.0 * math.pi)),
            rates=np.array((f["velocities/p-rad_sec"], f["velocities/q-rad_sec"], f["velocities/r-rad_sec"])),
            accel=np.array(
                (
                    f["accelerations/a-pilot-x-ft_sec2"],
                    f["accelerations/a-pilot-y-ft_sec2"],
                    f["accelerations/a-pilot-z-ft_sec2"],
                )
            )
            * FT,
            alpha=float(f["aero/alpha-rad"]),
            beta=float(f["aero/beta-rad"]),
            h_agl=float(f["position/h-agl-ft"] * FT),
            load_factor=float(f["accelerations/Nz"]),
            thrust=float(f["propulsion/engine/thrust-lbs"] * LBF),
        )

    def mass_properties(self) -> tuple[float, float]:
        """(mass [kg], wing area [m^2]) of the loaded aircraft."""
        f = self.fdm
        return float(f["inertia/weight-lbs"] * LB), float(f["metrics/Sw-sqft"] * SQFT)
