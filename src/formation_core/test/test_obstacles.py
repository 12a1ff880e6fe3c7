"""Obstacle geometry against independent brute-force oracles.

The oracle samples each boundary densely (spacing H) and takes the nearest
sample; inside/outside comes from a winding-number sum written here in plain
Python (a different algorithm from the crossing-number test of the module).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from formation_core.errors import FormationError, ScenarioError
from formation_core.obstacles import Circle, ObstacleField, Polygon, Rectangle, obstacle_from_spec

H = 0.005  # boundary sampling step of the oracle [m]


# --------------------------------------------------------------------------- oracle


def sample_boundary(vertices: list[tuple[float, float]], step: float = H) -> np.ndarray:
    pts = []
    n = len(vertices)
    for k in range(n):
        (x1, y1), (x2, y2) = vertices[k], vertices[(k + 1) % n]
        count = max(2, math.ceil(math.hypot(x2 - x1, y2 - y1) / step) + 1)
        s = np.linspace(0.0, 1.0, count)
        pts.append(np.column_stack((x1 + s * (x2 - x1), y1 + s * (y2 - y1))))
    return np.vstack(pts)


def winding_inside(point: tuple[float, float], vertices: list[tuple[float, float]]) -> bool:
    """Sum of signed angles subtended by the edges: +-2pi inside, 0 outside."""
    px, py = point
    total = 0.0
    n = len(vertices)
    for k in range(n):
        ax, ay = vertices[k][0] - px, vertices[k][1] - py
        bx, by = vertices[(k + 1) % n][0] - px, vertices[(k + 1) % n][1] - py
        total += math.atan2(ax * by - ay * bx, ax * bx + ay * by)
    return abs(total) > math.pi


def oracle_signed_distance(points: np.ndarray, vertices: list[tuple[float, float]]) -> np.ndarray:
    samples = sample_boundary(vertices)
    out = np.empty(len(points))
    for m, p in enumerate(points):
        dist = float(np.min(np.hypot(samples[:, 0] - p[0], samples[:, 1] - p[1])))
        out[m] = -dist if winding_inside((p[0], p[1]), vertices) else dist
    return out


def oracle_boundary_distance(points: np.ndarray, samples: np.ndarray) -> np.ndarray:
    return np.array([np.min(np.hypot(samples[:, 0] - p[0], samples[:, 1] - p[1])) for p in points])


def star_polygon(seed: int, n: int, clockwise: bool) -> list[tuple[float, float]]:
    """Random star-shaped (hence simple, generally non-convex) polygon around (3, -2)."""
    rng = np.random.default_rng(seed)
    ang = np.sort(rng.uniform(0.0, 2.0 * np.pi, n))
    ang += np.linspace(0.0, 0.3, n)  # keep angles distinct
    rad = rng.uniform(1.0, 5.0, n)
    verts = [(3.0 + r * math.cos(a), -2.0 + r * math.sin(a)) for a, r in zip(ang, rad, strict=True)]
    return verts[::-1] if clockwise else verts


L_SHAPE = [(0.0, 0.0), (4.0, 0.0), (4.0, 1.0), (1.0, 1.0), (1.0, 3.0), (0.0, 3.0)]


# --------------------------------------------------------------------------- distances


@pytest.mark.parametrize("clockwise", [False, True])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_polygon_signed_distance_matches_oracle(seed: int, clockwise: bool) -> None:
    verts = star_polygon(seed, n=9, clockwise=clockwise)
    poly = Polygon(verts)
    pts = np.random.default_rng(100 + seed).uniform([-4.0, -9.0], [10.0, 5.0], size=(150, 2))
    expected = oracle_signed_distance(pts, verts)
    got = poly.signed_distance(pts)
    assert got.shape == (150,)
    np.testing.assert_allclose(got, expected, atol=H)
    assert np.any(got < 0) and np.any(got > 0)  # both sides exercised


@pytest.mark.parametrize("shape", ["L", "star", "circle", "rect"])
def test_closest_points_lie_on_boundary_at_the_signed_distance(shape: str) -> None:
    if shape == "L":
        obstacle = Polygon(L_SHAPE)
        samples = sample_boundary(L_SHAPE)
    elif shape == "star":
        verts = star_polygon(7, n=11, clockwise=True)
        obstacle = Polygon(verts)
        samples = sample_boundary(verts)
    elif shape == "circle":
        obstacle = Circle((1.0, 2.0), 1.5)
        ang = np.linspace(0.0, 2.0 * np.pi, 4000)
        samples = np.column_stack((1.0 + 1.5 * np.cos(ang), 2.0 + 1.5 * np.sin(ang)))
    else:
        obstacle = Rectangle(-1.0, -0.5, 3.0, 2.0)
        samples = sample_boundary([(-1.0, -0.5), (2.0, -0.5), (2.0, 1.5), (-1.0, 1.5)])
    pts = np.random.default_rng(3).uniform(-4.0, 6.0, size=(120, 2))
    closest = obstacle.closest_points(pts)
    assert closest.shape == (120, 2)
    # the closest point is on the boundary ...
    assert np.max(oracle_boundary_distance(closest, samples)) < H
    # ... at the distance reported, which is the brute-force distance
    reported = np.abs(obstacle.signed_distance(pts))
    np.testing.assert_allclose(np.hypot(*(pts - closest).T), reported, atol=1e-9)
    np.testing.assert_allclose(reported, oracle_boundary_distance(pts, samples), atol=H)


def test_circle_hand_computed() -> None:
    c = Circle((0.0, 0.0), 2.0)
    np.testing.assert_allclose(c.signed_distance([[3.0, 4.0], [0.0, 0.0], [0.0, 1.0]]), [3.0, -2.0, -1.0])
    np.testing.assert_allclose(c.closest_points([[3.0, 4.0]]), [[1.2, 1.6]])
    assert np.hypot(*c.closest_points([[0.0, 0.0]])[0]) == pytest.approx(2.0)  # centre: any boundary point


def test_paper_rectangle_hand_computed() -> None:
    # Phase II obstacle [-10, -5, 60, 6]: x in [-10, 50], y in [-5, 1]
    r = Rectangle(-10.0, -5.0, 60.0, 6.0)
    pts = [[0.0, 0.0], [-20.0, 0.0], [60.0, 11.0], [0.0, -3.0], [20.0, -5.0], [49.0, -4.5]]
    np.testing.assert_allclose(r.signed_distance(pts), [-1.0, 10.0, math.hypot(10.0, 10.0), -2.0, 0.0, -0.5])
    np.testing.assert_allclose(r.closest_points(pts), [[0, 1], [-10, 0], [50, 1], [0, -5], [20, -5], [49, -5]])


def test_inside_is_negative_for_non_convex_polygon() -> None:
    poly = Polygon(L_SHAPE)
    # inside the L, inside the notch (outside), and the notch corner region
    np.testing.assert_allclose(poly.signed_distance([[0.5, 2.0], [2.0, 2.0], [3.0, 0.5]]), [-0.5, 1.0, -0.5])


def test_rectangle_equals_equivalent_polygon() -> None:
    r = Rectangle(-10.0, -30.0, 30.0, 50.0, id="box")
    polys = [r.to_polygon(), Polygon([(-10, -30), (-10, 20), (20, 20), (20, -30)])]  # CCW and CW
    pts = np.random.default_rng(5).uniform(-40.0, 50.0, size=(500, 2))
    pts = np.vstack([pts, [[-10.0, -30.0], [5.0, 20.0], [6.0, -4.0]]])  # corner, on an edge, near the centre
    for poly in polys:
        np.testing.assert_allclose(r.signed_distance(pts), poly.signed_distance(pts), atol=1e-12)
        np.testing.assert_allclose(r.closest_points(pts), poly.closest_points(pts), atol=1e-12)


def test_third_coordinate_is_ignored_and_single_point_gives_scalar() -> None:
    c = Circle((0.0, 0.0), 1.0)
    np.testing.assert_allclose(c.signed_distance([[3.0, 4.0, 100.0]]), [4.0])
    assert np.ndim(c.signed_distance([3.0, 4.0, -7.0])) == 0
    assert c.closest_points([3.0, 4.0]).shape == (2,)


def test_bad_query_points_raise_clear_errors() -> None:
    c = Circle((0.0, 0.0), 1.0)
    with pytest.raises(FormationError, match="points"):
        c.signed_distance([[1.0], [2.0]])
    with pytest.raises(FormationError, match="row 1"):
        c.signed_distance([[1.0, 2.0], [np.nan, 0.0]])
    with pytest.raises(FormationError, match="points"):
        c.signed_distance("abc")


def test_as_polygon_for_drawing() -> None:
    ring = Circle((1.0, 1.0), 2.0).as_polygon(32)
    assert ring.shape == (32, 2)
    np.testing.assert_allclose(np.hypot(ring[:, 0] - 1.0, ring[:, 1] - 1.0), 2.0)
    np.testing.assert_allclose(Rectangle(0, 0, 2, 1).as_polygon(), [[0, 0], [2, 0], [2, 1], [0, 1]])
    np.testing.assert_allclose(Polygon(L_SHAPE).as_polygon(), L_SHAPE)


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "vertices, message",
    [
        ([(0, 0), (1, 0)], "at least 3"),
        ([(0, 0), (1, 1), (2, 2)], "zero area"),
        ([(0, 0), (1, 1), (1, 0), (0, 1)], "self-intersecting"),  # bow-tie
        ([(0, 0), (4, 0), (4, 4), (2, 0), (0, 4)], "self-intersecting"),  # vertex touches an edge
        ([(0, 0), (2, 0), (1, 0), (1, 1)], "self-intersecting"),  # folds back on itself
        ([(0, 0), (1, 0), (1, 0), (0, 1)], "zero-length"),
    ],
)
def test_polygon_rejects_degenerate_shapes(vertices: list, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        Polygon(vertices)


def test_polygon_closing_vertex_is_dropped() -> None:
    poly = Polygon([*L_SHAPE, L_SHAPE[0]])
    assert len(poly.vertices) == len(L_SHAPE)
    assert poly.area == pytest.approx(6.0)
    assert Polygon(L_SHAPE[::-1]).area == pytest.approx(-6.0)


@pytest.mark.parametrize(
    "spec, field, fragment",
    [
        ({"rect": [0, 0, -3, 1]}, "obstacles[2].rect", "width must be > 0, got -3"),
        ({"rect": [0, 0, 1]}, "obstacles[2].rect", "[x, y, width, height]"),
        ({"rect": [0, "a", 1, 1]}, "obstacles[2].rect", "y must be a number"),
        ({"rect": [0, 0, float("nan"), 1]}, "obstacles[2].rect", "finite"),
        ({"circle": {"center": [0, 0], "radius": 0}}, "obstacles[2].circle.radius", "> 0"),
        ({"circle": {"center": [0, 0]}}, "obstacles[2].circle.radius", "required"),
        ({"circle": {"centre": [0, 0], "radius": 1}}, "obstacles[2].circle.centre", "did you mean 'center'"),
        ({"circle": {"center": [0, 0, 1], "radius": 1}}, "obstacles[2].circle.center", "2 coordinates"),
        ({"polygon": [[0, 0], [1, 0], [1]]}, "obstacles[2].polygon[2]", "[x, y]"),
        ({"polygon": [[0, 0], [1, 1], [1, 0], [0, 1]]}, "obstacles[2].polygon", "self-intersecting"),
        ({"rect": [0, 0, 1, 1], "apear_at": 3}, "obstacles[2].apear_at", "did you mean 'appear_at'"),
        ({"rect": [0, 0, 1, 1], "circle": {"center": [0, 0], "radius": 1}}, "obstacles[2]", "exactly one"),
        ({"id": "x"}, "obstacles[2]", "exactly one"),
        ({"rect": [0, 0, 1, 1], "appear_at": 5, "vanish_at": 5}, "obstacles[2].vanish_at", "appear_at"),
        ({"rect": [0, 0, 1, 1], "appear_at": "soon"}, "obstacles[2].appear_at", "number"),
        ({"rect": [0, 0, 1, 1], "id": ""}, "obstacles[2].id", "non-empty"),
        ([0, 0, 1, 1], "obstacles[2]", "mapping"),
    ],
)
def test_spec_errors_name_the_field(spec: object, field: str, fragment: str) -> None:
    with pytest.raises(ScenarioError) as info:
        obstacle_from_spec(spec, "obstacles[2]")
    assert info.value.field == field
    assert fragment in str(info.value)


def test_spec_forms_and_round_trip() -> None:
    specs = [
        {"rect": [-10, -5, 60, 6], "id": "wall"},
        {"circle": {"center": [5, 5], "radius": 20}, "id": "c", "appear_at": 13.0, "vanish_at": 19.0},
        {"polygon": L_SHAPE, "vanish_at": 4.0},
    ]
    built = [obstacle_from_spec(s, f"obstacles[{k}]", default_id=f"obs{k}") for k, s in enumerate(specs)]
    assert isinstance(built[0], Rectangle) and built[0].width == 60.0
    assert isinstance(built[1], Circle) and built[1].radius == 20.0 and built[1].appear_at == 13.0
    assert isinstance(built[2], Polygon) and built[2].id == "obs2"
    for k, obstacle in enumerate(built):
        assert obstacle_from_spec(obstacle.to_spec(), f"o[{k}]") == obstacle


# --------------------------------------------------------------------------- activity and field


def test_activity_window_is_half_open() -> None:
    o = Circle((0.0, 0.0), 1.0, appear_at=13.0, vanish_at=19.0)
    assert [o.active(t) for t in (12.99, 13.0, 18.99, 19.0, 25.0)] == [False, True, True, False, False]
    assert Circle((0, 0), 1).active(-1e9) and Circle((0, 0), 1).active(1e9)
    assert not Rectangle(0, 0, 1, 1, vanish_at=0.0).active(0.0)


def test_field_clearance_and_nearest_against_brute_force() -> None:
    obstacles = [
        Rectangle(-10.0, -5.0, 30.0, 6.0, id="a"),
        Circle((40.0, 0.0), 5.0, id="b", appear_at=10.0),
        Polygon(L_SHAPE, id="c", vanish_at=10.0),
    ]
    field = ObstacleField(obstacles)
    pts = np.random.default_rng(9).uniform(-20.0, 50.0, size=(300, 3))
    for t in (0.0, 10.0):
        active = [o for o in obstacles if o.active(t)]
        table = np.column_stack([o.signed_distance(pts) for o in active])
        closest, sd, index = field.nearest(pts, t)
        np.testing.assert_allclose(field.clearance(pts, t), table.min(axis=1))
        np.testing.assert_allclose(sd, table.min(axis=1))
        chosen = [active[j] for j in table.argmin(axis=1)]
        assert [field.obstacles[i] for i in index] == chosen
        np.testing.assert_allclose(closest, [o.closest_points(p) for o, p in zip(chosen, pts, strict=True)])
        dist = field.distances(pts, t)
        assert dist.shape == (300, 3)
        assert np.all(np.isinf(dist[:, ~field.active_mask(t)]))
    assert [o.id for o in field.active_at(0.0)] == ["a", "c"]
    assert [o.id for o in field.active_at(10.0)] == ["a", "b"]


def test_empty_field_gives_infinite_clearance() -> None:
    field = ObstacleField([Circle((0, 0), 1, appear_at=5.0)])
    pts = np.zeros((4, 2))
    assert np.all(np.isinf(field.clearance(pts, 0.0)))
    closest, sd, index = field.nearest(pts, 0.0)
    assert np.all(index == -1) and np.all(np.isinf(sd)) and np.all(np.isnan(closest))
    assert np.all(np.isinf(ObstacleField().clearance(pts, 0.0)))


def test_field_rejects_duplicate_ids() -> None:
    with pytest.raises(FormationError, match="duplicate id 'x'"):
        ObstacleField([Circle((0, 0), 1, id="x"), Rectangle(0, 0, 1, 1, id="x")])


def test_unnamed_obstacles_are_labelled_by_position() -> None:
    field = ObstacleField([Circle((0, 0), 1), Circle((5, 0), 1), Rectangle(0, 0, 1, 1, id="r")])
    assert [field.label(k) for k in range(3)] == ["obstacles[0]", "obstacles[1]", "r"]
    assert "id" not in Circle((0, 0), 1).to_spec()
