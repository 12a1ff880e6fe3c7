"""The identified airframes (``mavlink_bridge.airframe_id``, ``formation airframe identify``)
against JSBSim itself.

Oracles: JSBSim's own trim routine and property tree, driven here directly (raw ``FGFDMExec``
properties, not the identification code), at airspeeds, climb angles and banks the fit never
saw; and the point-mass model of ``formation_core.flight`` as the bridge evaluates it.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from formation_core.atmosphere import density
from formation_core.errors import ScenarioError
from formation_core.flight import Airframe, G, angle_of_attack, default_airframe, drag, stall_speed
from mavlink_bridge.airframe_id import check_airframe_matches, identify, load_identified
from mavlink_bridge.jsbsim_fdm import LB, LBF, SQFT, JsbsimAircraft, UnknownAircraft, _quiet_output

REPO = Path(__file__).resolve().parents[3]
SHIPPED = {"c172x": REPO / "scenarios/airframes/c172x.yaml", "J3Cub": REPO / "scenarios/airframes/j3cub.yaml"}


def jsbsim_trim(ac: JsbsimAircraft, h: float, V: float, gamma: float = 0.0, phi: float = 0.0) -> dict[str, float]:
    """JSBSim's trim (full, or turn with the bank in ic/phi) and its raw alpha / thrust."""
    import jsbsim

    f = ac.fdm
    ac.initialise(0.0, 0.0, h, V, 0.0, gamma=gamma, trim=False)
    f["ic/phi-rad"] = phi
    try:
        with _quiet_output():
            f["simulation/do_simple_trim"] = 5 if phi else 1
    except jsbsim.TrimFailureError:
        return {}
    return {
        "throttle": f["fcs/throttle-cmd-norm"],
        "alpha": f["aero/alpha-rad"],
        "thrust": f["propulsion/engine/thrust-lbs"] * LBF,
        "gamma": f["flight-path/gamma-rad"],
        "phi": f["attitude/phi-rad"],
    }


@pytest.mark.parametrize("aircraft", sorted(SHIPPED))
def test_model_predicts_jsbsim_trims_it_never_saw(aircraft: str) -> None:
    """At airspeeds off the fit and validation grids (and a climb / turn the fit did not fly),
    the model's alpha and trim thrust, and the thrust map's throttle for the trim's thrust, are
    within the residuals the file states."""
    af, data = load_identified(SHIPPED[aircraft])
    h, lim, res = data.altitude_m, data.limits, data.residuals
    alpha_tol = max(res["fit_alpha_deg"]["max"], res["validation_alpha_deg"]["max"])
    thrust_tol = max(res["fit_thrust_n"]["max"], res["validation_thrust_n"]["max"])
    throttle_tol = res["thrust_map_throttle"]["max"]
    ac = JsbsimAircraft(aircraft, rate_hz=120.0)
    errors_alpha, errors_thrust, errors_throttle = [], [], []
    span = lim.v_max_trim_mps - lim.v_min_mps
    for frac, gamma_deg, phi_deg in ((0.13, 0.0, 0.0), (0.41, 3.0, 0.0), (0.58, 0.0, 40.0), (0.87, -3.0, 0.0)):
        V = lim.v_min_mps + frac * span
        trim = jsbsim_trim(ac, h, V, math.radians(gamma_deg), math.radians(phi_deg))
        assert trim, f"JSBSim did not trim {aircraft} at {V:.1f} m/s, gamma {gamma_deg}, phi {phi_deg}"
        n = math.cos(trim["gamma"]) / math.cos(trim["phi"])
        alpha = float(angle_of_attack(V, h, n, af))
        thrust = float(drag(V, h, n, af)) + af.mass * G * math.sin(trim["gamma"])
        errors_alpha.append(math.degrees(alpha - trim["alpha"]))
        errors_thrust.append(thrust - trim["thrust"])
        errors_throttle.append(data.thrust_map.throttle_for(V, trim["thrust"]) - trim["throttle"])
    assert np.max(np.abs(errors_alpha)) <= alpha_tol, errors_alpha
    assert np.max(np.abs(errors_thrust)) <= thrust_tol, errors_thrust
    assert np.max(np.abs(errors_throttle)) <= throttle_tol, errors_throttle
    # and the stated residuals are those of a usable model (the bridge's point of view)
    assert alpha_tol < 1.5 and thrust_tol / af.mass < 0.2 and throttle_tol < 0.05


@pytest.mark.parametrize("aircraft", sorted(SHIPPED))
def test_mass_wing_area_and_stall_are_jsbsims(aircraft: str) -> None:
    import jsbsim
    from mavlink_bridge.jsbsim_fdm import jsbsim_root

    af, data = load_identified(SHIPPED[aircraft])
    fdm = jsbsim.FGFDMExec(str(jsbsim_root()), None)
    fdm.set_debug_level(0)
    assert fdm.load_model(aircraft)
    fdm["ic/h-sl-ft"] = 1000.0
    with _quiet_output():
        fdm.run_ic()  # loads the fuel: the mass in flight
    assert af.mass == pytest.approx(fdm["inertia/weight-lbs"] * LB, rel=1e-5)
    assert af.wing_area == pytest.approx(fdm["metrics/Sw-sqft"] * SQFT, rel=1e-5)
    # The model's stall speed is JSBSim's lowest level trim: 3 % below it JSBSim trims nothing.
    v_s = data.limits.stall_speed_mps
    assert float(stall_speed(af, data.altitude_m)) == pytest.approx(v_s, rel=1e-4)
    ac = JsbsimAircraft(aircraft, rate_hz=120.0)
    assert jsbsim_trim(ac, data.altitude_m, 1.02 * v_s)
    assert not jsbsim_trim(ac, data.altitude_m, 0.97 * v_s)
    lim = data.limits
    assert lim.v_min_mps == pytest.approx(1.3 * v_s, rel=1e-5)
    assert lim.v_min_mps < lim.cruise_speed_mps <= lim.v_max_mps
    # the limits are the model's with the thrust tables, at cruise (rounded to 6 digits in the file)
    qS = 0.5 * float(density(data.altitude_m)) * lim.cruise_speed_mps**2 * af.wing_area
    d_level = qS * af.cd0 + af.k_induced * af.weight**2 / qS
    assert af.thrust_max == pytest.approx(float(data.thrust_curve(lim.cruise_speed_mps)), rel=1e-4)
    assert lim.along_track_accel_max_mps2 == pytest.approx((af.thrust_max - d_level) / af.mass, rel=1e-3)
    assert lim.along_track_brake_mps2 == pytest.approx((af.thrust_min - d_level) / af.mass, rel=1e-3)
    n = math.sqrt((af.thrust_max - qS * af.cd0) * qS / af.k_induced) / af.weight
    assert lim.sustained_load_factor == pytest.approx(min(n, af.cl_max * qS / af.weight), rel=1e-3)
    n_bank = min(lim.sustained_load_factor, 1.0 / math.cos(af.bank_max))
    assert lim.u_max_mps2 == pytest.approx(G * math.sqrt(n_bank**2 - 1.0), rel=1e-4)
    # and the model holds level flight at v_max on the thrust table, not 5 % faster
    for V, holds in ((lim.v_max_mps, True), (1.05 * lim.v_max_thrust_mps, False)):
        assert (float(data.thrust_curve(V)) >= float(drag(V, data.altitude_m, 1.0, af))) is holds


def formation(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "formation_bringup.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=180,
        check=False,
    )


def _assert_same(a: tuple[Airframe, object], b: tuple[Airframe, object]) -> None:
    (af_a, data_a), (af_b, data_b) = a, b
    for key in Airframe.numeric_fields():
        assert getattr(af_a, key) == pytest.approx(getattr(af_b, key), rel=1e-4, abs=1e-9), key
    for key, value in dataclasses.asdict(data_a.limits).items():
        assert value == pytest.approx(getattr(data_b.limits, key), rel=1e-4), key
    np.testing.assert_allclose(data_a.thrust_curve.values, data_b.thrust_curve.values, rtol=1e-4)
    np.testing.assert_allclose(data_a.idle_thrust_curve.values, data_b.idle_thrust_curve.values, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(data_a.thrust_map.thrust_n, data_b.thrust_map.thrust_n, rtol=1e-4, atol=1e-3)


def test_cli_end_to_end_reproduces_the_shipped_j3cub(tmp_path: Path) -> None:
    out = tmp_path / "j3cub.yaml"
    run = formation("airframe", "identify", "--aircraft", "J3Cub", "-o", str(out), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "residuals" in run.stdout and "validation_thrust_n" in run.stdout and "u_max" in run.stdout
    _assert_same(load_identified(out), load_identified(SHIPPED["J3Cub"]))
    # the shipped file's header names the command that made it
    header = SHIPPED["J3Cub"].read_text(encoding="utf-8").splitlines()[:4]
    assert "#   formation airframe identify --aircraft J3Cub -o scenarios/airframes/j3cub.yaml" in header


def test_fresh_identification_equals_the_shipped_c172x() -> None:
    result = identify("c172x")
    shipped = load_identified(SHIPPED["c172x"])
    _assert_same((result.airframe, result.data), shipped)
    assert result.data.jsbsim_version == shipped[1].jsbsim_version


def test_unknown_aircraft_lists_those_available(capsys: pytest.CaptureFixture[str]) -> None:
    from formation_bringup.cli import main

    with pytest.raises(UnknownAircraft, match=r"unknown JSBSim aircraft 'c172'.*available: .*c172x"):
        identify("c172")
    assert main(["airframe", "identify", "--aircraft", "nope"]) == 2  # the CLI in-process: exit 2, no traceback
    err = capsys.readouterr().err
    assert err.startswith("formation airframe: error: aircraft: unknown JSBSim aircraft 'nope'")
    assert "J3Cub" in err and "c172x" in err


def test_mismatch_warns_with_numbers(capsys: pytest.CaptureFixture[str]) -> None:
    from formation_bringup.cli import main

    warnings = check_airframe_matches(default_airframe(), "c172x")
    assert len(warnings) == 2
    assert warnings[0].startswith("airframe.mass: 25 kg") and "1125 kg" in warnings[0]
    assert warnings[1].startswith("airframe.wing_area: 1.5 m^2") and "16.17 m^2" in warnings[1]
    af, _ = load_identified(SHIPPED["c172x"])
    assert check_airframe_matches(af, "c172x") == []
    assert check_airframe_matches(dataclasses.replace(af, mass=1.15 * af.mass), "c172x") == []
    heavy = check_airframe_matches(dataclasses.replace(af, mass=1.25 * af.mass), "c172x")
    assert len(heavy) == 1 and "25 % above" in heavy[0]
    # the J3Cub's airframe flown as a c172x: mass far off, wing area within 20 %
    cub, _ = load_identified(SHIPPED["J3Cub"])
    assert [w.split(":")[0] for w in check_airframe_matches(cub, "c172x")] == ["airframe.mass"]
    assert main(["airframe", "check", str(SHIPPED["J3Cub"]), "--aircraft", "c172x"]) == 1
    assert "warning: airframe.mass: 438.7 kg" in capsys.readouterr().err
    assert main(["airframe", "check", str(SHIPPED["c172x"]), "--aircraft", "c172x"]) == 0


def test_identified_file_errors_name_the_field(tmp_path: Path) -> None:
    data = yaml.safe_load(SHIPPED["c172x"].read_text(encoding="utf-8"))
    # Airframe.from_yaml reads an identified file (the record is ignored) ...
    assert Airframe.from_yaml(SHIPPED["c172x"]).mass == data["mass"]
    # ... but still rejects unknown keys
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**data, "identifed": {}}), encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"airframe\.identifed: unknown airframe field"):
        Airframe.from_yaml(bad)
    del data["identified"]["limits"]["v_max_mps"]
    bad.write_text(yaml.safe_dump(data), encoding="utf-8")
    with pytest.raises(
        ScenarioError, match=r"identified\.limits\.v_max_mps: must be a number, got NoneType None \(in "
    ):
        load_identified(bad)
    data = yaml.safe_load(SHIPPED["c172x"].read_text(encoding="utf-8"))
    data["identified"]["thrust_curve"]["thrust_n"].pop()
    bad.write_text(yaml.safe_dump(data), encoding="utf-8")
    with pytest.raises(
        ScenarioError, match=r"identified\.thrust_curve: airspeed_mps has 12 entries but thrust_n has 11"
    ):
        load_identified(bad)
    with pytest.raises(ScenarioError, match="identified: missing"):
        load_identified(REPO / "scenarios/airframes/agile.yaml")
