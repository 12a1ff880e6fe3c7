"""Obstacles in the horizontal plane: circles, rectangles and simple polygons.

Obstacles are vertical prisms: only the first two coordinates of a query
point matter, so 2-D and 3-D agent positions can be passed unchanged.  Every
shape answers, vectorised over M query points (no Python loop over points):

* ``signed_distance(points) -> (M,)``: distance to the boundary, negative
  inside;
* ``closest_points(points) -> (M, 2)``: the closest boundary point;
* ``active(t)``: whether the obstacle exists at time ``t`` (sudden obstacles
  of the paper's Figure 10 appear at ``appear_at`` and vanish at
  ``vanish_at``).

Rectangles follow the paper's MATLAB convention ``[x, y, width, height]``
with ``(x, y)`` the lower-left corner.  ``obstacle_from_spec`` parses the YAML
forms used in scenario files (see ``docs/scenarios.md``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeAlias

import numpy as np

from formation_core.errors import FormationError, ScenarioError
from formation_core.validation import unknown_key

__all__ = [
    "Circle",
    "Obstacle",
    "ObstacleField",
    "Polygon",
    "Rectangle",
    "obstacle_from_spec",
]


# --------------------------------------------------------------------------- helpers


def _finite_float(value: Any, field_path: str, what: str) -> float:
    """``value`` as a finite float or ScenarioError(field_path, ...) naming ``what``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ScenarioError(field_path, f"{what} must be a number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ScenarioError(field_path, f"{what} must be finite, got {value!r}")
    return out


def _as_query(points: Any) -> tuple[np.ndarray, bool]:
    """Horizontal (M, 2) float view of ``points`` and whether the input was one point.

    Accepts ``(d,)`` or ``(M, d)`` with ``d >= 2``; extra columns (altitude)
    are ignored.  Raises FormationError("points", ...) on anything else.
    """
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise FormationError(f"points: must be numeric, got {type(points).__name__} ({exc})") from None
    single = arr.ndim == 1
    if single:
        arr = arr[np.newaxis, :]
    if arr.ndim != 2 or arr.shape[1] < 2:
        raise FormationError(f"points: must have shape (M, 2) or (M, 3), got {np.shape(points)}")
    xy = arr[:, :2]
    if not np.all(np.isfinite(xy)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(xy), axis=1))[0])
        raise FormationError(f"points: row {bad} is not finite: {arr[bad].tolist()}")
    return xy, single


def _finish(values: np.ndarray, single: bool) -> np.ndarray:
    return values[0] if single else values


def _segments_distance(xy: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unsigned distance from ``xy`` (M, 2) to the closed polyline of edges a[k]->b[k].

    Returns ``(distance (M,), closest point (M, 2))``.  Loops over edges only.
    """
    m = xy.shape[0]
    best = np.full(m, np.inf)
    closest = np.zeros((m, 2))
    for start, end in zip(a, b, strict=True):
        seg = end - start
        length2 = float(seg @ seg)
        rel = xy - start
        s = np.clip(rel @ seg / length2, 0.0, 1.0)
        foot = start + s[:, np.newaxis] * seg
        d2 = np.sum((xy - foot) ** 2, axis=1)
        better = d2 < best
        best = np.where(better, d2, best)
        closest[better] = foot[better]
    return np.sqrt(best), closest


def _inside_even_odd(xy: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Crossing-number point-in-polygon test, vectorised over points (loop over edges)."""
    x = xy[:, 0]
    y = xy[:, 1]
    inside = np.zeros(xy.shape[0], dtype=bool)
    for (x1, y1), (x2, y2) in zip(a, b, strict=True):
        straddles = (y1 > y) != (y2 > y)
        if not np.any(straddles):
            continue
        # x of the edge at height y; only evaluated where the edge straddles y (y1 != y2 there).
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
        inside ^= straddles & (x < x_cross)
    return inside


def _orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Sign of the cross product (q - p) x (r - p), broadcast over leading axes."""
    return np.sign(
        (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
    )


def _on_segment(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """For collinear p, q, r: whether r lies within the bounding box of segment p-q."""
    return (
        (np.minimum(p[..., 0], q[..., 0]) <= r[..., 0])
        & (r[..., 0] <= np.maximum(p[..., 0], q[..., 0]))
        & (np.minimum(p[..., 1], q[..., 1]) <= r[..., 1])
        & (r[..., 1] <= np.maximum(p[..., 1], q[..., 1]))
    )


def _first_self_intersection(v: np.ndarray) -> tuple[int, int] | None:
    """First pair of crossing edges ``(k, l)`` of the closed polygon ``v`` (n, 2), or None.

    Edge k joins v[k] and v[k+1].  Non-adjacent edges must not touch at all;
    adjacent edges may only share their common vertex (no fold-back).
    O(n^2) with numpy broadcasting, cheap for the polygons of a scenario file.
    """
    n = v.shape[0]
    a = v
    b = np.roll(v, -1, axis=0)
    # Adjacent edges k and k+1 fold back onto each other if collinear and pointing back.
    e1 = b - a
    e2 = np.roll(e1, -1, axis=0)
    cross = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    dot = np.sum(e1 * e2, axis=1)
    fold = np.flatnonzero((cross == 0.0) & (dot < 0.0))
    if fold.size:
        k = int(fold[0])
        return k, (k + 1) % n
    if n < 4:
        return None
    k_idx, l_idx = np.triu_indices(n, k=2)
    keep = ~((k_idx == 0) & (l_idx == n - 1))  # edges 0 and n-1 are adjacent
    k_idx, l_idx = k_idx[keep], l_idx[keep]
    p1, q1, p2, q2 = a[k_idx], b[k_idx], a[l_idx], b[l_idx]
    o1 = _orient(p1, q1, p2)
    o2 = _orient(p1, q1, q2)
    o3 = _orient(p2, q2, p1)
    o4 = _orient(p2, q2, q1)
    proper = (o1 != o2) & (o3 != o4)
    touch = (
        ((o1 == 0) & _on_segment(p1, q1, p2))
        | ((o2 == 0) & _on_segment(p1, q1, q2))
        | ((o3 == 0) & _on_segment(p2, q2, p1))
        | ((o4 == 0) & _on_segment(p2, q2, q1))
    )
    hits = np.flatnonzero(proper | touch)
    if hits.size == 0:
        return None
    return int(k_idx[hits[0]]), int(l_idx[hits[0]])


# --------------------------------------------------------------------------- shapes


@dataclass(frozen=True, kw_only=True)
class _TimedObstacle(ABC):
    """Identity and activity window shared by all shapes (keyword-only fields)."""

    id: str = ""
    appear_at: float | None = None
    vanish_at: float | None = None

    def _check_common(self) -> None:
        if not isinstance(self.id, str):
            raise ScenarioError("id", f"must be a string, got {self.id!r}")
        for name in ("appear_at", "vanish_at"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _finite_float(value, name, "time"))
        if self.appear_at is not None and self.vanish_at is not None and self.vanish_at <= self.appear_at:
            raise ScenarioError(
                "vanish_at", f"must be > appear_at = {self.appear_at!r}, got {self.vanish_at!r} (empty activity window)"
            )

    def active(self, t: float) -> bool:
        """True when ``appear_at <= t < vanish_at`` (a None bound is open)."""
        if self.appear_at is not None and t < self.appear_at:
            return False
        return not (self.vanish_at is not None and t >= self.vanish_at)

    def signed_distance(self, points: Any) -> np.ndarray:
        """Signed distance of each point (x, y) to the shape, negative inside [m]: a (2,) point
        gives a scalar, (M, 2) points an (M,) array (see the shape's ``_signed_distance_xy``)."""
        xy, single = _as_query(points)
        return _finish(self._signed_distance_xy(xy), single)

    def closest_points(self, points: Any) -> np.ndarray:
        """The nearest point of the shape's boundary to each point, shaped as ``points``."""
        xy, single = _as_query(points)
        return _finish(self._closest_points_xy(xy), single)

    @abstractmethod
    def _signed_distance_xy(self, xy: np.ndarray) -> np.ndarray:
        """:meth:`signed_distance` of a checked (M, 2) float array (the control law's hot path)."""

    @abstractmethod
    def _closest_points_xy(self, xy: np.ndarray) -> np.ndarray:
        """:meth:`closest_points` of a checked (M, 2) float array."""

    def _timing_spec(self) -> dict[str, Any]:
        spec: dict[str, Any] = {"id": self.id} if self.id else {}
        if self.appear_at is not None:
            spec["appear_at"] = self.appear_at
        if self.vanish_at is not None:
            spec["vanish_at"] = self.vanish_at
        return spec


@dataclass(frozen=True)
class Circle(_TimedObstacle):
    """Disc of ``radius`` [m] around ``center`` (x, y) [m]."""

    center: tuple[float, float]
    radius: float

    def __post_init__(self) -> None:
        self._check_common()
        try:
            c = tuple(self.center)
        except TypeError:
            raise ScenarioError("circle.center", f"must be [x, y], got {self.center!r}") from None
        if len(c) != 2:
            raise ScenarioError("circle.center", f"must have 2 coordinates [x, y], got {len(c)}")
        center = tuple(_finite_float(value, f"circle.center[{k}]", "coordinate") for k, value in enumerate(c))
        object.__setattr__(self, "center", center)
        radius = _finite_float(self.radius, "circle.radius", "radius")
        if radius <= 0.0:
            raise ScenarioError("circle.radius", f"radius must be > 0, got {self.radius!r}")
        object.__setattr__(self, "radius", radius)

    def _signed_distance_xy(self, xy: np.ndarray) -> np.ndarray:
        """``|p - c| - r`` for each point (negative inside) [m]."""
        return np.hypot(xy[:, 0] - self.center[0], xy[:, 1] - self.center[1]) - self.radius

    def _closest_points_xy(self, xy: np.ndarray) -> np.ndarray:
        """Radial projection onto the circle; the centre maps to ``center + (r, 0)``."""
        rel = xy - np.asarray(self.center)
        norm = np.hypot(rel[:, 0], rel[:, 1])
        at_center = norm == 0.0
        rel[at_center] = (1.0, 0.0)
        norm[at_center] = 1.0
        return np.asarray(self.center) + self.radius * rel / norm[:, np.newaxis]

    def as_polygon(self, n: int = 64) -> np.ndarray:
        """(n, 2) counter-clockwise vertices on the circle, for drawing."""
        n = max(int(n), 3)
        ang = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
        return np.column_stack((self.center[0] + self.radius * np.cos(ang), self.center[1] + self.radius * np.sin(ang)))

    def to_spec(self) -> dict[str, Any]:
        """YAML form ``{circle: {center: [x, y], radius: r}, id: ...}``."""
        return {"circle": {"center": list(self.center), "radius": self.radius}, **self._timing_spec()}


@dataclass(frozen=True)
class Rectangle(_TimedObstacle):
    """Axis-aligned box ``[x, y, width, height]`` with ``(x, y)`` the lower-left corner [m]."""

    x: float
    y: float
    width: float
    height: float

    def __post_init__(self) -> None:
        self._check_common()
        for name in ("x", "y", "width", "height"):
            object.__setattr__(self, name, _finite_float(getattr(self, name), "rect", name))
        for name in ("width", "height"):
            if getattr(self, name) <= 0.0:
                raise ScenarioError("rect", f"{name} must be > 0, got {getattr(self, name)!r}")

    @property
    def corners(self) -> np.ndarray:
        """(4, 2) counter-clockwise corners starting at the lower-left one."""
        x0, y0, x1, y1 = self.x, self.y, self.x + self.width, self.y + self.height
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])

    def half_and_center(self) -> tuple[np.ndarray, np.ndarray]:
        """(half extents (2,), centre (2,)) of the box [m], read-only: the geometry every distance uses."""
        # Computed once per rectangle (the fields are frozen); read-only so no caller can alter it.
        cached = self.__dict__.get("_geometry")
        if cached is None:
            half = np.array([self.width, self.height]) / 2.0
            center = np.array([self.x, self.y]) + half
            half.setflags(write=False)
            center.setflags(write=False)
            cached = (half, center)
            self.__dict__["_geometry"] = cached
        return cached

    def _signed_distance_xy(self, xy: np.ndarray) -> np.ndarray:
        """Exact box distance (negative inside, depth to the nearest side) [m]."""
        half, center = self.half_and_center()
        q = np.abs(xy - center) - half
        q0, q1 = q[:, 0], q[:, 1]
        outside = np.hypot(np.maximum(q0, 0.0), np.maximum(q1, 0.0))
        inside = np.minimum(np.maximum(q0, q1), 0.0)
        return outside + inside

    def _closest_points_xy(self, xy: np.ndarray) -> np.ndarray:
        """Clamp outside points onto the box; push inside points to the nearest side."""
        half, center = self.half_and_center()
        lo, hi = center - half, center + half
        out = np.clip(xy, lo, hi)
        rel = xy - center
        q = np.abs(rel) - half
        interior = np.all(q < 0.0, axis=1)
        if np.any(interior):
            axis = np.where(q[interior, 0] >= q[interior, 1], 0, 1)  # the side with the least depth
            rows = np.flatnonzero(interior)
            side = np.where(rel[rows, axis] >= 0.0, hi[axis], lo[axis])
            out[rows, axis] = side
        return out

    def as_polygon(self, n: int = 64) -> np.ndarray:
        """The four corners (``n`` is ignored: a rectangle is exact with 4 vertices)."""
        del n
        return self.corners

    def to_polygon(self) -> Polygon:
        """The equivalent :class:`Polygon` (same id and activity window)."""
        return Polygon(self.corners, id=self.id, appear_at=self.appear_at, vanish_at=self.vanish_at)

    def to_spec(self) -> dict[str, Any]:
        """YAML form ``{rect: [x, y, width, height], id: ...}``."""
        return {"rect": [self.x, self.y, self.width, self.height], **self._timing_spec()}


@dataclass(frozen=True)
class Polygon(_TimedObstacle):
    """Simple polygon (convex or not, either orientation) given by its vertices [m].

    A repeated closing vertex (first == last) is dropped.  Rejected: fewer than
    3 distinct vertices, zero-length edges, zero area and self-intersections.
    """

    vertices: tuple[tuple[float, float], ...]
    _v: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._check_common()
        raw = self.vertices
        if isinstance(raw, np.ndarray):
            raw = raw.tolist()
        if isinstance(raw, (str, bytes, Mapping)) or not isinstance(raw, Iterable):
            raise ScenarioError("polygon", f"must be a list of [x, y] vertices, got {raw!r}")
        verts: list[tuple[float, float]] = []
        for k, vertex in enumerate(raw):
            if isinstance(vertex, (str, bytes)) or not isinstance(vertex, (Sequence, np.ndarray)) or len(vertex) != 2:
                raise ScenarioError(f"polygon[{k}]", f"vertex must be [x, y], got {vertex!r}")
            verts.append(tuple(_finite_float(c, f"polygon[{k}]", "coordinate") for c in vertex))  # type: ignore[arg-type]
        if len(verts) >= 2 and verts[0] == verts[-1]:
            verts.pop()
        if len(verts) < 3:
            raise ScenarioError("polygon", f"needs at least 3 distinct vertices, got {len(verts)}")
        v = np.asarray(verts, dtype=float)
        nxt = np.roll(v, -1, axis=0)
        zero = np.flatnonzero(np.all(v == nxt, axis=1))
        if zero.size:
            k = int(zero[0])
            raise ScenarioError(
                f"polygon[{(k + 1) % len(verts)}]", f"repeats vertex {k} {list(verts[k])} (zero-length edge)"
            )
        spread = np.linalg.svd(v - v.mean(axis=0), compute_uv=False)
        if spread[1] <= 1e-12 * spread[0]:
            raise ScenarioError("polygon", "has zero area (all vertices collinear)")
        crossing = _first_self_intersection(v)
        if crossing is not None:
            k, m = crossing
            raise ScenarioError(
                "polygon", f"is self-intersecting: edge {k} (vertices {k}, {(k + 1) % len(v)}) meets edge {m}"
            )
        v.setflags(write=False)
        object.__setattr__(self, "vertices", tuple(verts))
        object.__setattr__(self, "_v", v)

    @staticmethod
    def _area_of(v: np.ndarray) -> float:
        x, y = v[:, 0], v[:, 1]
        return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))

    @property
    def area(self) -> float:
        """Signed shoelace area [m^2] (positive when counter-clockwise)."""
        return self._area_of(self._v)

    def _edges(self) -> tuple[np.ndarray, np.ndarray]:
        return self._v, np.roll(self._v, -1, axis=0)

    def _signed_distance_xy(self, xy: np.ndarray) -> np.ndarray:
        """Distance to the nearest edge, negated inside (even-odd rule) [m]."""
        a, b = self._edges()
        dist, _ = _segments_distance(xy, a, b)
        inside = _inside_even_odd(xy, a, b)
        return np.where(inside, -dist, dist)

    def _closest_points_xy(self, xy: np.ndarray) -> np.ndarray:
        """Nearest point on the polygon boundary."""
        _, closest = _segments_distance(xy, *self._edges())
        return closest

    def as_polygon(self, n: int = 64) -> np.ndarray:
        """The vertices as given (``n`` is ignored)."""
        del n
        return np.array(self._v)

    def to_spec(self) -> dict[str, Any]:
        """YAML form ``{polygon: [[x, y], ...], id: ...}``."""
        return {"polygon": [list(v) for v in self.vertices], **self._timing_spec()}


Obstacle: TypeAlias = Circle | Rectangle | Polygon


# --------------------------------------------------------------------------- YAML forms

_SHAPE_KEYS = ("rect", "circle", "polygon")
_COMMON_KEYS = ("id", "appear_at", "vanish_at")


def obstacle_from_spec(spec: Any, where: str, *, default_id: str | None = None) -> Obstacle:
    """Build an obstacle from its YAML form.

    Forms (each optionally with ``id``, ``appear_at``, ``vanish_at``)::

        {rect: [x, y, width, height]}
        {circle: {center: [x, y], radius: r}}
        {polygon: [[x, y], [x, y], [x, y], ...]}

    Args:
        spec: the mapping read from the scenario file.
        where: dotted path of ``spec`` in the file, e.g. ``"obstacles[2]"``;
            prefixed to every error field.
        default_id: id used when ``spec`` has none (defaults to ``where``).

    Raises:
        ScenarioError: e.g. ``ScenarioError("obstacles[2].rect", "width must be > 0, got -3")``.
    """
    if not isinstance(spec, Mapping):
        raise ScenarioError(where, f"obstacle must be a mapping with one of {', '.join(_SHAPE_KEYS)}, got {spec!r}")
    for key in spec:
        if key not in _SHAPE_KEYS + _COMMON_KEYS:
            raise unknown_key(key, _SHAPE_KEYS + _COMMON_KEYS, where)
    shapes = [key for key in _SHAPE_KEYS if key in spec]
    if len(shapes) != 1:
        found = f"found {', '.join(shapes)}" if shapes else "found none"
        raise ScenarioError(where, f"obstacle needs exactly one of {', '.join(_SHAPE_KEYS)} ({found})")
    kind = shapes[0]
    ident = spec.get("id", default_id if default_id is not None else where)
    if isinstance(ident, bool) or not isinstance(ident, (str, int)) or ident == "":
        raise ScenarioError(f"{where}.id", f"must be a non-empty string, got {ident!r}")
    common: dict[str, Any] = {"id": str(ident)}
    for name in ("appear_at", "vanish_at"):
        if spec.get(name) is not None:
            common[name] = _finite_float(spec[name], f"{where}.{name}", name)
    body = spec[kind]
    try:
        if kind == "rect":
            if isinstance(body, (str, bytes, Mapping)) or not isinstance(body, Sequence) or len(body) != 4:
                raise ScenarioError("rect", f"must be [x, y, width, height], got {body!r}")
            names = ("x", "y", "width", "height")
            values = [_finite_float(value, "rect", name) for name, value in zip(names, body, strict=True)]
            return Rectangle(*values, **common)
        if kind == "circle":
            if not isinstance(body, Mapping):
                raise ScenarioError("circle", f"must be {{center: [x, y], radius: r}}, got {body!r}")
            for key in body:
                if key not in ("center", "radius"):
                    raise unknown_key(key, ("center", "radius"), "circle")
            for key in ("center", "radius"):
                if key not in body:
                    raise ScenarioError(f"circle.{key}", "is required")
            center = body["center"]
            if isinstance(center, (str, bytes, Mapping)) or not isinstance(center, Sequence):
                raise ScenarioError("circle.center", f"must be [x, y], got {center!r}")
            return Circle(center, body["radius"], **common)
        return Polygon(body, **common)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}.{exc.field}", str(exc).split(": ", 1)[1]) from None


# --------------------------------------------------------------------------- field


class ObstacleField:
    """All obstacles of a scenario, with queries restricted to those active at ``t``.

    Non-empty ids must be unique (FormationError otherwise); unnamed obstacles
    (``id == ""``) are allowed and reported as ``"obstacles[k]"`` by :meth:`label`.
    """

    def __init__(self, obstacles: Iterable[Obstacle] = ()) -> None:
        self.obstacles: tuple[Obstacle, ...] = tuple(obstacles)
        seen: dict[str, int] = {}
        for k, obstacle in enumerate(self.obstacles):
            if not isinstance(obstacle, (Circle, Rectangle, Polygon)):
                raise FormationError(f"obstacles[{k}]: not an obstacle object, got {type(obstacle).__name__}")
            if not obstacle.id:
                continue  # unnamed obstacles are reported by position (see label)
            if obstacle.id in seen:
                first = seen[obstacle.id]
                raise FormationError(f"obstacles[{k}]: duplicate id {obstacle.id!r} (also obstacles[{first}])")
            seen[obstacle.id] = k

    def __len__(self) -> int:
        return len(self.obstacles)

    def __iter__(self) -> Iterator[Obstacle]:
        return iter(self.obstacles)

    def label(self, index: int) -> str:
        """Id of obstacle ``index``, or ``"obstacles[index]"`` when it has none."""
        return self.obstacles[index].id or f"obstacles[{index}]"

    def active_at(self, t: float) -> list[Obstacle]:
        """Obstacles whose activity window contains ``t``."""
        return [o for o in self.obstacles if o.active(t)]

    def active_mask(self, t: float) -> np.ndarray:
        """(n_obstacles,) bool activity at ``t``, aligned with ``self.obstacles``."""
        return np.array([o.active(t) for o in self.obstacles], dtype=bool)

    def distances(self, points: Any, t: float) -> np.ndarray:
        """(M, n_obstacles) signed distances; columns of inactive obstacles are +inf."""
        xy, _ = _as_query(points)
        return self._distances_xy(xy, t)

    def _distances_xy(self, xy: np.ndarray, t: float) -> np.ndarray:
        """:meth:`distances` of a finite (M, 2) float array (unchecked queries)."""
        out = np.full((xy.shape[0], len(self.obstacles)), np.inf)
        for k, obstacle in enumerate(self.obstacles):
            if obstacle.active(t):
                out[:, k] = obstacle._signed_distance_xy(xy)
        return out

    def clearance(self, points: Any, t: float) -> np.ndarray:
        """(M,) smallest signed distance to any obstacle active at ``t`` (+inf if none)."""
        xy, single = _as_query(points)
        best = np.full(xy.shape[0], np.inf)
        for obstacle in self.obstacles:
            if obstacle.active(t):
                best = np.minimum(best, obstacle.signed_distance(xy))
        return _finish(best, single)

    def nearest(self, points: Any, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest active obstacle of each point.

        Returns:
            closest: (M, 2) closest boundary point (NaN where no obstacle is active),
            signed_distance: (M,) signed distance to it (+inf where none),
            index: (M,) index into ``self.obstacles`` (-1 where none).
        """
        xy, _ = _as_query(points)
        m = xy.shape[0]
        closest = np.full((m, 2), np.nan)
        best = np.full(m, np.inf)
        index = np.full(m, -1, dtype=int)
        for k, obstacle in enumerate(self.obstacles):
            if not obstacle.active(t):
                continue
            sd = obstacle.signed_distance(xy)
            better = sd < best
            if np.any(better):
                best[better] = sd[better]
                index[better] = k
                closest[better] = obstacle.closest_points(xy[better])
        return closest, best, index
