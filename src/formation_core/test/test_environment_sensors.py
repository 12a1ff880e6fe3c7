"""The scenario's ``environment:`` and ``sensors:`` blocks, the navigation filter, and the ideal
plant flying with sensors (formation_core.environment, .sensors, .simulator)."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from formation_core.environment import FT, KT, Environment, Gust, Turbulence, jsbsim_properties
from formation_core.errors import ScenarioError
from formation_core.metrics import compute_metrics
from formation_core.scenario import load_scenario, scenario_to_mapping
from formation_core.sensors import NavigationFilter, SensorSpec, fusion_gain, predicted_error
from formation_core.simulator import simulate

SCENARIOS = Path(__file__).resolve().parents[3] / "scenarios"


@pytest.fixture(scope="module")
def phase3() -> dict:
    with open(SCENARIOS / "phase3.yaml", encoding="utf-8") as handle:
        return yaml.safe_load(handle)


@pytest.fixture(scope="module")
def weather() -> dict:
    with open(SCENARIOS / "phase3_weather.yaml", encoding="utf-8") as handle:
        return yaml.safe_load(handle)


# ------------------------------------------------------------------ schema

GOOD_ENV = {
    "wind": [0.0, 8.0, 0.0],
    "gusts": [{"start_s": 10.0, "amplitude_mps": 5.0, "direction": [1, 0, 0], "rise_s": 1.0}],
    "turbulence": {"model": "dryden", "severity": "moderate"},
}
GOOD_SENSORS = {"position_sigma_m": 1.5, "velocity_sigma_mps": 0.3, "rate_hz": 5.0, "latency_s": 0.1, "seed": 4}

W20 = "environment.turbulence.windspeed_at_20ft_mps"
BAD = [
    # (section, dotted key path inside it, bad value, field expected, words expected)
    ("environment", "wind", [0.0, 40.0, 0.0], "environment.wind", "magnitude must be <= 30 m/s, got 40"),
    ("environment", "wind", [0.0, float("nan"), 0.0], "environment.wind[1]", "NaN"),
    ("environment", "wind", [1.0, 2.0], "environment.wind", "must have 3 components"),
    ("environment", "wind", [float("inf"), 0, 0], "environment.wind[0]", "must be finite"),
    ("environment", "tornado", 1, "environment.tornado", "unknown key"),
    ("environment", "turbulence.model", "karman", "environment.turbulence.model", "one of none, dryden, tustin"),
    ("environment", "turbulence.severity", "extreme", "environment.turbulence.severity", "light, moderate, severe"),
    ("environment", "turbulence.severity", "moderat", "environment.turbulence.severity", "did you mean 'moderate'"),
    ("environment", "turbulence.windspeed_at_20ft_mps", float("inf"), f"{W20}", "must be finite"),
    ("environment", "turbulence.windspeed_at_20ft_mps", 31.0, f"{W20}", "must be <= 30 m/s"),
    ("environment", "turbulence.seed", -1, "environment.turbulence.seed", ">= 0"),
    ("environment", "gusts.0.rise_s", 0.0, "environment.gusts[0].rise_s", "must be > 0"),
    ("environment", "gusts.0.direction", [0, 0, 0], "environment.gusts[0].direction", "nonzero"),
    ("environment", "gusts.0.amplitude_mps", -1.0, "environment.gusts[0].amplitude_mps", "must be > 0"),
    ("environment", "gusts.0.amplitude_mps", 35.0, "environment.gusts[0].amplitude_mps", "<= 30 m/s"),
    ("environment", "gusts.0.start_s", float("nan"), "environment.gusts[0].start_s", "NaN"),
    ("environment", "gusts.0.hold_s", -1.0, "environment.gusts[0].hold_s", ">= 0"),
    ("sensors", "position_sigma_m", -1.0, "sensors.position_sigma_m", "must be >= 0, got -1"),
    ("sensors", "velocity_sigma_mps", float("nan"), "sensors.velocity_sigma_mps", "NaN"),
    ("sensors", "rate_hz", 0.0, "sensors.rate_hz", "must be > 0"),
    ("sensors", "rate_hz", 1e-300, "sensors.rate_hz", "must be >= 0.01 Hz"),
    ("sensors", "position_sigma_m", 1e308, "sensors.position_sigma_m", "must be <= 1000 m"),
    ("sensors", "velocity_sigma_mps", 101.0, "sensors.velocity_sigma_mps", "must be <= 100 m/s"),
    ("sensors", "rate_hz", 20.0, "sensors.rate_hz", "telemetry rate 1 / dt = 10 Hz, got 20"),
    ("sensors", "latency_s", -0.1, "sensors.latency_s", ">= 0"),
    ("sensors", "latency_s", 2.5, "sensors.latency_s", "must be <= 2 s, got 2.5"),
    ("sensors", "seed", 1.5, "sensors.seed", "must be an integer"),
    ("sensors", "accel_sigma_mps2", -0.1, "sensors.accel_sigma_mps2", ">= 0"),
    ("sensors", "sigma", 1.0, "sensors.sigma", "unknown key"),
]


def _set(mapping: dict, dotted: str, value) -> None:
    keys = dotted.split(".")
    node = mapping
    for key in keys[:-1]:
        node = node[int(key)] if isinstance(node, list) else node[key]
    node[keys[-1]] = value


@pytest.mark.parametrize(("section", "path", "value", "field", "words"), BAD)
def test_bad_field_is_named_with_its_reason(phase3, section, path, value, field, words):
    data = copy.deepcopy(phase3)
    data["environment"] = copy.deepcopy(GOOD_ENV)
    data["sensors"] = dict(GOOD_SENSORS)
    _set(data[section], path, value)
    with pytest.raises(ScenarioError) as err:
        load_scenario(data)
    assert err.value.field == field
    assert words in str(err.value)


def test_good_blocks_read_with_their_defaults(phase3):
    data = copy.deepcopy(phase3)
    data["environment"] = {"gusts": [{"start_s": 3, "amplitude_mps": 4, "direction": [0, 3, 4], "rise_s": 2}]}
    data["sensors"] = {"position_sigma_m": 2}
    s = load_scenario(data)
    assert s.environment.wind == (0.0, 0.0, 0.0) and s.environment.turbulence.model == "none"
    assert s.environment.gusts == (Gust(3.0, 4.0, (0.0, 0.6, 0.8), rise_s=2.0, hold_s=0.0, fall_s=2.0),)
    assert s.sensors == SensorSpec(position_sigma_m=2.0)
    assert s.sensors.fix_rate(s.dt) == 10.0  # one fix per telemetry step by default
    assert load_scenario(s.raw).environment == s.environment


def test_turbulence_needs_a_model(phase3):
    data = copy.deepcopy(phase3)
    data["environment"] = {"turbulence": {"severity": "light"}}
    with pytest.raises(ScenarioError) as err:
        load_scenario(data)
    assert err.value.field == "environment.turbulence.model" and "is required" in str(err.value)


def test_shipped_scenarios_have_no_environment_or_sensors():
    for name in ("phase1", "phase2", "phase3", "contrast"):
        s = load_scenario(SCENARIOS / f"{name}.yaml")
        assert s.environment is None and s.sensors is None
        assert "environment" not in s.raw and "sensors" not in s.raw
        assert "environment" not in scenario_to_mapping(s)


def test_weather_scenario_reads_and_round_trips(weather):
    s = load_scenario(SCENARIOS / "phase3_weather.yaml")
    assert s.environment == Environment(wind=(0.0, 8.0, 0.0), turbulence=Turbulence("dryden", "moderate", None, 13))
    assert s.sensors == SensorSpec(1.5, 0.3, 5.0, 0.1, 13, 0.0)
    assert load_scenario(s.raw).sensors == s.sensors and load_scenario(s.raw).environment == s.environment
    again = load_scenario(yaml.safe_load(yaml.safe_dump(scenario_to_mapping(s))))
    assert again.environment == s.environment and again.sensors == s.sensors
    assert s.with_changes(duration=20.0).sensors == s.sensors
    # the same as phase3 otherwise
    base = load_scenario(SCENARIOS / "phase3.yaml")
    assert np.array_equal(s.p0, base.p0) and np.array_equal(s.v0, base.v0) and s.steps == base.steps


def test_gust_follows_the_one_minus_cosine_profile():
    g = Gust(start_s=2.0, amplitude_mps=6.0, direction=(0.0, 0.6, 0.8), rise_s=1.0, hold_s=2.0, fall_s=4.0)
    assert g.factor(1.99) == 0.0
    assert g.factor(2.5) == pytest.approx(0.5)  # (1 - cos(pi/2)) / 2
    assert g.factor(3.0) == pytest.approx(1.0)
    assert g.factor(4.9) == 1.0
    assert g.factor(5.0 + 1.0) == pytest.approx(0.5 * (1.0 - math.cos(math.pi * 0.75)))
    assert g.factor(9.01) == 0.0
    env = Environment(wind=(1.0, 2.0, 0.0), gusts=(g, g))
    assert np.allclose(env.gust_at(2.5), [0.0, 3.6, 4.8])  # two gusts at half amplitude add up
    assert np.allclose(env.wind_at(2.5), [1.0, 5.6, 4.8])


def test_jsbsim_properties_units_and_models():
    env = Environment(wind=(3.0, -8.0, 0.5), turbulence=Turbulence("tustin", "severe"))
    props = jsbsim_properties(env, agent_id=2)
    assert props["atmosphere/wind-north-fps"] == pytest.approx(-8.0 / FT)
    assert props["atmosphere/wind-east-fps"] == pytest.approx(3.0 / FT)
    assert props["atmosphere/wind-down-fps"] == pytest.approx(-0.5 / FT)
    assert props["atmosphere/turb-type"] == 4.0
    assert props["atmosphere/turbulence/milspec/severity"] == 6.0  # 1e-5, FGWinds.h
    assert props["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] == pytest.approx(45 * KT / FT)
    assert next(iter(props)) == "atmosphere/randomseed"
    assert props["atmosphere/randomseed"] != jsbsim_properties(env, agent_id=3)["atmosphere/randomseed"]
    light = jsbsim_properties(Environment(turbulence=Turbulence("dryden", "light", windspeed_at_20ft_mps=4.0)))
    assert light["atmosphere/turb-type"] == 3.0 and light["atmosphere/turbulence/milspec/severity"] == 3.0
    assert light["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] == pytest.approx(4.0 / FT)
    still = jsbsim_properties(None)
    assert still["atmosphere/turb-type"] == 0.0 and still["atmosphere/wind-north-fps"] == 0.0


# ------------------------------------------------------------------ the navigation filter


def _truth(rng: np.random.Generator, steps: int, dim: int, dt: float):
    """A manoeuvring trajectory integrated exactly with piecewise-constant accelerations."""
    p, v = np.zeros(dim), np.full(dim, 30.0)
    w = rng.uniform(0.2, 0.6, dim)
    out = [(p.copy(), v.copy(), np.zeros(dim))]
    for k in range(steps):
        a = 8.0 * np.sin(w * k * dt)
        p, v = p + dt * v + 0.5 * dt * dt * a, v + dt * a
        out.append((p.copy(), v.copy(), a))
    return out


@pytest.mark.parametrize(
    "spec",
    [
        SensorSpec(position_sigma_m=1.5, velocity_sigma_mps=0.3, rate_hz=5.0, latency_s=0.1),
        SensorSpec(position_sigma_m=3.0, velocity_sigma_mps=0.5, rate_hz=2.0, latency_s=0.6, accel_sigma_mps2=0.3),
    ],
)
def test_filter_error_matches_its_prediction_over_many_seeds(spec):
    dt, dim, steps, burn = 0.1, 3, 300, 100
    errs_p, errs_v = [], []
    for seed in range(40):
        truth = _truth(np.random.default_rng(1000 + seed), steps, dim, dt)
        f = NavigationFilter(SensorSpec(**{**spec.__dict__, "seed": seed}), agent_id=0, dim=dim, dt=dt)
        f.reset(0.0, truth[0][0], truth[0][1])
        for k, (p, v, a) in enumerate(truth):
            pe, ve = f.update(k * dt, p, v, a)
            if k >= burn:
                errs_p.append(pe - p)
                errs_v.append(ve - v)
    rms_p = float(np.sqrt(np.mean(np.square(errs_p))))
    rms_v = float(np.sqrt(np.mean(np.square(errs_v))))
    pred_p, pred_v = predicted_error(spec, dt)
    assert rms_p == pytest.approx(pred_p, rel=0.12)
    assert rms_v == pytest.approx(pred_v, rel=0.12)
    assert rms_p < spec.position_sigma_m  # fusing the IMU beats the raw fixes
    assert abs(float(np.mean(errs_p))) < 0.1 * pred_p  # unbiased


def test_filter_is_deterministic_per_seed_and_agent():
    spec = SensorSpec(position_sigma_m=1.0, velocity_sigma_mps=0.2, rate_hz=5.0, latency_s=0.2, seed=7)
    truth = _truth(np.random.default_rng(0), 60, 2, 0.1)

    def run(agent: int, seed: int = 7) -> np.ndarray:
        f = NavigationFilter(SensorSpec(**{**spec.__dict__, "seed": seed}), agent, 2, 0.1)
        f.reset(0.0, truth[0][0], truth[0][1])
        return np.array([np.concatenate(f.update(k * 0.1, *x)) for k, x in enumerate(truth)])

    assert np.array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))
    assert not np.array_equal(run(3), run(3, seed=8))


def test_perfect_sensor_is_the_truth_exactly():
    truth = _truth(np.random.default_rng(5), 80, 3, 0.1)
    f = NavigationFilter(SensorSpec(), 0, 3, 0.1)
    assert np.array_equal(fusion_gain(SensorSpec(), 0.1), np.eye(2))
    f.reset(0.0, truth[0][0], truth[0][1])
    for k, (p, v, a) in enumerate(truth):
        pe, ve = f.update(k * 0.1, p, v, a)
        assert np.array_equal(pe, p) and np.array_equal(ve, v)


def test_a_fix_arrives_latency_late_and_corrects_the_past():
    """A jump of the true position (at step 50) shows in the estimate exactly latency later: the
    correction is made at the fix's time and propagated to now (noise-free fixes, K = I)."""
    dt, latency = 0.1, 0.3
    f = NavigationFilter(SensorSpec(latency_s=latency), 0, 2, dt)
    v = np.array([20.0, 0.0])
    f.reset(0.0, np.zeros(2), v)
    seen = []
    for k in range(60):
        p = v * k * dt + (np.array([0.0, 10.0]) if k >= 50 else 0.0)
        pe, _ = f.update(k * dt, p, v, np.zeros(2))
        seen.append(pe[1])
        if k >= 53:
            assert np.allclose(pe, p, atol=1e-9)
    assert seen[49:53] == pytest.approx([0.0, 0.0, 0.0, 0.0], abs=1e-9)  # still before the fix arrives
    assert seen[53] == pytest.approx(10.0)


def test_rate_above_the_telemetry_rate_is_refused():
    with pytest.raises(ValueError, match="telemetry rate"):
        NavigationFilter(SensorSpec(rate_hz=20.0), 0, 2, 0.1)


# ------------------------------------------------------------------ the ideal plant with sensors


def _short(data: dict, duration: float, **changes) -> dict:
    out = copy.deepcopy(data)
    out["duration"] = duration
    out["maneuver"] = [kf for kf in out["maneuver"] if kf["t"] <= duration] or out["maneuver"]
    out.update(changes)
    return out


def test_perfect_sensors_fly_the_noise_free_run_bit_for_bit(phase3):
    base = simulate(load_scenario(_short(phase3, 8.0)), backend="numpy")
    for sensors in ({}, {"position_sigma_m": 0.0, "latency_s": 0.0, "rate_hz": 10.0}):
        rec = simulate(load_scenario(_short(phase3, 8.0, sensors=sensors)))
        assert rec.meta["backend"] == "numpy (sensors)"
        assert np.array_equal(rec.p, base.p) and np.array_equal(rec.v, base.v)
        assert rec.meta["sensing"]["position_rms_m"] == 0.0


def test_noisy_sensors_are_deterministic_and_the_record_is_the_true_track(weather):
    scenario = load_scenario(_short(weather, 8.0))
    one, two = simulate(scenario), simulate(scenario)
    assert np.array_equal(one.p, two.p) and np.array_equal(one.v, two.v)
    assert 0.1 < one.meta["sensing"]["position_rms_m"] < 1.5
    clean = simulate(load_scenario(_short(weather, 8.0, sensors=None)), backend="numpy")
    assert not np.allclose(one.p, clean.p, atol=1e-3)  # the noise changed the flight
    # The recorded track obeys the commanded accelerations (|u| <= u_max): its velocity changes by
    # u dt each step and its position by v dt + O(u_max dt^2 / 2) - noisy estimates would jump.
    dt, u_max = scenario.dt, scenario.u_max
    dv = np.diff(one.v, axis=0)
    assert np.allclose(dv, one.u[:-1] * dt, atol=1e-9)
    assert np.all(np.linalg.norm(one.u[:-1], axis=-1) <= u_max * (1 + 1e-9))
    drift = one.p[1:] - one.p[:-1] - dt * one.v[:-1]
    assert np.max(np.linalg.norm(drift, axis=-1)) <= 0.5 * u_max * dt * dt * (1 + 1e-6)


@pytest.mark.parametrize("seed", [0, 1])
def test_phase3_weather_flies_without_collision(weather, seed):
    data = copy.deepcopy(weather)
    data["sensors"]["seed"] = seed
    metrics = compute_metrics(simulate(load_scenario(data)))
    assert metrics["collisions"] == 0
    assert metrics["track_accuracy_pct"] > 50.0
