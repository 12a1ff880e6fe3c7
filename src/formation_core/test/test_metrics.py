"""Metrics on hand-built FlightRecords with analytically known answers."""

from __future__ import annotations

import itertools
import json
import math
from typing import Any

import numpy as np
import pytest
from formation_core.errors import FormationError
from formation_core.metrics import METRIC_KEYS, compute_metrics, detect_collisions, metrics_json
from formation_core.obstacles import Circle, ObstacleField, Rectangle
from formation_core.result import FlightRecord

DT = 0.1


def record(
    t: np.ndarray,
    p: np.ndarray,
    *,
    p_star: np.ndarray | None = None,
    crashed: np.ndarray | None = None,
    obstacles: list[Any] | None = None,
    agent_radius: float = 1.0,
    tolerance: float = 10.0,
    meta: dict[str, Any] | None = None,
) -> FlightRecord:
    k, n, d = p.shape
    return FlightRecord(
        t=t,
        p=p,
        v=np.zeros_like(p),
        u=np.zeros_like(p),
        p_star=p.copy() if p_star is None else p_star,
        v_star=np.zeros_like(p),
        crashed=np.zeros((k, n), dtype=bool) if crashed is None else crashed,
        leaders=[0],
        vl_p=np.zeros((k, d)),
        vl_v=np.zeros((k, d)),
        speed_scale=np.ones(k),
        obstacles=[] if obstacles is None else obstacles,
        nominal=np.zeros((n, d)),
        edges=[],
        agent_radius=agent_radius,
        tracking_tolerance=tolerance,
        meta={} if meta is None else meta,
    )


def head_on(steps: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """Agent 0 at x = -50.3 + 10 t, agent 1 at x = 50 - 10 t: gap 100.3 - 20 t."""
    t = DT * np.arange(steps + 1)
    p = np.zeros((t.size, 2, 2))
    p[:, 0, 0] = -50.3 + 10.0 * t
    p[:, 1, 0] = 50.0 - 10.0 * t
    return t, p


def fly(t: np.ndarray, p: np.ndarray, obstacles: list[Any], radius: float = 1.0) -> tuple[np.ndarray, np.ndarray, list]:
    """Minimal simulator loop: crash colliding agents (they stop) using detect_collisions."""
    p = p.copy()
    crashed = np.zeros(p.shape[:2], dtype=bool)
    alive = np.ones(p.shape[1], dtype=bool)
    events = []
    field = ObstacleField(obstacles)
    for k in range(t.size):
        if k:
            p[k, ~alive] = p[k - 1, ~alive]  # crashed agents stop
        for event in detect_collisions(p[k], alive, field, t[k], radius):
            events.append((k, *event))
            for agent in (event[1], event[2]) if event[0] == "agent" else (event[1],):
                alive[agent] = False
        crashed[k] = ~alive
    return p, crashed, events


# --------------------------------------------------------------------------- collisions


def test_head_on_collision_step_and_min_distance() -> None:
    t, p = head_on()
    # gap < 2 m  <=>  t > (100.3 - 2) / 20 = 4.915 s: first sample t = 5.0 (k = 50), gap 0.3 m
    flown, crashed, events = fly(t, p, [])
    assert events == [(50, "agent", 0, 1)]
    assert not crashed[49].any() and crashed[50].all()
    m = compute_metrics(record(t, flown, crashed=crashed))
    assert m["collisions"] == 1
    assert m["min_interagent_distance_m"] == pytest.approx(0.3, abs=1e-9)
    # without crashing they pass through each other: still one event; closest samples 0.3 m then 1.7 m
    m = compute_metrics(record(t, p))
    assert m["collisions"] == 1
    assert m["min_interagent_distance_m"] == pytest.approx(0.3, abs=1e-9)


def test_agent_crossing_an_obstacle() -> None:
    # box x in [0, 10], y in [-5, 5]; agent on y = 0 at x = -20 + 4 t (sd = -x while x < 0)
    t = DT * np.arange(101)
    p = np.zeros((t.size, 2, 2))
    p[:, 0, 0] = -20.0 + 4.0 * t
    p[:, 1] = [-100.0, 100.0]  # bystander far away
    box = Rectangle(0.0, -5.0, 10.0, 10.0, id="box")
    flown, crashed, events = fly(t, p, [box])
    # sd < 1 m  <=>  x > -1  <=>  t > 4.75 s: first sample k = 48 (x = -0.8, sd = 0.8)
    assert events == [(48, "obstacle", 0, "box")]
    m = compute_metrics(record(t, flown, crashed=crashed, obstacles=[box]))
    assert m["collisions"] == 1
    assert m["min_obstacle_clearance_m"] == pytest.approx(0.8 - 1.0, abs=1e-9)
    # never crashed: deepest samples x = 4.8 and x = 5.2, 4.8 m inside
    m = compute_metrics(record(t, p, obstacles=[box]))
    assert m["collisions"] == 1
    assert m["min_obstacle_clearance_m"] == pytest.approx(-4.8 - 1.0, abs=1e-9)


def test_obstacle_activity_window_is_respected() -> None:
    t = DT * np.arange(101)
    p = np.zeros((t.size, 1, 2))
    p[:, 0, 0] = -20.0 + 4.0 * t
    sudden = Rectangle(0.0, -5.0, 10.0, 10.0, id="s", appear_at=5.0)
    _, _, events = fly(t, p, [sudden])
    assert events == [(50, "obstacle", 0, "s")]  # x = 0 at t = 5 exactly, the moment it appears
    window = Rectangle(0.0, -5.0, 10.0, 10.0, appear_at=2.0, vanish_at=3.0)
    m = compute_metrics(record(t, p, obstacles=[window]))
    # active on samples t = 2.0 .. 2.9: closest x = -20 + 4 * 2.9 = -8.4
    assert m["collisions"] == 0
    assert m["min_obstacle_clearance_m"] == pytest.approx(8.4 - 1.0, abs=1e-9)
    never = Circle((0.0, 0.0), 1.0, appear_at=100.0)
    assert compute_metrics(record(t, p, obstacles=[never]))["min_obstacle_clearance_m"] is None


def test_three_dimensional_geometry() -> None:
    t = np.array([0.0])
    p = np.array([[[0.0, 0.0, 100.0], [0.0, 0.0, 110.0], [50.0, 0.0, 300.0]]])
    tower = Circle((50.0, 0.0), 3.0, id="tower")  # infinite vertical prism
    m = compute_metrics(record(t, p, obstacles=[tower]))
    assert m["min_interagent_distance_m"] == pytest.approx(10.0)  # altitude counts between agents
    assert m["collisions"] == 1  # only agent 2 inside the tower, whatever its altitude
    assert detect_collisions(p[0], np.ones(3, bool), [tower], 0.0, 1.0) == [("obstacle", 2, "tower")]


def test_detect_collisions_threshold_dead_agents_and_inputs() -> None:
    p = np.array([[0.0, 0.0], [2.0, 0.0], [2.5, 0.0], [10.0, 0.0]])
    alive = np.array([True, True, True, True])
    # 0-1 exactly 2 r apart: not a collision (strict); 1-2 0.5 m apart: collision
    assert detect_collisions(p, alive, None, 0.0, 1.0) == [("agent", 1, 2)]
    assert detect_collisions(p, np.array([True, True, False, True]), None, 0.0, 1.0) == []
    wall = Rectangle(9.5, -1.0, 1.0, 2.0, id="w")
    events = detect_collisions(p, alive, ObstacleField([wall]), 0.0, 1.0)
    assert events == [("agent", 1, 2), ("obstacle", 3, "w")]
    assert detect_collisions(p, alive, [Circle((10.0, 0.0), 0.5)], 0.0, 1.0) == [
        ("agent", 1, 2),
        ("obstacle", 3, "obstacles[0]"),
    ]
    with pytest.raises(FormationError, match="alive"):
        detect_collisions(p, alive[:2], None, 0.0, 1.0)
    with pytest.raises(FormationError, match="p:"):
        detect_collisions(np.zeros(4), alive, None, 0.0, 1.0)
    with pytest.raises(FormationError, match="agent_radius"):
        detect_collisions(p, alive, None, 0.0, 0.0)


@pytest.mark.parametrize("n", [12, 90])  # brute-force path and KD-tree path
def test_record_metrics_agree_with_brute_force_and_per_sample_detection(n: int) -> None:
    rng = np.random.default_rng(n)
    k_count = 15 if n > 64 else 40
    t = DT * np.arange(k_count)
    side = 12.0 if n < 64 else 40.0
    p = rng.uniform(0.0, side, size=(1, n, 2)) + np.cumsum(rng.normal(0.0, 0.5, size=(k_count, n, 2)), axis=0)
    crashed = np.zeros((k_count, n), dtype=bool)
    crashed[k_count // 2 :, 0] = True  # agent 0 crashes half-way
    obstacles = [Circle((side / 2, side / 2), 2.0, id="c"), Rectangle(0.0, 0.0, 3.0, 3.0, id="r", vanish_at=t[5])]
    m = compute_metrics(record(t, p, crashed=crashed, obstacles=obstacles))

    best, agent_pairs, obstacle_pairs, best_sd = math.inf, set(), set(), math.inf
    for k in range(k_count):
        present = [i for i in range(n) if k == 0 or not crashed[k - 1, i]]
        for i, j in itertools.combinations(present, 2):
            gap = math.dist(p[k, i], p[k, j])
            best = min(best, gap)
            if gap < 2.0:
                agent_pairs.add((i, j))
        for o in obstacles:
            if o.active(t[k]):
                for i in present:
                    sd = float(o.signed_distance(p[k, i]))
                    best_sd = min(best_sd, sd)
                    if sd < 1.0:
                        obstacle_pairs.add((i, o.id))
        alive = np.array([i in present for i in range(n)])
        for kind, i, j in detect_collisions(p[k], alive, obstacles, t[k], 1.0):
            assert (i, j) in (agent_pairs if kind == "agent" else obstacle_pairs)
    assert m["min_interagent_distance_m"] == pytest.approx(best, abs=1e-12)
    assert m["min_obstacle_clearance_m"] == pytest.approx(best_sd - 1.0, abs=1e-12)
    assert m["collisions"] == len(agent_pairs) + len(obstacle_pairs) > 0


# --------------------------------------------------------------------------- tracking and bookkeeping


def test_tracking_metrics_with_known_errors() -> None:
    t = np.array([2.0, 3.0, 4.0, 5.0])
    p = np.zeros((4, 2, 2))
    p[:, 1] = [100.0, 0.0]
    p_star = p.copy()
    p_star[:, 0] += [3.0, 4.0]  # error 5 m
    p_star[:, 1] += [0.0, 12.0]  # error 12 m
    m = compute_metrics(record(t, p, p_star=p_star, meta={"wall_time_s": 1.25}))
    assert m["track_accuracy_pct"] == pytest.approx(50.0)
    assert m["rms_tracking_error_m"] == pytest.approx(math.sqrt((25 + 144) / 2))
    assert m["max_tracking_error_m"] == pytest.approx(12.0)
    assert (m["steps"], m["sim_time_s"], m["wall_time_s"]) == (3, 3.0, 1.25)

    crashed = np.zeros((4, 2), dtype=bool)
    crashed[2:, 1] = True  # agent 1 stops counting after two samples
    m = compute_metrics(record(t, p, p_star=p_star, crashed=crashed))
    assert m["track_accuracy_pct"] == pytest.approx(100.0 * 4 / 6)
    assert m["rms_tracking_error_m"] == pytest.approx(math.sqrt((4 * 25 + 2 * 144) / 6))
    assert m["wall_time_s"] == 0.0

    m = compute_metrics(record(t, p, p_star=p_star, crashed=np.ones((4, 2), dtype=bool)))
    assert m["track_accuracy_pct"] == 0.0 and m["rms_tracking_error_m"] is None and m["max_tracking_error_m"] is None


def test_error_equal_to_tolerance_counts_as_tracked() -> None:
    t = np.array([0.0, 1.0])
    p = np.zeros((2, 1, 2))
    p_star = p + np.array([6.0, 8.0])  # exactly 10 m
    assert compute_metrics(record(t, p, p_star=p_star, tolerance=10.0))["track_accuracy_pct"] == 100.0
    assert compute_metrics(record(t, p, p_star=p_star, tolerance=9.999))["track_accuracy_pct"] == 0.0


def test_keys_and_undefined_values() -> None:
    t = np.array([0.0])
    m = compute_metrics(record(t, np.zeros((1, 1, 2))))
    assert tuple(m) == METRIC_KEYS
    assert m["min_interagent_distance_m"] is None and m["min_obstacle_clearance_m"] is None
    assert m["collisions"] == 0 and m["steps"] == 0 and m["sim_time_s"] == 0.0


def test_metrics_json_is_sorted_exact_and_null_safe() -> None:
    t, p = head_on(10)
    m = compute_metrics(record(t, p, meta={"wall_time_s": 0.1 + 0.2}))
    text = metrics_json(m)
    back = json.loads(text)
    assert back == m and back["wall_time_s"] == 0.1 + 0.2
    assert list(back) == sorted(back)
    assert json.loads(metrics_json({"a": float("inf"), "b": np.float64(1.5), "c": np.int64(3)})) == {
        "a": None,
        "b": 1.5,
        "c": 3,
    }


def test_bad_records_name_the_field() -> None:
    t, p = head_on(3)
    with pytest.raises(FormationError, match=r"record\.p_star"):
        compute_metrics(record(t, p, p_star=p[:, :1]))
    bad = p.copy()
    bad[2, 1, 0] = np.nan
    with pytest.raises(FormationError, match=r"record\.p: non-finite value at index \[2, 1, 0\]"):
        compute_metrics(record(t, bad))
    with pytest.raises(FormationError, match=r"record\.crashed"):
        compute_metrics(record(t, p, crashed=np.zeros((4, 3), dtype=bool)))
    with pytest.raises(FormationError, match=r"record\.agent_radius"):
        compute_metrics(record(t, p, agent_radius=-1.0))
