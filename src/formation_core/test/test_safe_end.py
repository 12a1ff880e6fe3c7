"""formation_core.safe_end: the reference with no virtual leader left, checked against
finite differences, the circle's geometry and the held formation's shape (independent of the
closed forms in the module)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from formation_core.errors import ScenarioError
from formation_core.maneuver import AffineSample
from formation_core.safe_end import LeaderlessReference, SafeEnd
from formation_core.scenario import load_scenario, scenario_to_mapping

NOMINAL = np.array([[0.0, 0.0], [20.0, 10.0], [-15.0, 25.0], [5.0, -30.0]])
R_BAR = NOMINAL.mean(axis=0)


def _reference(kind: str, turn: str = "left", radius: float = 250.0) -> LeaderlessReference:
    """A last affine sample with a rotation under way and the virtual leader at its centroid."""
    theta, dtheta = 0.3, 0.05
    c, s = math.cos(theta), math.sin(theta)
    A = np.array([[c, -s], [s, c]]) * 1.2
    dA = dtheta * np.array([[-s, -c], [c, -s]]) * 1.2
    b, db = np.array([100.0, -40.0]), np.array([30.0, 12.0])
    affine = AffineSample(A=A, b=b, dA=dA, db=db, ddA=np.zeros((2, 2)), ddb=np.array([0.5, -0.2]))
    p, v = A @ R_BAR + b, dA @ R_BAR + db
    a = affine.ddA @ R_BAR + affine.ddb
    return LeaderlessReference(10.0, p, v, a, affine, 10.0, 2.0, SafeEnd(kind, radius, turn))


def _targets(sample: AffineSample) -> np.ndarray:
    return NOMINAL @ sample.A.T + sample.b


@pytest.mark.parametrize("kind,turn", [("straight", "left"), ("loiter", "left"), ("loiter", "right")])
def test_reference_is_continuous_and_its_derivatives_are_its_own(kind: str, turn: str) -> None:
    ref = _reference(kind, turn)
    h = 1e-4
    for t in (10.5, 11.9, 12.0 + 3 * h, 15.0, 40.0):
        p0, v0, a0 = ref.virtual_leader(t)
        pm, vm, _ = ref.virtual_leader(t - h)
        pp, vp, _ = ref.virtual_leader(t + h)
        np.testing.assert_allclose(v0, (pp - pm) / (2 * h), atol=1e-5)
        np.testing.assert_allclose(a0, (vp - vm) / (2 * h), atol=1e-4)
        s0, sm, sp = ref.affine_at(t), ref.affine_at(t - h), ref.affine_at(t + h)
        np.testing.assert_allclose(s0.db, (sp.b - sm.b) / (2 * h), atol=1e-5)
        np.testing.assert_allclose(s0.dA, (sp.A - sm.A) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(s0.ddb, (sp.db - sm.db) / (2 * h), atol=1e-4)
        # the virtual leader stays the centroid of the planned configuration (eq. 12)
        np.testing.assert_allclose(p0, s0.A @ R_BAR + s0.b, atol=1e-9)
    # no jump where the safe end begins
    before, after = ref.virtual_leader(ref.t_end - 1e-9), ref.virtual_leader(ref.t_end + 1e-9)
    for x, y in zip(before, after[:2], strict=False):
        np.testing.assert_allclose(x, y, atol=1e-6)
    np.testing.assert_allclose(_targets(ref.affine_at(ref.t_end - 1e-9)), _targets(ref.affine_at(ref.t_end + 1e-9)))


@pytest.mark.parametrize("kind", ["straight", "loiter"])
def test_the_last_formation_is_held_rigidly(kind: str) -> None:
    ref = _reference(kind)
    shape = _targets(ref.affine_at(ref.t_end))
    gaps = np.linalg.norm(shape[:, None] - shape[None], axis=2)
    for t in (13.0, 20.0, 61.0):
        now = _targets(ref.affine_at(t))
        np.testing.assert_allclose(np.linalg.norm(now[:, None] - now[None], axis=2), gaps, atol=1e-9)
    if kind == "straight":
        _, v_end, _ = ref.virtual_leader(ref.t_end)
        p20, v20, a20 = ref.virtual_leader(20.0)
        np.testing.assert_allclose(p20 - ref.virtual_leader(ref.t_end)[0], v_end * (20.0 - ref.t_end))
        np.testing.assert_allclose(a20, 0.0)
        np.testing.assert_allclose(v20, v_end)


@pytest.mark.parametrize("turn,sense", [("left", 1.0), ("right", -1.0)])
def test_loiter_flies_its_circle_at_the_last_speed(turn: str, sense: float) -> None:
    radius = 250.0
    ref = _reference("loiter", turn, radius)
    p_e, v_e, _ = ref.virtual_leader(ref.t_end)
    speed = float(np.linalg.norm(v_e))
    period = 2 * math.pi * radius / speed
    ts = ref.t_end + np.linspace(0.0, period, 50)
    points = np.array([ref.virtual_leader(t)[0] for t in ts])
    centre = points[:-1].mean(axis=0)  # 49 points evenly spread over one revolution
    np.testing.assert_allclose(np.linalg.norm(points[:-1] - centre, axis=1), radius, rtol=1e-9)
    np.testing.assert_allclose(points[-1], p_e, atol=1e-6)  # back after one period
    for t in ts:
        _, v, _ = ref.virtual_leader(t)
        assert math.isclose(float(np.linalg.norm(v)), speed, rel_tol=1e-9)
    # turning to the named side: the cross product of velocity and acceleration
    _, v, a = ref.virtual_leader(ref.t_end + 1.0)
    assert sense * (v[0] * a[1] - v[1] * a[0]) > 0.0


def test_scenario_safe_end_field_is_validated_and_round_trips() -> None:
    base = scenario_to_mapping(load_scenario("scenarios/contrast.yaml"))
    assert load_scenario(base).safe_end == SafeEnd()
    loiter = {**base, "safe_end": {"kind": "loiter", "radius": 400, "turn": "right"}}
    sc = load_scenario(loiter)
    assert sc.safe_end == SafeEnd("loiter", 400.0, "right")
    assert load_scenario(scenario_to_mapping(sc)).safe_end == sc.safe_end
    bad = {
        "safe_end.kind": {"kind": "circle"},
        "safe_end.radius": {"kind": "loiter", "radius": -5},
        "safe_end.turn": {"kind": "loiter", "turn": "up"},
        "safe_end": {"kind": "straight", "radius": 100},
    }
    for where, spec in bad.items():
        with pytest.raises(ScenarioError) as err:
            load_scenario({**base, "safe_end": spec})
        assert err.value.field.startswith(where), (where, err.value)
    with pytest.raises(ScenarioError) as err:
        load_scenario({**base, "safe_end": {"kind": "loiter", "speed": 3}})
    assert "safe_end" in err.value.field
