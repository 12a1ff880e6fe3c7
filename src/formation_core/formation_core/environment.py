"""The air the aircraft fly in: steady wind, discrete gusts and continuous turbulence.

The ``environment:`` block of a scenario (docs/scenarios.md) becomes an :class:`Environment`.
It is ROS-free data plus two views of it for a flight dynamics model:

* :func:`jsbsim_properties` - the JSBSim property assignments (steady wind, turbulence model,
  severity, intensity, seed) that make JSBSim's own atmosphere model (``FGWinds``) produce it;
* :meth:`Environment.gust_at` - the discrete gusts at time t, which the plant adds to the
  steady wind at every step (:func:`jsbsim_wind_properties` writes the sum).

Turbulence is JSBSim's MIL-F-8785C / MIL-HDBK-1797 model (``FGWinds``): a Dryden spectrum
whose scale lengths and intensities depend on the altitude. Below 1000 ft the intensity is set
by the wind speed at 20 ft (sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 +
0.000823 h)^0.4, MIL-F-8785C Figs. 10-11); above 2000 ft by the probability-of-exceedance curve
``severity`` (Fig. 7), linearly blended in between. ``dryden`` selects ``atmosphere/turb-type``
3 (JSBSim's "Milspec": the MIL-HDBK-1797 difference equations), ``tustin`` type 4 (the same
Dryden spectrum, Tustin-discretised). Severity names map to JSBSim's documented pairs:
light = W20 15 kt / index 3 (1e-2), moderate = 30 kt / 4 (1e-3), severe = 45 kt / 6 (1e-5).

A discrete gust is JSBSim's 1 - cosine profile (``FGWinds::CosineGustProfile``): it ramps up as
(1 - cos(pi s / rise)) / 2 over ``rise_s``, holds for ``hold_s`` and ramps down over ``fall_s``;
with ``hold_s = 0`` and ``rise_s = fall_s`` it is the classic MIL-F-8785C 1 - cosine gust.

Frames: the stack's world frame (x east, y north, z up) in m/s; JSBSim takes north/east/down in
ft/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "FT",
    "MAX_WIND",
    "SEVERITIES",
    "TURBULENCE_MODELS",
    "Environment",
    "Gust",
    "Turbulence",
    "jsbsim_properties",
    "jsbsim_wind_properties",
]

FT = 0.3048  #: metres per foot
KT = 0.514444  #: m/s per knot
MAX_WIND = 30.0
"""Largest steady wind, gust amplitude or 20 ft wind speed a scenario may ask for [m/s] (58 kt:
beyond it a light aircraft cannot hold its track)."""

TURBULENCE_MODELS = {"none": 0, "dryden": 3, "tustin": 4}
"""Scenario name -> JSBSim ``atmosphere/turb-type`` (FGWinds::tType)."""

SEVERITIES = {"light": (15.0, 3), "moderate": (30.0, 4), "severe": (45.0, 6)}
"""Severity -> (wind speed at 20 ft [kt], probability-of-exceedance index), FGWinds.h's table."""


@dataclass(frozen=True)
class Gust:
    """One discrete 1 - cosine gust (JSBSim's profile), in the world frame.

    Attributes:
        start_s: when it starts [s].
        amplitude_mps: peak speed [m/s].
        direction: unit vector (east, north, up) the air moves towards.
        rise_s, hold_s, fall_s: ramp-up, plateau and ramp-down durations [s].
    """

    start_s: float
    amplitude_mps: float
    direction: tuple[float, float, float]
    rise_s: float
    hold_s: float = 0.0
    fall_s: float = 0.0

    def factor(self, t: float) -> float:
        """The profile in [0, 1] at time t (FGWinds::CosineGustProfile)."""
        s = t - self.start_s
        if s < 0.0:
            return 0.0
        if s <= self.rise_s:
            return 0.5 * (1.0 - math.cos(math.pi * s / self.rise_s))
        s -= self.rise_s
        if s <= self.hold_s:
            return 1.0
        s -= self.hold_s
        if s <= self.fall_s:
            return 0.5 * (1.0 - math.cos(math.pi * (1.0 - s / self.fall_s)))
        return 0.0

    def at(self, t: float) -> np.ndarray:
        """Gust velocity (east, north, up) at time t [m/s]."""
        return (self.amplitude_mps * self.factor(t)) * np.asarray(self.direction, dtype=float)

    def to_spec(self) -> dict:
        return {
            "start_s": self.start_s,
            "amplitude_mps": self.amplitude_mps,
            "direction": list(self.direction),
            "rise_s": self.rise_s,
            "hold_s": self.hold_s,
            "fall_s": self.fall_s,
        }


@dataclass(frozen=True)
class Turbulence:
    """Continuous turbulence (JSBSim's MIL-F-8785C Dryden models).

    Attributes:
        model: ``none``, ``dryden`` or ``tustin`` (:data:`TURBULENCE_MODELS`).
        severity: ``light``, ``moderate`` or ``severe`` (:data:`SEVERITIES`).
        windspeed_at_20ft_mps: W20, the low-altitude intensity (sigma_w = 0.1 W20) [m/s];
            None: the severity's own (15 / 30 / 45 kt).
        seed: JSBSim's atmosphere random seed (mixed with the agent id).
    """

    model: str = "none"
    severity: str = "moderate"
    windspeed_at_20ft_mps: float | None = None
    seed: int = 0

    @property
    def w20_mps(self) -> float:
        """The wind speed at 20 ft in effect [m/s]."""
        if self.windspeed_at_20ft_mps is not None:
            return float(self.windspeed_at_20ft_mps)
        return SEVERITIES[self.severity][0] * KT

    def sigma_w_low(self) -> float:
        """Vertical RMS intensity below 1000 ft, 0.1 W20 (MIL-F-8785C) [m/s]."""
        return 0.1 * self.w20_mps if self.model != "none" else 0.0

    def to_spec(self) -> dict:
        out: dict = {"model": self.model, "severity": self.severity, "seed": self.seed}
        if self.windspeed_at_20ft_mps is not None:
            out["windspeed_at_20ft_mps"] = self.windspeed_at_20ft_mps
        return out


@dataclass(frozen=True)
class Environment:
    """Steady wind + discrete gusts + turbulence (the ``environment:`` block)."""

    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gusts: tuple[Gust, ...] = ()
    turbulence: Turbulence = field(default_factory=Turbulence)

    def gust_at(self, t: float) -> np.ndarray:
        """Sum of the discrete gusts at time t, (east, north, up) [m/s]."""
        out = np.zeros(3)
        for gust in self.gusts:
            out += gust.at(t)
        return out

    def wind_at(self, t: float) -> np.ndarray:
        """Steady wind plus gusts at time t (turbulence is JSBSim's), (east, north, up) [m/s]."""
        return np.asarray(self.wind, dtype=float) + self.gust_at(t)

    def to_spec(self) -> dict:
        return {
            "wind": list(self.wind),
            "gusts": [g.to_spec() for g in self.gusts],
            "turbulence": self.turbulence.to_spec(),
        }


def _seed_for(seed: int, agent_id: int) -> int:
    """A JSBSim random seed (31 bits) from (seed, agent id), well mixed."""
    return int(np.random.SeedSequence((int(seed), int(agent_id))).generate_state(1)[0] & 0x7FFFFFFF)


def jsbsim_wind_properties(env: Environment, t: float) -> dict[str, float]:
    """JSBSim's steady-wind properties for the wind at time t (steady + gusts) [ft/s]."""
    east, north, up = env.wind_at(t)
    return {
        "atmosphere/wind-north-fps": float(north) / FT,
        "atmosphere/wind-east-fps": float(east) / FT,
        "atmosphere/wind-down-fps": -float(up) / FT,
    }


def jsbsim_properties(env: Environment | None, agent_id: int = 0, t: float = 0.0) -> dict[str, float]:
    """The JSBSim property assignments that realise ``env`` for aircraft ``agent_id``.

    Set them once before the flight (``fdm[name] = value``), then at every step write
    :func:`jsbsim_wind_properties` when the environment has gusts. None (still air) turns
    JSBSim's turbulence off (its default type is Milspec with severity 0, i.e. off) and the
    wind to zero. The random seed is set first: the dict keeps that order.
    """
    env = Environment() if env is None else env
    turb = env.turbulence
    props: dict[str, float] = {"atmosphere/randomseed": float(_seed_for(turb.seed, agent_id))}
    props.update(jsbsim_wind_properties(env, t))
    props["atmosphere/turb-type"] = float(TURBULENCE_MODELS[turb.model])
    if turb.model == "none":
        props["atmosphere/turbulence/milspec/severity"] = 0.0
        props["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = 0.0
    else:
        props["atmosphere/turbulence/milspec/severity"] = float(SEVERITIES[turb.severity][1])
        props["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = turb.w20_mps / FT
    return props
