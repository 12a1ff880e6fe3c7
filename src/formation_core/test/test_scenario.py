"""Scenario loading: conversion, defaults, every error class (field path asserted), round trip."""

from __future__ import annotations

import copy
import importlib.util
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from formation_core.errors import ScenarioError
from formation_core.gains import ControllerGains
from formation_core.obstacles import Circle, Rectangle
from formation_core.scenario import MAX_STEPS, Scenario, load_scenario, scenario_to_mapping

# Zhao's 7-agent example scaled by 10 (1-based edges, as written in files).
NOMINAL = [[20, 0], [10, 10], [10, -10], [0, 10], [0, -10], [-10, 10], [-10, -10]]
EDGES = [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]
POSITIONS = [[-60.0 + 6.0 * i, -50.0] for i in range(7)]


def base() -> dict[str, Any]:
    return {
        "name": "minimal",
        "duration": 40.0,
        "formation": {"nominal": copy.deepcopy(NOMINAL), "edges": copy.deepcopy(EDGES), "leaders": [1, 2, 3]},
        "initial": {"positions": copy.deepcopy(POSITIONS)},
        "maneuver": [{"t": 0.0}, {"t": 10.0, "b": [450.0, 0.0]}],
    }


def with_(path: str, value: Any, data: dict[str, Any] | None = None) -> dict[str, Any]:
    """Copy of ``data`` (default base()) with the dotted ``path`` set (``-`` deletes)."""
    out = copy.deepcopy(data) if data is not None else base()
    keys = path.split(".")
    node = out
    for key in keys[:-1]:
        node = node.setdefault(key, {})
    if value == "-":
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return out


def error_of(data: Any) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        load_scenario(data)
    return info.value


def kf_parts(kf: Any) -> tuple[float, np.ndarray, np.ndarray]:
    if isinstance(kf, dict):
        return kf["t"], kf["A"], kf["b"]
    return kf.t, kf.A, kf.b


# --------------------------------------------------------------------------- valid input


def test_minimal_scenario_is_converted_with_defaults() -> None:
    s = load_scenario(base())
    assert isinstance(s, Scenario)
    assert s.name == "minimal" and s.source is None
    assert s.dt == 0.1 and s.duration == 40.0 and s.steps == 400
    assert s.nominal.shape == (7, 2) and s.dim == 2 and s.num_agents == 7
    assert s.edges[0] == (0, 1) and s.edges[2] == (2, 4) and len(s.edges) == 12
    assert s.leaders == [0, 1, 2] and s.followers == [3, 4, 5, 6]
    np.testing.assert_array_equal(s.p0, POSITIONS)
    np.testing.assert_array_equal(s.v0, [[15.0, 0.0]] * 7)  # default: v_min along +x
    assert (s.v_min, s.v_max, s.u_max) == (15.0, 80.0, 20.0)
    assert s.agent_radius == 1.0 and s.tracking_tolerance == 10.0
    assert s.gains == ControllerGains()
    assert s.obstacles == [] and s.virtual_leader is True and s.method_default == "proposed"
    t0, A0, b0 = kf_parts(s.keyframes[0])
    t1, A1, b1 = kf_parts(s.keyframes[1])
    assert (t0, t1) == (0.0, 10.0)
    np.testing.assert_array_equal(A0, np.eye(2))
    np.testing.assert_array_equal(A1, np.eye(2))
    np.testing.assert_array_equal(b0, [0.0, 0.0])
    np.testing.assert_array_equal(b1, [450.0, 0.0])
    with pytest.raises(ValueError):
        s.p0[0, 0] = 1.0  # arrays are read-only


def test_yaml_file_with_every_section(tmp_path: Path) -> None:
    text = """
name: full
description: every section once
dt: 5e-2          # YAML 1.1 would read this as a string
duration: 2
formation:
  nominal: [[20, 0], [10, 10], [10, -10], [0, 10], [0, -10], [-10, 10], [-10, -10]]
  edges: [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]
  leaders: [1, 2, 3]
initial:
  positions: {random_box: {min: [-50, -60], max: [-40, -50], seed: 4}}
  velocities: {speed: 45, heading_range: [-1.5707963, 1.5707963], seed: 5}
maneuver:
  - {t: 0, A: [[1, 0], [0, 1]], b: [0, 0]}
  - {t: 6, A: [[1, 0], [0, 0.5]], b: [270, 0]}
obstacles:
  - {rect: [-10, -5, 60, 6], id: wall}
  - {circle: {center: [300, 0], radius: 20}, appear_at: 13, vanish_at: 19}
limits: {v_min: 1, v_max: 80, u_max: 2}
agent_radius: 0.5
tracking_tolerance: 10
controller: {kp_leader: 1.2, d_react: 25}
virtual_leader: {enabled: false}
method_default: affine
"""
    path = tmp_path / "full.yaml"
    path.write_text(text)
    s = load_scenario(path)
    assert s.source == str(path) and s.description == "every section once"
    assert s.dt == 0.05 and s.steps == 40
    assert isinstance(s.obstacles[0], Rectangle) and s.obstacles[0].id == "wall"
    assert isinstance(s.obstacles[1], Circle) and s.obstacles[1].id == "obs1" and s.obstacles[1].appear_at == 13.0
    assert s.gains.kp_leader == 1.2 and s.gains.d_react == 25.0 and s.gains.kv_leader == ControllerGains().kv_leader
    assert s.virtual_leader is False and s.method_default == "affine"
    assert (s.v_min, s.u_max, s.agent_radius) == (1.0, 2.0, 0.5)
    speeds = np.hypot(s.v0[:, 0], s.v0[:, 1])
    np.testing.assert_allclose(speeds, 45.0)
    assert np.all(np.abs(np.arctan2(s.v0[:, 1], s.v0[:, 0])) <= 1.5707963 + 1e-12)


def test_three_dimensional_scenario() -> None:
    data = {
        "name": "tetra",
        "duration": 1.0,
        "formation": {
            "nominal": [[0, 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 10], [5, 5, 5]],
            "edges": [[1, 2], [1, 3], [1, 4], [2, 3], [2, 4], [3, 4], [5, 1], [5, 2], [5, 3], [5, 4]],
            "leaders": [1, 2, 3, 4],
        },
        "initial": {"positions": {"random_box": {"min": [0, 0, 100], "max": [20, 20, 100], "seed": 1}}},
        "maneuver": [{"t": 0}],
        "obstacles": [{"circle": {"center": [10, 10], "radius": 3}}],
    }
    s = load_scenario(data)
    assert s.p0.shape == (5, 3) and np.all(s.p0[:, 2] == 100.0)
    assert s.v0.shape == (5, 3) and np.all(s.v0[:, 0] == 15.0) and np.all(s.v0[:, 1:] == 0.0)
    assert np.all(np.hypot(s.p0[:, 0] - 10, s.p0[:, 1] - 10) >= 3 + 1)  # horizontal clearance
    np.testing.assert_array_equal(kf_parts(s.keyframes[0])[1], np.eye(3))


# --------------------------------------------------------------------------- random initial states


def _box_scenario(seed: int, obstacles: list | None = None, **box: Any) -> dict[str, Any]:
    spec = {"min": [-50, -60], "max": [-20, -30], "seed": seed, **box}
    data = with_("initial.positions", {"random_box": spec})
    if obstacles is not None:
        data["obstacles"] = obstacles
    return data


def test_random_box_is_deterministic_separated_and_clear_of_obstacles() -> None:
    # the rectangle x in [-40, -30], y in [-50, -40] sits in the middle of the box
    obstacles = [{"rect": [-40, -50, 10, 10]}]
    a = load_scenario(_box_scenario(11, obstacles, min_separation=4.0))
    b = load_scenario(_box_scenario(11, obstacles, min_separation=4.0))
    c = load_scenario(_box_scenario(12, obstacles, min_separation=4.0))
    np.testing.assert_array_equal(a.p0, b.p0)
    assert not np.array_equal(a.p0, c.p0)
    for s in (a, c):
        p = s.p0
        assert np.all((p >= [-50, -60]) & (p <= [-20, -30]))
        gaps = [math.dist(p[i], p[j]) for i in range(7) for j in range(i + 1, 7)]
        assert min(gaps) >= 4.0
        # hand-computed rectangle distance: outside the box grown by the radius (1 m)
        dx = np.maximum(np.maximum(-40 - p[:, 0], p[:, 0] + 30), 0.0)
        dy = np.maximum(np.maximum(-50 - p[:, 1], p[:, 1] + 40), 0.0)
        inside = (p[:, 0] > -40) & (p[:, 0] < -30) & (p[:, 1] > -50) & (p[:, 1] < -40)
        assert not np.any(inside) and np.all(np.hypot(dx, dy) >= 1.0)


def test_random_box_default_separation_is_three_radii_and_ignores_later_obstacles() -> None:
    data = _box_scenario(3, [{"rect": [-55, -65, 40, 40], "appear_at": 5.0}])  # covers the box, but later
    data["agent_radius"] = 2.0
    s = load_scenario(data)
    gaps = [math.dist(s.p0[i], s.p0[j]) for i in range(7) for j in range(i + 1, 7)]
    assert min(gaps) >= 6.0
    assert s.raw["initial"]["positions"]["random_box"]["min_separation"] == 6.0


def test_random_box_gives_up_with_a_clear_error() -> None:
    err = error_of(_box_scenario(0, min_separation=40.0))
    assert err.field == "initial.positions.random_box" and "could not place agent" in str(err)
    err = error_of(_box_scenario(0, [{"rect": [-60, -70, 50, 50]}]))  # box fully covered at t = 0
    assert err.field == "initial.positions.random_box"


def test_normal_velocities_are_seeded() -> None:
    data = with_("initial.velocities", {"mean": [45.0, 0.0], "std": 1.0, "seed": 8})
    a, b = load_scenario(data), load_scenario(data)
    np.testing.assert_array_equal(a.v0, b.v0)
    assert not np.allclose(a.v0, [45.0, 0.0])
    c = load_scenario(with_("initial.velocities", {"mean": [40.0, 5.0], "std": 0.0}))
    np.testing.assert_array_equal(c.v0, [[40.0, 5.0]] * 7)


def test_explicit_velocities() -> None:
    vel = [[float(i), -1.0] for i in range(7)]
    np.testing.assert_array_equal(load_scenario(with_("initial.velocities", vel)).v0, vel)


# --------------------------------------------------------------------------- errors


def test_errors_name_the_field_for_types_ranges_and_non_finite() -> None:
    cases = [
        (with_("dt", "fast"), "dt", "must be a number"),
        (with_("dt", -0.1), "dt", "> 0"),
        (with_("dt", float("nan")), "dt", "NaN"),
        (with_("duration", float("inf")), "duration", "finite"),
        (with_("duration", True), "duration", "number"),
        (with_("duration", 0.25), "duration", "whole number"),
        (with_("duration", 2.0e6), "duration", str(MAX_STEPS)),
        (with_("name", 3), "name", "string"),
        (with_("name", "-"), "name", "required"),
        (with_("limits", {"v_min": 50, "v_max": 40}), "limits.v_min", "<= limits.v_max"),
        (with_("limits", {"u_max": 0}), "limits.u_max", "> 0"),
        (with_("limits", [1, 2]), "limits", "mapping"),
        (with_("agent_radius", 0), "agent_radius", "> 0"),
        (with_("tracking_tolerance", -1), "tracking_tolerance", "> 0"),
        (with_("formation.nominal", [[0, 0], [1, 0], [0, 1, 2]]), "formation.nominal[2]", "components"),
        (with_("formation.nominal", [[0, 0], [1, 1]]), "formation.nominal", "at least d + 1 = 3"),
        (with_("formation.nominal", [[0, 0], [1, 1], [2, "x"]]), "formation.nominal[2][1]", "number"),
        (with_("initial.positions", POSITIONS[:6]), "initial.positions", "expected 7 positions"),
        (with_("initial.positions", [[0, 0, 0]] * 7), "initial.positions[0]", "2 components"),
        (with_("initial.positions", [*POSITIONS[:3], [1e200, 0], *POSITIONS[4:]]), "initial.positions[3]", "overflow"),
        (
            with_("initial.positions", [*POSITIONS[:5], [POSITIONS[1][0] + 1, POSITIONS[1][1]], POSITIONS[6]]),
            "initial.positions[5]",
            "from agent 2",
        ),
        (with_("initial.velocities", [[1, 0]] * 8), "initial.velocities", "expected 7 velocities"),
        (with_("initial.velocities", {"speed": -1}), "initial.velocities.speed", ">= 0"),
        (with_("initial.velocities", {"speed": 5, "heading_range": [1, 0]}), "initial.velocities.heading_range", "lo"),
        (with_("initial.velocities", {"mean": [1, 2, 3]}), "initial.velocities.mean", "2 components"),
        (with_("initial.velocities", {"speed": 5, "std": 1}), "initial.velocities.std", "unknown key"),
        (with_("initial.velocities", {"mean": [1, 2], "seed": -1}), "initial.velocities.seed", ">= 0"),
        (with_("initial.velocities", {"mean": [1, 2], "seed": 1.5}), "initial.velocities.seed", "integer"),
        (with_("virtual_leader", {"enabled": "yes"}), "virtual_leader.enabled", "true or false"),
        (with_("controller", {"kp_leader": -1}), "controller.kp_leader", ">= 0"),
        (with_("controller", "strong"), "controller", "mapping"),
    ]
    for data, field, fragment in cases:
        err = error_of(data)
        assert err.field == field, (field, str(err))
        assert fragment in str(err), (fragment, str(err))


def test_random_box_errors() -> None:
    cases = [
        (_box_scenario(0, min=[-50]), "initial.positions.random_box.min", "2 components"),
        (_box_scenario(0, min=[0, 0], max=[10, -10]), "initial.positions.random_box.min", "exceeds max[1]"),
        (_box_scenario(0, max=[0, float("nan")]), "initial.positions.random_box.max[1]", "NaN"),
        (_box_scenario(0, min_separation=1.5), "initial.positions.random_box.min_separation", "2 * agent_radius"),
        (with_("initial.positions", {"random_box": {"max": [1, 1]}}), "initial.positions.random_box.min", "required"),
    ]
    for data, field, fragment in cases:
        err = error_of(data)
        assert err.field == field, (field, str(err))
        assert fragment in str(err), (fragment, str(err))


def test_unknown_keys_get_did_you_mean() -> None:
    cases = [
        (with_("duraton", 3.0), "duraton", "did you mean 'duration'"),
        (with_("formation.leader", [1, 2, 3]), "formation.leader", "did you mean 'leaders'"),
        (with_("limits", {"vmax": 3}), "limits.vmax", "did you mean 'v_max'"),
        (_box_scenario(0, seeed=3), "initial.positions.random_box.seeed", "did you mean 'seed'"),
        (with_("initial.positions", {"randombox": {}}), "initial.positions.randombox", "did you mean 'random_box'"),
        (with_("method_default", "afine"), "method_default", "did you mean 'affine'"),
        (with_("controller", {"kp_leadr": 1.0}), "controller.kp_leadr", "unknown gain"),
        (with_("virtual_leader", {"enable": True}), "virtual_leader.enable", "did you mean 'enabled'"),
        (with_("maneuver", [{"t": 0, "B": [0, 0]}]), "maneuver[0].B", "did you mean 'b'"),
    ]
    for data, field, fragment in cases:
        err = error_of(data)
        assert err.field == field, (field, str(err))
        assert fragment in str(err), (fragment, str(err))


def test_graph_errors_ids_duplicates_and_one_based_confusion() -> None:
    zero_based = [[i - 1, j - 1] for i, j in EDGES]
    cases = [
        (with_("formation.edges", zero_based), "formation.edges[0]", "looks 0-based"),
        (with_("formation.leaders", [0, 1, 2]), "formation.leaders[0]", "1-based"),
        (with_("formation.edges", [*EDGES, [1, 8]]), "formation.edges[12]", "out of range 1..7"),
        (with_("formation.edges", [*EDGES, [-1, 2]]), "formation.edges[12]", "out of range 1..7"),
        (with_("formation.edges", [*EDGES, [2, 1]]), "formation.edges[12]", "duplicate of formation.edges[0]"),
        (with_("formation.edges", [*EDGES, [3, 3]]), "formation.edges[12]", "self-loop"),
        (with_("formation.edges", [*EDGES, [1, 2, 3]]), "formation.edges[12]", "pair"),
        (with_("formation.edges", [*EDGES, [1.0, 2]]), "formation.edges[12]", "integer"),
        (with_("formation.edges", [e for e in EDGES if 7 not in e]), "formation.edges", "[7] appear in no edge"),
        (with_("formation.edges", []), "formation.edges", "empty"),
        (with_("formation.leaders", [1, 2, 2]), "formation.leaders[2]", "duplicate leader id 2"),
        (with_("formation.leaders", [1, 9]), "formation.leaders[1]", "out of range"),
        (with_("formation.leaders", [1, 2]), "formation.leaders", "at least d + 1 = 3 leaders"),
        (with_("formation.nominal", [*NOMINAL[:6], [20, 0]]), "formation.nominal[6]", "coincides with agent 1"),
        (
            with_(
                "obstacles",
                [{"rect": [100, 0, 1, 1], "id": "a"}, {"circle": {"center": [200, 0], "radius": 1}, "id": "a"}],
            ),
            "obstacles[1].id",
            "duplicate id 'a'",
        ),
    ]
    for data, field, fragment in cases:
        err = error_of(data)
        assert err.field == field, (field, str(err))
        assert fragment in str(err), (fragment, str(err))


def test_disconnected_graph_is_rejected() -> None:
    data = with_("formation.nominal", [[0, 0], [10, 0], [0, 10], [30, 0], [40, 0], [30, 10]])
    data["formation"]["edges"] = [[1, 2], [2, 3], [1, 3], [4, 5], [5, 6], [4, 6]]
    data["initial"]["positions"] = POSITIONS[:6]
    err = error_of(data)
    assert err.field == "formation.edges" and "disconnected" in str(err) and "[4, 5, 6]" in str(err)


def test_explicit_positions_inside_obstacle_or_too_close() -> None:
    inside = with_("obstacles", [{"rect": [-50, -55, 4, 10], "id": "box"}])  # contains agent 3 at (-48, -50)
    err = error_of(inside)
    assert err.field == "initial.positions[2]" and "agent 3" in str(err) and "'box'" in str(err)
    grazing = with_("obstacles", [{"circle": {"center": [-48, -48.5], "radius": 1.0}}])  # 0.5 m clearance < 1 m
    assert error_of(grazing).field == "initial.positions[2]"
    later = with_("obstacles", [{"rect": [-50, -55, 4, 10], "appear_at": 1.0}])
    assert load_scenario(later).p0.shape == (7, 2)  # not active at t = 0
    close = copy.deepcopy(POSITIONS)
    close[5] = [close[1][0] + 1.5, close[1][1] + 0.5]  # 1.58 m from agent 2
    err = error_of(with_("initial.positions", close))
    assert err.field == "initial.positions[5]" and "agent 6" in str(err) and "agent 2" in str(err)


def test_maneuver_errors() -> None:
    cases = [
        (with_("maneuver", []), "maneuver", "empty"),
        (with_("maneuver", [{"t": 0}, {"t": 0}]), "maneuver[1].t", "increase"),
        (with_("maneuver", [{"t": 0, "A": [[1, 0]]}]), "maneuver[0].A", "2x2"),
        (with_("maneuver", [{"t": 0, "A": [[1, 0], [2, 0]]}]), "maneuver[0].A", "singular"),
        (with_("maneuver", [{"t": 0, "b": [1, 2, 3]}]), "maneuver[0].b", "2 components"),
        (with_("maneuver", [{"b": [1, 2]}]), "maneuver[0].t", "required"),
        (with_("maneuver", [{"t": -1}]), "maneuver[0].t", ">= 0"),
        (with_("maneuver", {"scale": 3}), "maneuver", "preset"),
        (with_("maneuver", {"preset": "phase_one"}), "maneuver.preset", "did you mean 'phase1'"),
    ]
    for data, field, fragment in cases:
        err = error_of(data)
        assert err.field == field, (field, str(err))
        assert fragment in str(err), (fragment, str(err))


def _has_phase1() -> bool:
    if importlib.util.find_spec("formation_core.maneuver") is None:
        return False
    return hasattr(importlib.import_module("formation_core.maneuver"), "phase1_keyframes")


@pytest.mark.skipif(not _has_phase1(), reason="formation_core.maneuver.phase1_keyframes not available")
def test_phase1_preset() -> None:
    s = load_scenario(with_("maneuver", {"preset": "phase1", "scale": 1.0, "speed": 45.0}))
    times = [kf_parts(kf)[0] for kf in s.keyframes]
    assert len(times) > 2 and times == sorted(times) and times[0] == 0.0
    assert s.raw["maneuver"] == {"preset": "phase1", "scale": 1.0, "speed": 45.0}
    err = error_of(with_("maneuver", {"preset": "phase1", "scael": 1.0}))
    assert err.field == "maneuver.scael" and "did you mean 'scale'" in str(err)
    err = error_of(with_("maneuver", {"preset": "phase1", "scale": -1.0}))
    assert err.field == "maneuver.scale"


def test_file_level_errors(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: a\nduration: 10\n  formation: 1\n")
    err = error_of(bad)
    assert err.field == str(bad) and "YAML syntax error at line 3" in str(err)
    dup = tmp_path / "dup.yaml"
    dup.write_text("name: a\nduration: 10\nname: b\n")
    err = error_of(dup)
    assert "line 3" in str(err) and "duplicate key 'name'" in str(err)
    empty = tmp_path / "empty.yaml"
    empty.write_text("# nothing\n")
    assert "empty" in str(error_of(empty))
    listing = tmp_path / "list.yaml"
    listing.write_text("- 1\n- 2\n")
    assert "mapping" in str(error_of(listing))
    assert "cannot read" in str(error_of(tmp_path / "missing.yaml"))
    assert error_of(42).field == "<scenario>"


# --------------------------------------------------------------------------- round trip and changes


def test_yaml_round_trip_is_exact(tmp_path: Path) -> None:
    data = _box_scenario(
        21, [{"rect": [-10, -5, 60, 6]}, {"polygon": [[100, 0], [120, 0], [110, 15]], "vanish_at": 9.5}]
    )
    data["initial"]["velocities"] = {"mean": [45.0, 0.0], "std": 1.0, "seed": 3}
    data["controller"] = {"c1": 0.125}
    data["maneuver"] = [{"t": 0.0}, {"t": 6.0, "A": [[1.0, 0.0], [0.0, 0.5]], "b": [270.1, 1.0 / 3.0]}]
    first = load_scenario(data)
    path = tmp_path / "round.yaml"
    path.write_text(yaml.safe_dump(scenario_to_mapping(first), sort_keys=False))
    second = load_scenario(path)
    for name in ("nominal", "p0", "v0"):
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name))
    assert (first.edges, first.leaders, first.obstacles, first.gains) == (
        second.edges,
        second.leaders,
        second.obstacles,
        second.gains,
    )
    for a, b in zip(first.keyframes, second.keyframes, strict=True):
        ta, Aa, ba = kf_parts(a)
        tb, Ab, bb = kf_parts(b)
        assert ta == tb and np.array_equal(Aa, Ab) and np.array_equal(ba, bb)
    assert (first.dt, first.duration, first.steps) == (second.dt, second.duration, second.steps)
    # raw keeps the compact random forms and reproduces the same arrays
    assert "random_box" in first.raw["initial"]["positions"]
    again = load_scenario(yaml.safe_load(yaml.safe_dump(first.raw)))
    np.testing.assert_array_equal(again.p0, first.p0)
    np.testing.assert_array_equal(again.v0, first.v0)


def test_with_changes_revalidates() -> None:
    s = load_scenario(base())
    shorter = s.with_changes(duration=20.0, tracking_tolerance=5.0)
    assert shorter.steps == 200 and shorter.tracking_tolerance == 5.0 and s.steps == 400
    np.testing.assert_array_equal(shorter.p0, s.p0)
    moved = s.with_changes(obstacles=[Circle((0.0, 500.0), 5.0, id="far"), Circle((0.0, 600.0), 5.0)])
    assert [o.id for o in moved.obstacles] == ["far", "obs1"]  # unnamed obstacles get the default id
    with pytest.raises(ScenarioError) as info:
        s.with_changes(dt=-1.0)
    assert info.value.field == "dt"
    with pytest.raises(ScenarioError) as info:
        s.with_changes(duraton=3.0)
    assert "did you mean 'duration'" in str(info.value)
    with pytest.raises(ScenarioError, match="derived"):
        s.with_changes(steps=3)
    p0 = np.array(s.p0)
    p0[1] = p0[0] + [0.5, 0.0]
    with pytest.raises(ScenarioError) as info:
        s.with_changes(p0=p0)
    assert info.value.field == "initial.positions[1]"


def test_documented_example_loads() -> None:
    doc = Path(__file__).resolve().parents[3] / "docs" / "scenarios.md"
    if not doc.exists():
        pytest.skip("docs/scenarios.md not shipped with this install")
    text = doc.read_text()
    block = text.split("```yaml\n", 1)[1].split("```", 1)[0]
    s = load_scenario(yaml.safe_load(block))
    assert s.name == "phase2_wall" and s.steps == 400 and s.leaders == [0, 1, 2]
    assert [o.id for o in s.obstacles] == ["wall", "sudden"]
    assert np.all((s.p0 >= [-50, -60]) & (s.p0 <= [-40, -50]))
