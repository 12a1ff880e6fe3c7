"""The compiled backend (formation_core.kernels) against the numpy reference.

Every shipped scenario flies with both methods on both backends and must give the same record
bit for bit (``assert_array_equal``: the kernels do numpy's arithmetic in numpy's order, sum
over the neighbours in index order as numpy lists its pairs, and send the matrix products to
the same BLAS; docs/algorithm.md, section 8), and so must generated swarms beyond the
brute-force neighbour search (N = 65, the grid search; N = 300, CSR stress rows; N = 1000).
Polygons with edges off the axes are the one exception, within the documented POLYGON_*_ATOL.
3-D states (d = 3: scenarios/phase3_3d.yaml among the shipped scenarios, and single steps lifted
to 3-D below) are bit-identical too.
Single steps with random states, agents near and inside obstacles, saturated commands and speeds
at and beyond the limits are compared field by field; what the kernels refuse must give exactly
what the numpy code gives, errors included, and what they cannot fly is refused by name.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from formation_core.errors import FormationError
from formation_core.metrics import compute_metrics
from formation_core.obstacles import Circle, Polygon, Rectangle
from formation_core.scenario import load_scenario
from formation_core.simulator import make_plan, simulate

from formation_core import control, generators, kernels

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")

SCENARIOS = sorted((Path(__file__).resolve().parents[3] / "scenarios").glob("*.yaml"))
RECORD_FIELDS = ("p", "v", "u", "p_star", "v_star", "vl_p", "vl_v", "speed_scale", "crashed")
FIELDS = ("p", "v", "a_eff", "u", "apf_force", "ff")
#: Polygons are the one exception to bit identity: numpy's ``rel @ seg`` and ``seg @ seg`` in
#: ``obstacles._segments_distance`` go to OpenBLAS, whose gemv rounds with a fused multiply-add
#: in an order that depends on the number of rows of the call (one row: fma(x1, y1, x0 y0); more:
#: fma(x0, y0, x1 y1), on this CPU's kernel), which a per-point kernel cannot know; the kernels
#: compute x0 y0 + x1 y1. The projection onto an edge differs by an ulp (observed: 3.6e-15 in a
#: velocity of 18 m/s after one step). Bound per step, any field [m, m/s, m/s^2]:
POLYGON_STEP_ATOL = 1e-10
#: ... plus this share of the value: an ulp of the barrier's force on an agent inside a polygon
#: (floored at D_FLOOR, about 1e6 m/s^2 before the saturation) is 2.3e-10 (seen in a 3-D step).
POLYGON_STEP_RTOL = 1e-15
#: ... and per flight [m, m/s, m/s^2] (test_a_polygon_scenario_flies_compiled_and_the_same).
POLYGON_FLIGHT_ATOL = 1e-9


@pytest.fixture(scope="module")
def phase3():
    return load_scenario(next(p for p in SCENARIOS if p.stem == "phase3"))


def _assert_same_step(fast, slow, name: str, case: str) -> None:
    if case == "polygons":
        a, b = getattr(fast, name), getattr(slow, name)
        np.testing.assert_allclose(a, b, rtol=POLYGON_STEP_RTOL, atol=POLYGON_STEP_ATOL, err_msg=name)
    else:
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)


def _assert_same_record(fast, ref) -> None:
    for name in RECORD_FIELDS:
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)


@pytest.mark.parametrize("method", ["proposed", "affine"])
@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_shipped_scenarios_fly_the_same_on_both_backends(path: Path, method: str) -> None:
    scenario = load_scenario(path)
    ref = simulate(scenario, method, backend="numpy")
    numpy_only = None
    if scenario.sensors is not None:  # the kernels do not model sensors
        numpy_only = "sensors"
    elif scenario.u_along is not None:  # nor the along-track envelope (D19)
        numpy_only = "along-track envelope"
    elif method == "proposed" and (scenario.gains.follower_recall > 0 or scenario.gains.recall_limit > 0):
        numpy_only = "recall"  # nor the followers' recall (D22)
        assert not kernels.supported(make_plan(scenario, method).law, 7, 7, 2, scenario.obstacles)
    if numpy_only is not None:  # asked for, the compiled backend refuses by name; the default flies numpy
        with pytest.raises(FormationError, match="backend: 'compiled' cannot fly"):
            simulate(scenario, method, backend="compiled")
        fast = simulate(scenario, method)
        assert fast.meta["backend"] == f"numpy ({numpy_only})"
    else:
        fast = simulate(scenario, method, backend="compiled")
        assert fast.meta["backend"] == "compiled" and ref.meta["backend"] in ("numpy", "numpy (sensors)")
    _assert_same_record(fast, ref)
    m_fast, m_ref = compute_metrics(fast), compute_metrics(ref)
    assert m_fast["collisions"] == m_ref["collisions"]
    assert m_fast["track_accuracy_pct"] == m_ref["track_accuracy_pct"]


@pytest.mark.parametrize(("n", "steps"), [(65, 30), (300, 8), (1000, 3)])
def test_generated_swarms_beyond_the_brute_force_fly_compiled_and_the_same(n: int, steps: int) -> None:
    """65 agents: the grid neighbour search (N^2 > BRUTE_FORCE_PAIRS); 300: CSR stress rows; 1000: both."""
    scenario, stress = generators.load_generated(generators.large_scenario(n, jitter=1.0, seed=1))
    scenario = dataclasses.replace(scenario, steps=steps, duration=steps * scenario.dt)
    assert n * n > kernels.BRUTE_FORCE_PAIRS
    law = make_plan(scenario, "proposed", stress).law
    assert isinstance(law.offdiag, np.ndarray) == (n <= 256)  # dense rows up to 256 agents, CSR above
    for method in ("proposed", "affine") if n < 1000 else ("proposed",):
        fast = simulate(scenario, method, stress=stress, backend="compiled")
        ref = simulate(scenario, method, stress=stress, backend="numpy")
        assert fast.meta["backend"] == "compiled"
        _assert_same_record(fast, ref)
        assert np.any(fast.u != 0.0)


def test_law_parameters_are_the_laws_fields_by_name(phase3) -> None:
    law = make_plan(phase3, "proposed").law
    fp = kernels.LawParameters.from_law(law)
    for name in fp._fields:
        owner = law if name in ("u_max", "v_min", "v_max", "agent_radius") else law.gains
        expected = 1.0 if name == "proposed" else getattr(owner, name)
        assert getattr(fp, name) == expected, name
    assert kernels.LawParameters.from_law(make_plan(phase3, "affine").law).proposed == 0.0


def test_progress_is_reported_once_per_step_and_changes_nothing(phase3) -> None:
    calls: list[int] = []
    with_progress = simulate(phase3, "affine", progress=calls.append, backend="compiled")
    assert sum(calls) == phase3.steps and set(calls) == {1}
    np.testing.assert_array_equal(with_progress.p, simulate(phase3, "affine", backend="compiled").p)


def test_unknown_backend_is_rejected(phase3) -> None:
    with pytest.raises(ValueError, match="backend"):
        simulate(phase3, backend="cuda")


def _turned(rect: Rectangle, degrees: float) -> Polygon:
    """``rect`` as a polygon turned by ``degrees`` about its centre (edges off the axes)."""
    corners = rect.corners
    centre = corners.mean(axis=0)
    t = np.radians(degrees)
    rot = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    return Polygon([tuple(c) for c in (corners - centre) @ rot.T + centre], id=f"turned-{rect.id}")


def test_a_polygon_scenario_flies_compiled_and_the_same(phase3) -> None:
    """phase3 with its three walls turned by 20 degrees into polygons flies compiled, both methods,
    within POLYGON_FLIGHT_ATOL of numpy (observed 5.7e-14 m after 400 steps, the rounding of
    POLYGON_STEP_ATOL grown by the flight) with the same crashes; the agents pass within 2.6 m."""
    scenario = dataclasses.replace(phase3, obstacles=[_turned(o, 20.0) for o in phase3.obstacles])
    for method in ("proposed", "affine"):
        fast = simulate(scenario, method, backend="compiled")
        ref = simulate(scenario, method, backend="numpy")
        assert fast.meta["backend"] == "compiled"
        for name in ("p", "v", "u", "p_star", "v_star", "vl_p", "vl_v", "speed_scale"):
            a, b = getattr(fast, name), getattr(ref, name)
            np.testing.assert_allclose(a, b, rtol=0, atol=POLYGON_FLIGHT_ATOL, err_msg=name)
        np.testing.assert_array_equal(fast.crashed, ref.crashed)
        clearance = min(float(np.min(o.signed_distance(ref.p.reshape(-1, 2)))) for o in scenario.obstacles)
        assert clearance < 3.0  # the polygons are in play


def test_what_the_kernels_cannot_fly_is_refused_by_name(phase3) -> None:
    """Asked for, the compiled backend raises naming what it cannot do; the default flies numpy and says why."""
    law = dataclasses.replace(make_plan(phase3, "proposed").law, u_along=(1.0, 1.0))
    assert kernels.unsupported(law, 2, ()) == "limits.u_along: the along-track envelope (D19) is numpy-only"
    scenario = dataclasses.replace(phase3, u_along=(2.0, 2.0), duration=1.0, steps=10)
    with pytest.raises(FormationError, match=r"limits\.u_along"):
        simulate(scenario, "proposed", backend="compiled")
    assert simulate(scenario, "proposed").meta["backend"] == "numpy (along-track envelope)"


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_a_diverging_flight_raises_the_numpy_error(phase3) -> None:
    """An overflowing command is refused by the kernel and raised by the checked numpy step."""
    gains = dataclasses.replace(phase3.gains, kp_leader=1e308, kv_leader=1e308)
    scenario = dataclasses.replace(phase3, gains=gains, duration=1.0, steps=10)
    with pytest.raises(FormationError) as ref:
        simulate(scenario, "affine", backend="numpy")
    with pytest.raises(FormationError) as fast:
        simulate(scenario, "affine", backend="compiled")
    assert str(fast.value) == str(ref.value)


# --------------------------------------------------------------------------- single steps

OBSTACLES = (
    Rectangle(-10.0, -5.0, 30.0, 6.0, id="r1"),
    Rectangle(-10.0, -40.0, 30.0, 6.0, id="r2"),
    Circle((40.0, 20.0), 6.0, id="c1"),
)
#: A triangle and a concave L (clockwise), near the anchors of the "polygons" case.
POLYGONS = (
    Polygon([(-30.0, 10.0), (-10.0, 10.0), (-20.0, 25.0)], id="tri"),
    Polygon([(50.0, -20.0), (50.0, -5.0), (56.0, -5.0), (56.0, -14.0), (66.0, -14.0), (66.0, -20.0)], id="L"),
)


def _random_step(rng: np.random.Generator, n: int, case: str):
    """World, references and previous feed-forward of one step of ``case``."""
    p = rng.uniform(-40.0, 60.0, (n, 2))
    if case == "obstacles":  # around, on and inside the obstacles (within d_react = 8.5 m)
        anchors = np.array([[5.0, -2.0], [-12.0, -37.0], [40.0, 27.0], [21.0, -4.0], [5.0, 1.5]])
        p = anchors[rng.integers(0, len(anchors), n)] + rng.normal(0.0, 3.0, (n, 2))
    if case == "polygons":  # around, on and inside the polygons (the L's notch included)
        anchors = np.array([[-20.0, 15.0], [-10.0, 10.0], [53.0, -10.0], [60.0, -10.0], [58.0, -17.0]])
        p = anchors[rng.integers(0, len(anchors), n)] + rng.normal(0.0, 3.0, (n, 2))
    if case == "crowded":  # inside d_agent and separation distance of each other
        p = rng.normal(0.0, 3.0, (n, 2))
    speed = rng.uniform(10.0, 90.0, n)
    heading = rng.uniform(-np.pi, np.pi, n)
    v = np.column_stack((speed * np.cos(heading), speed * np.sin(heading)))
    if case == "limits":  # exactly at, just inside and beyond the speed limits, and stalled
        v[0] *= 15.0 / np.hypot(*v[0])
        v[1] *= 80.0 / np.hypot(*v[1])
        v[2] = 0.0
        v[3] *= 200.0 / np.hypot(*v[3])
        v[4] *= 1e-10 / np.hypot(*v[4])
    a = rng.normal(0.0, 8.0, (n, 2))
    alive = rng.random(n) > 0.15
    alive[:2] = True
    offset = 300.0 if case == "saturated" else 5.0  # far from the targets: |u| at u_max
    world = control.WorldSample(p=p, v=v, a=a, alive=alive)
    ref = control.Reference(
        p_star=p + rng.normal(0.0, offset, (n, 2)),
        v_star=v + rng.normal(0.0, 5.0, (n, 2)),
        a_star=rng.normal(0.0, 3.0, (n, 2)),
        vl_p=p.mean(axis=0) + rng.normal(0.0, 80.0, 2),
        vl_v=rng.normal(40.0, 5.0, 2),
        vl_a=rng.normal(0.0, 1.0, 2),
        obstacles=(POLYGONS + OBSTACLES if case == "polygons" else OBSTACLES)
        if case in ("obstacles", "saturated", "polygons")
        else OBSTACLES[:1],
    )
    return world, ref, rng.normal(0.0, 2.0, (n, 2)), np.flatnonzero(alive)


@pytest.mark.parametrize("case", ["free", "obstacles", "polygons", "crowded", "saturated", "limits"])
@pytest.mark.parametrize("method", ["proposed", "affine"])
def test_one_step_matches_numpy_step_agents(phase3, method: str, case: str) -> None:
    law = make_plan(phase3, method).law
    rng = np.random.default_rng(8 + len(case))
    saturated = 0
    for _ in range(40):
        world, ref, ff_prev, idx = _random_step(rng, 7, case)
        fast = kernels.step_agents(law, idx, world, ref, 0.1, ff_prev[idx])
        slow = control.step_agents(law, idx, world, ref, 0.1, ff_prev[idx])
        for name in FIELDS:
            _assert_same_step(fast, slow, name, case)
        saturated += int(np.sum(np.hypot(*slow.u.T) >= law.u_max * (1 - 1e-12)))
    if case == "saturated":
        assert saturated > 100  # the case does exercise the limit of eq. 18


@pytest.mark.parametrize("case", ["obstacles", "polygons", "saturated", "limits"])
def test_one_step_with_braking_and_detour_matches_numpy(phase3, case: str) -> None:
    """The stopping-distance constraint and the boundary following (phase2's gains) agree too."""
    base = make_plan(phase3, "proposed").law
    law = dataclasses.replace(base, gains=dataclasses.replace(base.gains, obstacle_brake=0.5, detour=1.0))
    rng = np.random.default_rng(21 + len(case))
    changed = 0
    for _ in range(40):
        world, ref, ff_prev, idx = _random_step(rng, 7, case)
        fast = kernels.step_agents(law, idx, world, ref, 0.1, ff_prev[idx])
        slow = control.step_agents(law, idx, world, ref, 0.1, ff_prev[idx])
        for name in FIELDS:
            _assert_same_step(fast, slow, name, case)
        without = control.step_agents(base, idx, world, ref, 0.1, ff_prev[idx])
        changed += int(np.sum(np.any(without.u != slow.u, axis=1)))
    assert changed > 20  # the two terms do act in these states


@pytest.mark.parametrize("case", ["free", "crowded", "obstacles"])
@pytest.mark.parametrize("n", [90, 300])
def test_one_step_of_a_large_swarm_matches_numpy_step_agents(n: int, case: str) -> None:
    """Beyond the brute force: the kernels' grid search against numpy's KD-trees (90 agents, dense
    stress rows; 300 agents, CSR rows), both summing over the neighbours in index order. dt = 0.1:
    one search per step (kernels._candidates, its margin at most about 18 m, below the 60 m radius); dt = 1:
    the margin exceeds the radius and every RK4 stage searches the grid itself."""
    scenario, stress = generators.load_generated(generators.large_scenario(n, seed=2))
    law = make_plan(scenario, "proposed", stress).law
    rng = np.random.default_rng(n + len(case))
    for dt in (0.1, 0.1, 1.0):
        world, ref, ff_prev, idx = _random_step(rng, n, case)
        assert idx.size * n > kernels.BRUTE_FORCE_PAIRS
        fast = kernels.step_agents(law, idx, world, ref, dt, ff_prev[idx])
        slow = control.step_agents(law, idx, world, ref, dt, ff_prev[idx])
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)


def test_one_step_of_a_subset_without_feed_forward_history(phase3) -> None:
    law = make_plan(phase3, "proposed").law
    world, ref, _, _ = _random_step(np.random.default_rng(3), 7, "obstacles")
    idx = np.array([1, 4, 5])
    fast = kernels.step_agents(law, idx, world, ref, 0.1)
    slow = control.step_agents(law, idx, world, ref, 0.1)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("where", ["p", "v", "p_star", "dt"])
def test_non_finite_inputs_raise_as_numpy(phase3, where: str) -> None:
    law = make_plan(phase3, "proposed").law
    world, ref, ff_prev, idx = _random_step(np.random.default_rng(5), 7, "free")
    dt = 0.1
    if where in ("p", "v"):
        bad = getattr(world, where).copy()
        bad[idx[0], 1] = np.nan
        world = dataclasses.replace(world, **{where: bad})
    elif where == "p_star":
        bad = ref.p_star.copy()
        bad[:, 0] = np.inf
        ref = dataclasses.replace(ref, p_star=bad)
    else:
        dt = np.inf
    with pytest.raises(FormationError) as slow:
        control.step_agents(law, idx, world, ref, dt, ff_prev[idx])
    with pytest.raises(FormationError) as fast:
        kernels.step_agents(law, idx, world, ref, dt, ff_prev[idx])
    assert str(fast.value) == str(slow.value)


def test_invalid_limits_and_unsupported_cases_go_to_numpy(phase3) -> None:
    law = make_plan(phase3, "proposed").law
    world, ref, ff_prev, idx = _random_step(np.random.default_rng(6), 7, "free")
    bad = dataclasses.replace(law, u_max=-1.0)
    assert not kernels.supported(bad, 7, 7, 2, ())
    with pytest.raises(FormationError) as slow:
        control.step_agents(bad, idx, world, ref, 0.1)
    with pytest.raises(FormationError) as fast:
        kernels.step_agents(bad, idx, world, ref, 0.1)
    assert str(fast.value) == str(slow.value)
    assert kernels.unsupported(law, 4, ()) == "dim: the kernels fly 2-D and 3-D states only, got d = 4"
    assert kernels.unsupported(law, 3, ()) is None
    assert kernels.supported(law, 70, 70, 2, ())  # any N: the grid neighbour search
    square = Polygon([(0.0, 0.0), (5.0, 0.0), (5.0, 5.0), (0.0, 5.0)])
    assert kernels.supported(law, 7, 7, 2, (square,))
    ref = dataclasses.replace(ref, obstacles=(square,))
    fast = kernels.step_agents(law, idx, world, ref, 0.1, ff_prev[idx])
    slow = control.step_agents(law, idx, world, ref, 0.1, ff_prev[idx])
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)


# --------------------------------------------------------------------------- 3-D states


@pytest.fixture(scope="module")
def phase3_3d():
    return load_scenario(next(p for p in SCENARIOS if p.stem == "phase3_3d"))


def test_einsum_order() -> None:
    """kernels._dot is numpy's einsum("ij,ij->i") bit for bit on rows of 2 and 3, at any row count
    and stride (numpy 2.x: (a0 b0 + a2 b2) + a1 b1 for three; the plain sum order differs on
    about a third of random rows, so the test can tell the orders apart)."""
    rng = np.random.default_rng(4)
    differs = 0
    for m in (1, 2, 3, 5, 8, 17, 200):
        a = rng.normal(size=(m, 5)) * rng.uniform(0.1, 100.0, (m, 5))
        b = rng.normal(size=(m, 3)) * rng.uniform(0.1, 100.0, (m, 3))
        for d in (2, 3):
            ref = np.einsum("ij,ij->i", a[:, :d], b[:, :d])  # a strided view, b contiguous
            a2 = a[:, 2] if d == 3 else np.zeros(m)
            b2 = b[:, 2] if d == 3 else np.zeros(m)
            got = [kernels._dot(a[r, 0], a[r, 1], a2[r], b[r, 0], b[r, 1], b2[r], d == 3) for r in range(m)]
            np.testing.assert_array_equal(np.array(got), ref)
        plain = (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]) + a[:, 2] * b[:, 2]
        differs += int(np.sum(plain != np.einsum("ij,ij->i", a[:, :3], b)))
    assert differs > 0


def _lift(rng: np.random.Generator, world, ref, ff_prev, case: str):
    """A 2-D step of :func:`_random_step` lifted to 3-D: altitudes about 100 m (within a few metres
    of each other, so that the pairs stay close), climb rates, and the speed limits' rows of the
    "limits" case rescaled to their 3-D speeds."""
    n = world.p.shape[0]

    def col(xy, z):
        return np.column_stack((xy, z))

    p = col(world.p, 100.0 + rng.normal(0.0, 2.0 if case == "crowded" else 4.0, n))
    v = col(world.v, rng.normal(0.0, 6.0, n))
    if case == "limits":
        for row, speed in ((0, 15.0), (1, 80.0), (3, 200.0), (4, 1e-10)):
            v[row] *= speed / np.linalg.norm(v[row])
        v[2] = 0.0
    world = control.WorldSample(p=p, v=v, a=col(world.a, rng.normal(0.0, 4.0, n)), alive=world.alive)
    ref = control.Reference(
        p_star=col(ref.p_star, p[:, 2] + rng.normal(0.0, 5.0, n)),
        v_star=col(ref.v_star, rng.normal(0.0, 3.0, n)),
        a_star=col(ref.a_star, rng.normal(0.0, 1.0, n)),
        vl_p=np.append(ref.vl_p, 100.0 + rng.normal(0.0, 20.0)),
        vl_v=np.append(ref.vl_v, rng.normal(0.0, 3.0)),
        vl_a=np.append(ref.vl_a, rng.normal(0.0, 1.0)),
        obstacles=ref.obstacles,
    )
    return world, ref, col(ff_prev, rng.normal(0.0, 2.0, n))


@pytest.mark.parametrize("case", ["free", "obstacles", "polygons", "crowded", "saturated", "limits"])
@pytest.mark.parametrize("method", ["proposed", "affine"])
def test_one_3d_step_matches_numpy_step_agents(phase3_3d, method: str, case: str) -> None:
    """d = 3: the pair terms, the virtual leader, the saturation and the speed limits in space, the
    obstacle terms (vertical prisms) horizontal, as numpy; braking and detour on for the proposed law."""
    law = make_plan(phase3_3d, method).law
    if method == "proposed":
        law = dataclasses.replace(law, gains=dataclasses.replace(law.gains, obstacle_brake=0.5, detour=1.0))
    rng = np.random.default_rng(30 + len(case))
    climbing = 0
    for _ in range(30):
        world, ref, ff_prev, idx = _random_step(rng, 8, case)
        world, ref, ff_prev = _lift(rng, world, ref, ff_prev, case)
        fast = kernels.step_agents(law, idx, world, ref, 0.1, ff_prev[idx])
        slow = control.step_agents(law, idx, world, ref, 0.1, ff_prev[idx])
        for name in FIELDS:
            _assert_same_step(fast, slow, name, case)
        climbing += int(np.sum(np.abs(slow.u[:, 2]) > 1.0))
    assert climbing > 20  # the third axis is commanded, not idle


@pytest.mark.parametrize("n", [90, 300])
def test_one_3d_step_of_a_large_swarm_matches_numpy_step_agents(n: int) -> None:
    """d = 3 beyond the brute force: the kernels' horizontal grid with the 3-D distance against
    numpy's 3-D KD-trees (the generated law's stress rows act on each axis alike: dense for 90
    agents, CSR for 300)."""
    scenario, stress = generators.load_generated(generators.large_scenario(n, seed=2))
    law = make_plan(scenario, "proposed", stress).law
    rng = np.random.default_rng(n + 3)
    for dt in (0.1, 1.0):
        world, ref, ff_prev, idx = _random_step(rng, n, "crowded")
        world, ref, ff_prev = _lift(rng, world, ref, ff_prev, "crowded")
        fast = kernels.step_agents(law, idx, world, ref, dt, ff_prev[idx])
        slow = control.step_agents(law, idx, world, ref, dt, ff_prev[idx])
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
