"""Property-based tests of the scenario's ``environment:`` and ``sensors:`` blocks (docs/scenarios.md).

Every example starts from ``scenarios/phase3_weather.yaml`` with one gust added and changes one
field of those blocks (or the blocks themselves) to NaN, +-inf, a huge, tiny, negative or zero
number, an integer beyond the float range, a wrong type, an empty or short list, or None.

Property: the scenario either loads with values that satisfy the documented ranges (re-checked
here independently of the loader), from which a navigation filter and the JSBSim property
assignments can be built with finite values, or loading raises :class:`ScenarioError` whose
field path starts with the changed field's (for a vector's component: or names the vector, whose
magnitude is checked as a whole). Any other exception fails the test.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from formation_core.environment import MAX_WIND, SEVERITIES, TURBULENCE_MODELS, jsbsim_properties
from formation_core.errors import ScenarioError
from formation_core.scenario import load_scenario
from formation_core.sensors import MAX_LATENCY, NavigationFilter
from hypothesis import given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[2]
BASE = yaml.safe_load((ROOT / "scenarios" / "phase3_weather.yaml").read_text(encoding="utf-8"))
BASE["environment"]["gusts"] = [
    {"start_s": 5.0, "amplitude_mps": 4.0, "direction": [0.0, 0.0, 1.0], "rise_s": 1.0, "hold_s": 0.5, "fall_s": 2.0}
]

#: (path in the mapping, the dotted field path the loader reports)
PATHS: list[tuple[tuple, str]] = [
    (("environment",), "environment"),
    (("environment", "wind"), "environment.wind"),
    (("environment", "wind", 0), "environment.wind[0]"),
    (("environment", "wind", 2), "environment.wind[2]"),
    (("environment", "gusts"), "environment.gusts"),
    (("environment", "gusts", 0), "environment.gusts[0]"),
    *(
        (("environment", "gusts", 0, key), f"environment.gusts[0].{key}")
        for key in ("start_s", "amplitude_mps", "direction", "rise_s", "hold_s", "fall_s")
    ),
    (("environment", "gusts", 0, "direction", 1), "environment.gusts[0].direction[1]"),
    (("environment", "turbulence"), "environment.turbulence"),
    *(
        (("environment", "turbulence", key), f"environment.turbulence.{key}")
        for key in ("model", "severity", "windspeed_at_20ft_mps", "seed")
    ),
    (("sensors",), "sensors"),
    *(
        (("sensors", key), f"sensors.{key}")
        for key in ("position_sigma_m", "velocity_sigma_mps", "rate_hz", "latency_s", "seed", "accel_sigma_mps2")
    ),
]

VALUES = st.one_of(
    st.sampled_from(
        [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-300, -1.0, 0.0, 1.0, 2.5, 10.0, 31.0, 10**400, -(10**400)]
    ),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**6), 10**6),
    st.sampled_from(["", "dryden", "tustin", "none", "severe", "karman", True, False, None, [], {}, [1.0, 2.0]]),
    st.lists(st.floats(-1e3, 1e3), min_size=0, max_size=4),
)


def _set(data: dict, path: tuple, value: Any) -> None:
    node: Any = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


def _check_loaded(scenario) -> None:
    env, sensors = scenario.environment, scenario.sensors
    if env is not None:
        wind = np.asarray(env.wind)
        assert wind.shape == (3,) and np.all(np.isfinite(wind)) and np.linalg.norm(wind) <= MAX_WIND
        for gust in env.gusts:
            assert 0.0 <= gust.start_s < math.inf and 0.0 < gust.amplitude_mps <= MAX_WIND
            assert math.isclose(float(np.linalg.norm(gust.direction)), 1.0, rel_tol=1e-9)
            assert gust.rise_s > 0.0 and gust.fall_s > 0.0 and gust.hold_s >= 0.0
            assert all(math.isfinite(x) for x in (gust.rise_s, gust.hold_s, gust.fall_s))
            assert np.all(np.isfinite(env.gust_at(gust.start_s + gust.rise_s)))
        turb = env.turbulence
        assert turb.model in TURBULENCE_MODELS and turb.severity in SEVERITIES and turb.seed >= 0
        assert turb.windspeed_at_20ft_mps is None or 0.0 <= turb.windspeed_at_20ft_mps <= MAX_WIND
    for agent in (0, 6):
        props = jsbsim_properties(env, agent)
        assert all(math.isfinite(v) for v in props.values())
    if sensors is not None:
        assert sensors.position_sigma_m >= 0.0 and sensors.velocity_sigma_mps >= 0.0 and sensors.accel_sigma_mps2 >= 0.0
        assert 0.0 <= sensors.latency_s <= MAX_LATENCY and sensors.seed >= 0
        assert sensors.rate_hz is None or 0.0 < sensors.rate_hz * scenario.dt <= 1.0 + 1e-9
        nav = NavigationFilter(sensors, 3, scenario.dim, scenario.dt)
        nav.reset(0.0, scenario.p0[3], scenario.v0[3])
        p_est, v_est = nav.update(
            scenario.dt, scenario.p0[3] + scenario.dt * scenario.v0[3], scenario.v0[3], 0 * scenario.v0[3]
        )
        assert np.all(np.isfinite(p_est)) and np.all(np.isfinite(v_est))


@settings(max_examples=60)
@given(st.sampled_from(PATHS), VALUES)
def test_a_changed_field_loads_valid_or_is_named(target, value):
    path, field = target
    data = copy.deepcopy(BASE)
    _set(data, path, value)
    try:
        scenario = load_scenario(data)
    except ScenarioError as err:
        # a vector's component may also be refused by the check of the whole vector (its magnitude)
        vector = field.rsplit("[", 1)[0] if field.endswith("]") else field
        named = err.field in (field, vector) or err.field.startswith((f"{field}.", f"{field}["))
        assert named, (err.field, field, str(err))
        return
    _check_loaded(scenario)
