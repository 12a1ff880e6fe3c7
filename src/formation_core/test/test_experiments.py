"""The paper's experiments (section 5) on the shipped scenarios, and convergence of the core.

These are the batch simulator's acceptance checks (docs/results.md): they run the batch simulator end to end.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from formation_core.agent import LocalAgent, NeighbourSample
from formation_core.maneuver import Maneuver, rotation, scaling, shear
from formation_core.metrics import compute_metrics
from formation_core.obstacles import ObstacleField
from formation_core.scenario import load_scenario
from formation_core.simulator import affine_targets, make_plan, simulate
from formation_core.virtual_leader import VirtualLeader

SCENARIOS = Path(__file__).resolve().parents[3] / "scenarios"


@pytest.fixture(scope="module")
def contrast():
    sc = load_scenario(SCENARIOS / "contrast.yaml")
    return sc, {m: simulate(sc, m) for m in ("proposed", "affine")}


def test_contrast_proposed_avoids_the_sudden_obstacle_and_tracks(contrast) -> None:
    _, runs = contrast
    m = compute_metrics(runs["proposed"])
    assert m["collisions"] == 0
    assert m["track_accuracy_pct"] >= 95.0
    assert m["min_obstacle_clearance_m"] > 0.0


def test_contrast_classic_affine_flies_into_the_sudden_obstacle(contrast) -> None:
    sc, runs = contrast
    rec = runs["affine"]
    sudden = next(o for o in sc.obstacles if o.id == "sudden")
    active = [k for k in range(len(rec.t)) if sudden.active(rec.t[k])]
    clearance = np.array([sudden.signed_distance(rec.p[k, :, :2]).min() for k in active])
    assert clearance.min() < sc.agent_radius  # an agent's disc overlaps the inserted obstacle
    assert compute_metrics(rec)["collisions"] >= 1


def test_phase3_proposed_passes_all_three_obstacles() -> None:
    sc = load_scenario(SCENARIOS / "phase3.yaml")
    rec = simulate(sc, "proposed")
    m = compute_metrics(rec)
    assert m["collisions"] == 0
    assert m["min_obstacle_clearance_m"] > 0.0
    # ... and really passes them: every agent ends beyond the obstacles' far edge (x = 20).
    assert np.all(rec.p[-1, :, 0] > 20.0)


def _hold_scenario(method: str):
    """An obstacle-free maneuver with holds after each keyframe: nominal (20 s, in which the
    agents also gather from their initial offsets), then scaled, rotated and sheared (4 s
    transitions, 10 s holds), all while translating at 40 m/s."""
    base = load_scenario(SCENARIOS / "contrast.yaml")
    shapes = [np.eye(2), scaling(1.0, 0.6), rotation(0.4), shear(0.4) @ rotation(0.4)]
    frames = []
    t = 0.0
    for n, shape in enumerate(shapes):
        hold = 20.0 if n == 0 else 10.0
        for dt in (0.0, hold):  # arrive at t, hold until t + hold
            frames.append({"t": t + dt, "A": 10.0 * shape, "b": np.array([40.0 * (t + dt), 0.0])})
        t += hold + 4.0  # then a 4 s transition to the next shape
    from formation_core.maneuver import Keyframe

    keyframes = [Keyframe(t=f["t"], A=f["A"], b=f["b"]) for f in frames]
    v0 = np.tile([40.0, 0.0], (7, 1))
    return base.with_changes(obstacles=[], keyframes=keyframes, duration=frames[-1]["t"], v0=v0), frames


@pytest.mark.parametrize("method", ["proposed", "affine"])
def test_obstacle_free_maneuvers_converge_after_each_keyframe(method: str) -> None:
    sc, frames = _hold_scenario(method)
    rec = simulate(sc, method)
    err = np.linalg.norm(rec.p - rec.p_star, axis=2).max(axis=1)
    size = max(np.ptp(rec.p_star[k], axis=0).max() for k in range(len(rec.t)))
    for f in frames[1::2]:  # the end of every hold
        k = round(f["t"] / sc.dt)
        assert err[k] < 0.01 * size, f"t = {f['t']} s: error {err[k]:.3f} m >= 1 % of {size:.1f} m"


@pytest.mark.parametrize(("name", "duration"), [("contrast", 8.0), ("phase2", 12.0)])
def test_lockstep_protocol_in_process_reproduces_the_batch_run(name: str, duration: float) -> None:
    """Each agent as its own LocalAgent, seeing only the others' published samples (what the
    distributed nodes do), reproduces simulate() step by step (a second implementation).

    phase2 flies the followers' fallback to their affine targets (D22) round its wall: the
    followers read the affine sample as the leaders do."""
    sc = load_scenario(SCENARIOS / f"{name}.yaml").with_changes(duration=duration)
    batch = simulate(sc, "proposed")
    if name == "phase2":  # the fallback is on and changes the flight within these 12 s (by 19 m)
        assert sc.gains.follower_recall > 0.0
        plain = sc.with_changes(gains=dataclasses.replace(sc.gains, follower_recall=0.0))
        assert np.max(np.abs(simulate(plain, "proposed").p - batch.p)) > 1.0
    plan = make_plan(sc, "proposed")
    agents = [LocalAgent(i, sc.nominal, sc.p0[i], sc.v0[i], sc.agent_radius) for i in range(7)]
    vl = VirtualLeader(plan.maneuver, sc.nominal, sc.gains, sc.p0[sc.leaders].mean(axis=0), adaptive=True)
    field = ObstacleField(sc.obstacles)
    for k in range(sc.steps + 1):
        published = {i: NeighbourSample(a.p.copy(), a.v.copy(), a.a.copy(), a.crashed) for i, a in enumerate(agents)}
        np.testing.assert_allclose(np.array([a.p for a in agents]), batch.p[k], rtol=0, atol=1e-9)
        if k == sc.steps:
            break
        sample = vl.tick(k * sc.dt, sc.dt, np.array([a.apf_force for a in agents if not a.crashed]))
        affine = plan.maneuver.time_warped(sample.tau, sample.speed_scale)
        for a in agents:
            a.step(plan.law, published, affine, sample.p, sample.v, sample.a, field, k * sc.dt, sc.dt)


def test_virtual_leader_slows_the_maneuver_clock_under_large_forces() -> None:
    sc = load_scenario(SCENARIOS / "contrast.yaml")
    man = Maneuver(sc.keyframes)
    vl = VirtualLeader(man, sc.nominal, sc.gains, start_centroid=None, adaptive=True)
    g = sc.gains
    calm = [vl.tick(k * 0.1, 0.1, np.zeros(7)) for k in range(20)]
    assert all(s.speed_scale == 1.0 for s in calm)
    c, _, _ = vl.planned_centroid(calm[-1].tau, 1.0)
    np.testing.assert_allclose(calm[-1].p, c)
    stressed = [vl.tick((20 + k) * 0.1, 0.1, np.full(7, 100.0 * g.vl_force_ref)) for k in range(100)]
    scales = np.array([s.speed_scale for s in stressed])
    assert np.all(np.diff(scales) <= 1e-12)
    assert np.all(np.abs(np.diff(scales)) <= g.vl_rate * 0.1 + 1e-12)
    assert scales[-1] == pytest.approx(g.vl_s_min + (1 - g.vl_s_min) / (1 + 100.0**2), abs=1e-9)
    taus = np.array([s.tau for s in stressed])
    np.testing.assert_allclose(np.diff(taus), scales[:-1] * 0.1)


def test_virtual_leader_joins_from_the_leaders_centroid_continuously() -> None:
    sc = load_scenario(SCENARIOS / "phase3.yaml")
    man = Maneuver(sc.keyframes)
    start = sc.p0[sc.leaders].mean(axis=0)
    vl = VirtualLeader(man, sc.nominal, sc.gains, start_centroid=start, adaptive=False)
    samples = [vl.tick(k * 0.01, 0.01, np.zeros(7)) for k in range(int(sc.gains.vl_join_time / 0.01) + 50)]
    np.testing.assert_allclose(samples[0].p, start)
    p = np.array([s.p for s in samples])
    v = np.array([s.v for s in samples])
    np.testing.assert_allclose(np.diff(p, axis=0) / 0.01, 0.5 * (v[1:] + v[:-1]), atol=0.05)
    c, _, _ = vl.planned_centroid(samples[-1].tau, 1.0)
    np.testing.assert_allclose(samples[-1].p, c, atol=1e-9)


def test_affine_targets_follow_eq_22() -> None:
    sc = load_scenario(SCENARIOS / "phase3.yaml")
    man = Maneuver(sc.keyframes)
    s = man.evaluate(17.3)
    p, v, a = affine_targets(sc.nominal, s)
    for i in range(7):
        np.testing.assert_allclose(p[i], s.A @ sc.nominal[i] + s.b)
        np.testing.assert_allclose(v[i], s.dA @ sc.nominal[i] + s.db)
        np.testing.assert_allclose(a[i], s.ddA @ sc.nominal[i] + s.ddb)
