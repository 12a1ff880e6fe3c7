"""International Standard Atmosphere (ISO 2533 / ICAO Doc 7488), 0-20 km.

The paper's point-mass model (eq. 2) needs the drag ``D``, which needs the air
density at the flight altitude; this module supplies it.  Two layers are
implemented:

* troposphere, -500 m .. 11 km: temperature falls linearly at 6.5 K/km,
  ``p = p0 (T / T0) ** (g0 / (L R))``;
* lower stratosphere, 11 km .. 20 km: isothermal at 216.65 K,
  ``p = p11 exp(-g0 (h - 11 km) / (R T11))``.

The ISA layers are defined in *geopotential* altitude, which is what :func:`isa`
takes by default (it is also what a barometric altimeter set to 1013.25 hPa
reads).  Pass ``geometric=True`` for geometric height above mean sea level; the
two differ by about 4 m at 5 km and 19 m at 11 km.

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_core.errors import FormationError

#: Standard gravity [m/s^2] (ISO 2533).
G0 = 9.80665
#: Specific gas constant of dry air, R* / M = 8314.32 / 28.9644 [J/(kg K)].
R_AIR = 287.05287
#: Ratio of specific heats of air [-].
GAMMA_AIR = 1.4
#: Sea-level temperature [K], pressure [Pa] and density [kg/m^3].
T0 = 288.15
P0 = 101325.0
RHO0 = P0 / (R_AIR * T0)
#: Tropospheric lapse rate [K/m] (temperature decreases with height).
LAPSE = 0.0065
#: Tropopause geopotential altitude [m] and its temperature [K] and pressure [Pa].
H_TROPOPAUSE = 11000.0
T11 = T0 - LAPSE * H_TROPOPAUSE
P11 = P0 * (T11 / T0) ** (G0 / (LAPSE * R_AIR))
#: Validity range of this model (input altitude) [m].
H_MIN = -500.0
H_MAX = 20000.0
#: Earth radius used to convert geometric to geopotential altitude [m] (US Std. Atm. 1976).
EARTH_RADIUS = 6356766.0


def geometric_to_geopotential(z: ArrayLike) -> NDArray[np.float64]:
    """Geopotential altitude ``H = r z / (r + z)`` for geometric height ``z`` [m]."""
    z = np.asarray(z, dtype=float)
    return EARTH_RADIUS * z / (EARTH_RADIUS + z)


def _check_altitude(h: ArrayLike, field: str) -> NDArray[np.float64]:
    try:
        h_arr = np.asarray(h, dtype=float)
    except (TypeError, ValueError) as exc:
        raise FormationError(f"{field}: altitude must be a real number or array ({exc})") from None
    if h_arr.ndim == 0:  # one altitude (the common case): plain float checks, same verdicts, no reductions
        value = h_arr.item()
        if not math.isfinite(value):
            raise FormationError(f"{field}: altitude must be finite (got NaN or inf)")
        if H_MIN <= value <= H_MAX:
            return h_arr
    if not np.all(np.isfinite(h_arr)):
        raise FormationError(f"{field}: altitude must be finite (got NaN or inf)")
    if np.any(h_arr < H_MIN) or np.any(h_arr > H_MAX):
        bad = h_arr[(h_arr < H_MIN) | (h_arr > H_MAX)].ravel()[0]
        raise FormationError(f"{field}: altitude {bad:g} m is outside the ISA model range [{H_MIN:g}, {H_MAX:g}] m")
    return h_arr


def isa(
    h: ArrayLike, *, geometric: bool = False, field: str = "h"
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """ISA temperature, pressure, density and speed of sound at altitude ``h``.

    Args:
        h: altitude [m], scalar or any-shape array, in [-500, 20000] m;
            geopotential unless ``geometric`` is set.
        geometric: interpret ``h`` as geometric height above mean sea level.
        field: name used in error messages (e.g. ``"state.h"``).

    Returns:
        ``(T [K], p [Pa], rho [kg/m^3], a [m/s])``, each an array of ``h``'s
        shape (0-d for a scalar input).

    Raises:
        FormationError: NaN/inf or out-of-range altitude; the message names
            ``field``.
    """
    h_arr = _check_altitude(h, field)
    H = geometric_to_geopotential(h_arr) if geometric else h_arr
    T = np.where(H <= H_TROPOPAUSE, T0 - LAPSE * H, T11)
    p_tropo = P0 * (T / T0) ** (G0 / (LAPSE * R_AIR))
    p_strato = P11 * np.exp(-G0 * (H - H_TROPOPAUSE) / (R_AIR * T11))
    p = np.where(H <= H_TROPOPAUSE, p_tropo, p_strato)
    rho = p / (R_AIR * T)
    a = np.sqrt(GAMMA_AIR * R_AIR * T)
    return T, p, rho, a


def density(h: ArrayLike, *, geometric: bool = False, field: str = "h") -> NDArray[np.float64]:
    """ISA air density [kg/m^3] at altitude ``h`` [m]; see :func:`isa`."""
    return isa(h, geometric=geometric, field=field)[2]


def density_unchecked(H: float) -> float:
    """:func:`density` of one geopotential altitude ``H`` [m] in pure float arithmetic.

    For inner loops that integrate one aircraft (mavlink_bridge's vehicle at 50-100 Hz), where
    numpy's per-call overhead is most of the cost. The caller checks the range
    (``H_MIN <= H <= H_MAX``) first; the formulas are :func:`isa`'s.
    """
    if H <= H_TROPOPAUSE:
        T = T0 - LAPSE * H
        p = P0 * (T / T0) ** (G0 / (LAPSE * R_AIR))
    else:
        T = T11
        p = P11 * math.exp(-G0 * (H - H_TROPOPAUSE) / (R_AIR * T11))
    return p / (R_AIR * T)
