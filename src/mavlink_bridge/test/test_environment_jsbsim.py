"""formation_core.environment drives a real JSBSim aircraft's atmosphere (FGWinds).

The oracles are JSBSim's own outputs (``atmosphere/total-wind-*-fps``) and MIL-F-8785C: below
1000 ft the Dryden intensities are sigma_w = 0.1 W20 and sigma_u = sigma_v ~ sigma_w
(Fig. 11), W20 = 30 kt for moderate turbulence (FGWinds.h's table)."""

from __future__ import annotations

import numpy as np
import pytest
from formation_core.environment import (
    KT,
    Environment,
    Gust,
    Turbulence,
    jsbsim_properties,
    jsbsim_wind_properties,
)

jsbsim_fdm = pytest.importorskip("mavlink_bridge.jsbsim_fdm")
FT = jsbsim_fdm.FT
RATE = 120.0


def _fly(env: Environment, seconds: float, agent_id: int = 0, every: int = 12, gusty: bool = False) -> np.ndarray:
    """Total wind (east, north, up) [m/s] every ``every`` steps of a c172x flying through ``env``."""
    aircraft = jsbsim_fdm.JsbsimAircraft("c172x", rate_hz=RATE)
    aircraft.initialise(0, 0, 300, 45, 0)
    f = aircraft.fdm
    for name, value in jsbsim_properties(env, agent_id).items():
        f[name] = value
    out = []
    for k in range(int(seconds * RATE)):
        if gusty:
            for name, value in jsbsim_wind_properties(env, aircraft.t).items():
                f[name] = value
        assert aircraft.step()
        if k % every == 0:
            wind = (f["atmosphere/total-wind-east-fps"], f["atmosphere/total-wind-north-fps"])
            out.append((*wind, -f["atmosphere/total-wind-down-fps"], aircraft.t))
    return np.array(out) * np.array([FT, FT, FT, 1.0])


def test_steady_wind_is_the_stated_wind():
    env = Environment(wind=(3.0, -8.0, 0.5))
    w = _fly(env, 2.0)
    assert np.allclose(w[:, :3], [3.0, -8.0, 0.5], atol=1e-9)


def test_gusts_added_every_step_reach_jsbsim():
    gust = Gust(start_s=0.5, amplitude_mps=6.0, direction=(0.0, 0.0, 1.0), rise_s=0.5, hold_s=0.2, fall_s=0.5)
    env = Environment(wind=(0.0, 8.0, 0.0), gusts=(gust,))
    w = _fly(env, 2.0, every=1, gusty=True)
    # JSBSim's winds model runs before the step advances time: the wind at step k is the one set at t_k
    expected = np.array([env.wind_at(t - 1.0 / RATE) for t in w[:, 3]])
    assert np.allclose(w[:, :3], expected, atol=1e-9)
    assert w[:, 2].max() == pytest.approx(6.0, abs=1e-9)


@pytest.mark.parametrize("model", ["dryden", "tustin"])
def test_moderate_turbulence_has_the_milspec_intensity(model):
    env = Environment(wind=(0.0, 8.0, 0.0), turbulence=Turbulence(model, "moderate", seed=3))
    w = _fly(env, 90.0)[:, :3]
    sigma_w = 0.1 * 30.0 * KT  # 1.54 m/s below 1000 ft (MIL-F-8785C)
    rms = (w - np.array([0.0, 8.0, 0.0])).std(axis=0)
    assert np.all(rms > 0.5 * sigma_w) and np.all(rms < 1.6 * sigma_w), rms
    assert np.allclose(w.mean(axis=0), [0.0, 8.0, 0.0], atol=1.2)  # zero-mean about the steady wind


def test_severity_scales_the_turbulence_and_the_seed_fixes_it():
    light = _fly(Environment(turbulence=Turbulence("dryden", "light", seed=1)), 60.0)[:, :3]
    severe = _fly(Environment(turbulence=Turbulence("dryden", "severe", seed=1)), 60.0)[:, :3]
    ratio = np.linalg.norm(severe.std(axis=0)) / np.linalg.norm(light.std(axis=0))
    assert 2.0 < ratio < 4.0  # W20 45 kt vs 15 kt: x3
    again = _fly(Environment(turbulence=Turbulence("dryden", "light", seed=1)), 60.0)[:, :3]
    assert np.array_equal(light, again)
    other = _fly(Environment(turbulence=Turbulence("dryden", "light", seed=1)), 5.0, agent_id=1)[:, :3]
    assert not np.allclose(other, light[: len(other)])
    off = _fly(Environment(turbulence=Turbulence("none")), 5.0)[:, :3]
    assert np.array_equal(off, np.zeros_like(off))
