"""The virtual leader's centroid path re-planned round the obstacles known at the start (D23).

Oracles: the obstacles' own signed distances of every agent's planned place p_i* = A r_i + b
(eq. 22) sampled from the returned keyframes, the original plan's speed, and the geometry of the
wall (which end is nearer to where the straight path crosses it).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from formation_core.centroid_detour import detour_keyframes, plan_detour, plan_keyframes
from formation_core.errors import ScenarioError
from formation_core.maneuver import Keyframe, Maneuver
from formation_core.obstacles import Rectangle
from formation_core.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[3] / "scenarios"
NOMINAL = 5.0 * np.array([[2, 0], [1, 1], [1, -1], [0, 1], [0, -1], [-1, 1], [-1, -1]], dtype=float)
RADIUS = 0.5


def _straight(speed: float = 7.0, duration: float = 40.0) -> list[Keyframe]:
    """Centroid from (0, -60) northwards at ``speed``; A = I (the 15 m x 10 m formation)."""
    b0 = np.array([0.0, -60.0]) - NOMINAL.mean(axis=0)
    return [Keyframe(0.0, np.eye(2), b0), Keyframe(duration, np.eye(2), b0 + np.array([0.0, speed * duration]))]


def _places(keyframes: list[Keyframe], ts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    s = Maneuver(keyframes).evaluate_many(ts)
    places = np.einsum("kij,nj->kni", s.A, NOMINAL) + s.b[:, None, :]
    return places, s.db, s.ddb


def test_a_path_through_a_wall_goes_round_its_nearer_end_with_the_clearance_and_the_speed() -> None:
    # wall from x = -15 to x = 60 across the straight northward path at x = 0: the west end is nearer
    wall = Rectangle(x=-15.0, y=-5.0, width=75.0, height=6.0)
    plan = detour_keyframes(_straight(), NOMINAL, [wall], agent_radius=RADIUS, clearance=2.0, lateral_accel=0.6)
    assert plan.applied and plan.side == 1  # left of a northward path: west
    ts = np.arange(0.0, 40.0, 0.05)
    places, velocity, accel = _places(plan.keyframes, ts)
    clearance = np.asarray(wall.signed_distance(places.reshape(-1, 2))).reshape(places.shape[:2]) - RADIUS
    assert clearance.min() >= 2.0 - 1e-6, clearance.min()
    assert abs(plan.min_clearance - clearance.min()) < 0.05
    # the formation passes west of the wall's west end, every agent of it
    crossing = np.flatnonzero(np.abs(places[:, :, 1] + 2.0) < 4.0)
    assert np.all(places[:, :, 0].reshape(-1)[crossing] < -15.0 - RADIUS - 2.0 + 1e-6)
    # the original speed profile (7 m/s; the keyframes' entrywise interpolation sets a channel's slope
    # to 0 at the knot nearest its extremum: -3 % there), a turn within the planned lateral
    # acceleration (times the interpolation's peak between keyframes), back on the original line
    speed = np.linalg.norm(velocity, axis=1)
    assert np.all(np.abs(speed - 7.0) < 0.35), (speed.min(), speed.max())
    assert np.linalg.norm(accel, axis=1).max() < 2.0
    assert abs(places[-1].mean(axis=0)[0]) < 0.5
    # the straight plan without the detour: the footprint runs through the wall
    straight, _, _ = _places(_straight(), ts)
    assert np.asarray(wall.signed_distance(straight.reshape(-1, 2))).min() < 0.0
    # it ends behind the straight plan by the extra length, at the same speed
    assert 0.0 < plan.delay < 3.0


def test_the_other_end_when_it_is_the_nearer_one() -> None:
    wall = Rectangle(x=-60.0, y=-5.0, width=75.0, height=6.0)  # east end at x = 15: nearer
    plan = detour_keyframes(_straight(), NOMINAL, [wall], agent_radius=RADIUS, clearance=2.0, lateral_accel=0.6)
    assert plan.applied and plan.side == -1
    places, _, _ = _places(plan.keyframes, np.arange(0.0, 40.0, 0.05))
    assert np.asarray(wall.signed_distance(places.reshape(-1, 2))).min() - RADIUS >= 2.0 - 1e-6


def test_a_clear_path_and_a_sudden_obstacle_keep_the_plan() -> None:
    frames = _straight()
    aside = Rectangle(x=40.0, y=-5.0, width=10.0, height=6.0)
    assert detour_keyframes(frames, NOMINAL, [aside], agent_radius=RADIUS, clearance=2.0, lateral_accel=0.6).keyframes
    plan = detour_keyframes(frames, NOMINAL, [aside], agent_radius=RADIUS, clearance=2.0, lateral_accel=0.6)
    assert not plan.applied and plan.keyframes == frames
    # not known before the flight (appears at 5 s): the reactive terms' job, the plan stays
    sudden = Rectangle(x=-15.0, y=-5.0, width=75.0, height=6.0, appear_at=5.0)
    plan = detour_keyframes(frames, NOMINAL, [sudden], agent_radius=RADIUS, clearance=2.0, lateral_accel=0.6)
    assert not plan.applied and plan.keyframes == frames


def test_bad_settings_name_the_field() -> None:
    with pytest.raises(ScenarioError, match=r"detour\.clearance"):
        detour_keyframes(_straight(), NOMINAL, [], agent_radius=RADIUS, clearance=0.0, lateral_accel=0.6)


def test_phase2_detours_for_the_proposed_method_only() -> None:
    sc = load_scenario(SCENARIOS / "phase2.yaml")
    assert sc.gains.vl_detour > 0.0
    plan = plan_detour(sc, "proposed")
    assert plan.applied and plan.side == 1  # round the wall's west end, the nearer one
    assert plan_keyframes(sc, "affine") == sc.keyframes  # the baseline flies the scenario's plan
    off = dataclasses.replace(sc, gains=dataclasses.replace(sc.gains, vl_detour=0.0))
    assert plan_keyframes(off, "proposed") == sc.keyframes
