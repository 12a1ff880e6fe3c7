"""Property-based tests of the message validation the nodes use (docs/reliability.md, "Bad input").

Hypothesis builds valid AgentState, VirtualLeaderState, AffineTransform and ObstacleArray
messages and overwrites none, one or two of their fields with what a hostile or broken
publisher could put on the wire (NaN, +-inf, huge and tiny numbers, ids 0 / out of range /
repeated, arrays of the wrong length, a singular A, unnormalised stamps). The message is
serialised and deserialised as a subscriber would (rclpy.serialization, no ROS graph) and
handed to the conversion function the nodes call (formation_ros.convert).

Property: either the function raises :class:`BadMessage` naming a field that an independent
oracle (below) finds bad, or it returns a sample whose values are finite, within the
documented limits and equal to what was sent, and which the nodes' next step accepts
(``ObstacleField`` for obstacles). A message the oracle finds good must be accepted. The
per-step inbox keeps the first copy of a (step, source) and counts every repeat.
"""

from __future__ import annotations

import math
import re
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from formation_core.obstacles import Circle, ObstacleField, Polygon, Rectangle
from formation_ros.convert import (
    MAX_ABS_ACCELERATION,
    MAX_ABS_POSITION,
    MAX_ABS_VELOCITY,
    MAX_POLYGON_VERTICES,
    BadMessage,
    affine_from_msg,
    affine_to_msg,
    agent_state_from_msg,
    agent_state_to_msg,
    obstacles_from_msg,
    virtual_leader_from_msg,
    virtual_leader_to_msg,
)
from formation_ros.inbox import StepInbox
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message

from formation_msgs.msg import AffineTransform, AgentState, Obstacle, ObstacleArray, VirtualLeaderState

UINT32, UINT64 = 2**32 - 1, 2**64 - 1
LIMITS = {"position": MAX_ABS_POSITION, "velocity": MAX_ABS_VELOCITY, "acceleration": MAX_ABS_ACCELERATION}

# =========================================================================== field strategies
#
# Each message starts valid and then has none, one or two of its fields overwritten with a hostile
# value: every rejection path is exercised on its own, and the accepted path too (a message
# made of independently random fields would almost never get past its first check).

EDGE_FLOATS = [math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -5e-324, 0.0, -0.0, -1.0]
EDGE_FLOATS += [MAX_ABS_POSITION, -MAX_ABS_POSITION, MAX_ABS_POSITION * (1 + 1e-15), MAX_ABS_VELOCITY * (1 + 1e-15)]
HOSTILE_FLOATS = st.one_of(st.sampled_from(EDGE_FLOATS), st.floats(allow_nan=True, allow_infinity=True))
GOOD = st.floats(-1e3, 1e3)
HOSTILE_IDS = st.one_of(st.sampled_from([0, 8, 2**31, UINT32]), st.integers(0, UINT32))
UINT8 = st.integers(0, 255)
STEPS = st.one_of(st.integers(0, 1000), st.integers(0, UINT64))
DIMS = st.sampled_from([2, 3])
#: Stamp fields: any int32 seconds (valid, if odd), nanoseconds of 1e9 or more (not normalised: invalid).
STAMP_FIELDS = {
    "header.stamp.sec": st.integers(-(2**31), 2**31 - 1),
    "header.stamp.nanosec": st.integers(10**9, UINT32),
}
VECTOR_FIELDS = {f"{name}.{c}": HOSTILE_FLOATS for name in ("position", "velocity", "acceleration") for c in "xyz"}


def hostile_lists(length: int) -> st.SearchStrategy[list[float]]:
    """A float array of the wrong length, or of the right length holding a hostile value."""
    wrong = st.integers(0, 12).filter(lambda n: n != length).flatmap(lambda n: st.lists(GOOD, min_size=n, max_size=n))
    spoiled = st.tuples(st.lists(GOOD, min_size=length, max_size=length), st.integers(0, length - 1), HOSTILE_FLOATS)
    return st.one_of(wrong, spoiled.map(lambda t: [*t[0][: t[1]], t[2], *t[0][t[1] + 1 :]]))


def set_field(msg: Any, path: str, value: Any) -> None:
    """``set_field(msg, "header.stamp.nanosec", 5)``."""
    *parents, name = path.split(".")
    for part in parents:
        msg = getattr(msg, part)
    setattr(msg, name, value)


@st.composite
def corrupted(draw: st.DrawFn, msg: Any, fields: dict[str, st.SearchStrategy[Any]], field: str | None) -> Any:
    """``msg`` with ``field`` (if given) and up to one more, or (``field`` None) zero to two of ``fields``
    overwritten by a value of their hostile strategy."""
    chosen = draw(st.lists(st.sampled_from(sorted(fields)), max_size=1 if field else 2, unique=True), label="also")
    for path in dict.fromkeys([field, *chosen] if field else chosen):
        set_field(msg, path, draw(fields[path], label=path))
    return msg


def per_field(fields: dict[str, Any]) -> Any:
    """Parametrize a test over "any field" (None) and each field: every rejection path runs in CI."""
    return pytest.mark.parametrize("field", [None, *sorted(fields)])


#: Examples per field of a per-field test (the field-less case runs as many as the profile's other tests).
PER_FIELD = settings(max_examples=max(10, settings.default.max_examples // 5))


@st.composite
def valid_header(draw: st.DrawFn, msg: Any) -> None:
    msg.header.stamp.sec = draw(st.integers(0, 10**6))
    msg.header.stamp.nanosec = draw(st.integers(0, 999_999_999))
    msg.header.frame_id = "map"


@st.composite
def valid_vectors(draw: st.DrawFn, msg: Any) -> None:
    for obj in (msg.position, msg.velocity, msg.acceleration):
        obj.x, obj.y, obj.z = draw(GOOD), draw(GOOD), draw(GOOD)


def received(msg: Any) -> Any:
    """``msg`` as a subscriber gets it: serialised to CDR and back."""
    return deserialize_message(serialize_message(msg), type(msg))


def components(obj: Any, dim: int) -> list[float]:
    return [obj.x, obj.y, obj.z][:dim]


def vector_is_bad(values: list[float], limit: float) -> bool:
    return not all(math.isfinite(v) and abs(v) <= limit for v in values)


def clock_errors(msg: Any) -> set[str]:
    """Oracle of the fields shared by AffineTransform and VirtualLeaderState: maneuver clock and stamp."""
    bad = set()
    if not (math.isfinite(msg.maneuver_time) and msg.maneuver_time >= 0.0):
        bad.add("maneuver_time")
    if not (math.isfinite(msg.speed_scale) and 0.0 < msg.speed_scale <= 1.0):
        bad.add("speed_scale")
    if msg.header.stamp.nanosec >= 10**9:
        bad.add("header.stamp.nanosec")
    return bad


def check_rejection(err: BadMessage, bad: set[str]) -> None:
    """A clear rejection: ``"<field>: <reason>"`` with a field the oracle finds bad."""
    assert str(err).startswith(f"{err.field}: ") and len(str(err)) > len(err.field) + 2, str(err)
    assert err.field in bad, f"rejected {err.field!r} ({err}) but the oracle finds bad: {sorted(bad)}"


# =========================================================================== AgentState

AGENT_FIELDS = {
    "agent_id": HOSTILE_IDS,
    "role": st.integers(2, 255),
    "status": st.integers(3, 255),
    "apf_force": st.one_of(HOSTILE_FLOATS, st.floats(max_value=-1e-300)),
    **VECTOR_FIELDS,
    **STAMP_FIELDS,
}


@st.composite
def agent_states(draw: st.DrawFn, field: str | None = None) -> AgentState:
    msg = AgentState()
    draw(valid_header(msg))
    draw(valid_vectors(msg))
    msg.agent_id, msg.step = draw(st.integers(1, 7)), draw(STEPS)
    msg.role, msg.status = draw(st.sampled_from([0, 1])), draw(st.sampled_from([0, 1, 2]))
    msg.apf_force = draw(st.floats(0.0, 100.0))
    return draw(corrupted(msg, AGENT_FIELDS, field))


def agent_state_errors(msg: AgentState, dim: int, max_id: int | None) -> set[str]:
    bad = set()
    if msg.agent_id < 1 or (max_id is not None and msg.agent_id > max_id):
        bad.add("agent_id")
    if msg.role not in (AgentState.ROLE_LEADER, AgentState.ROLE_FOLLOWER):
        bad.add("role")
    if msg.status not in (AgentState.STATUS_OK, AgentState.STATUS_DEGRADED, AgentState.STATUS_CRASHED):
        bad.add("status")
    for name, limit in LIMITS.items():
        if vector_is_bad(components(getattr(msg, name), dim), limit):
            bad.add(name)
    if not (math.isfinite(msg.apf_force) and msg.apf_force >= 0.0):
        bad.add("apf_force")
    if msg.header.stamp.nanosec >= 10**9:
        bad.add("header.stamp.nanosec")
    return bad


@per_field(AGENT_FIELDS)
@PER_FIELD
@given(data=st.data(), dim=DIMS, max_id=st.sampled_from([None, 1, 7, UINT32]))
def test_agent_state_is_rejected_or_valid(field: str | None, data: st.DataObject, dim: int, max_id: int | None) -> None:
    msg = received(data.draw(agent_states(field), label="msg"))
    bad = agent_state_errors(msg, dim, max_id)
    try:
        s = agent_state_from_msg(msg, dim, max_id)
    except BadMessage as err:
        check_rejection(err, bad)
        return
    assert not bad, f"accepted a message with bad {sorted(bad)}"
    assert (s.agent_id, s.role, s.status, s.step) == (msg.agent_id, msg.role, msg.status, msg.step)
    for name in LIMITS:
        np.testing.assert_array_equal(getattr(s, name[0]), components(getattr(msg, name), dim))
    assert s.apf_force == msg.apf_force and math.isfinite(s.t)


# =========================================================================== VirtualLeaderState

CLOCK_FIELDS = {
    "maneuver_time": st.one_of(HOSTILE_FLOATS, st.floats(max_value=-1e-300)),
    "speed_scale": st.one_of(HOSTILE_FLOATS, st.floats(1.0, 2.0, exclude_min=True), st.floats(-2.0, 0.0)),
}
VL_FIELDS = {
    "agents": st.one_of(
        st.lists(st.integers(1, 7), min_size=2, max_size=8).filter(lambda a: len(set(a)) < len(a)),  # repeated
        st.lists(st.one_of(st.integers(0, 9), HOSTILE_IDS), min_size=1, max_size=8),  # 0 or out of range
    ),
    "max_apf_force": HOSTILE_FLOATS,
    **CLOCK_FIELDS,
    **VECTOR_FIELDS,
    **STAMP_FIELDS,
}


@st.composite
def virtual_leader_states(draw: st.DrawFn, field: str | None = None) -> VirtualLeaderState:
    msg = VirtualLeaderState()
    draw(valid_header(msg))
    draw(valid_vectors(msg))
    msg.step = draw(STEPS)
    msg.speed_scale = draw(st.floats(0.0, 1.0, exclude_min=True))
    msg.maneuver_time, msg.max_apf_force = draw(st.floats(0.0, 1e4)), draw(st.floats(0.0, 100.0))
    msg.agents = draw(st.lists(st.integers(1, 7), max_size=7, unique=True))
    return draw(corrupted(msg, VL_FIELDS, field))


def virtual_leader_errors(msg: VirtualLeaderState, dim: int, max_id: int | None) -> set[str]:
    bad = clock_errors(msg)
    agents = list(msg.agents)
    if len(set(agents)) != len(agents) or any(a < 1 or (max_id is not None and a > max_id) for a in agents):
        bad.add("agents")
    for name, limit in LIMITS.items():
        if vector_is_bad(components(getattr(msg, name), dim), limit):
            bad.add(name)
    return bad


@per_field(VL_FIELDS)
@PER_FIELD
@given(data=st.data(), dim=DIMS, max_id=st.sampled_from([None, 7]))
def test_virtual_leader_state_is_rejected_or_valid(
    field: str | None, data: st.DataObject, dim: int, max_id: int | None
) -> None:
    msg = received(data.draw(virtual_leader_states(field), label="msg"))
    bad = virtual_leader_errors(msg, dim, max_id)
    try:
        s = virtual_leader_from_msg(msg, dim, max_id)
    except BadMessage as err:
        check_rejection(err, bad)
        return
    assert not bad, f"accepted a message with bad {sorted(bad)}"
    assert s.step == msg.step and s.tau == msg.maneuver_time and s.speed_scale == msg.speed_scale
    for name in LIMITS:
        np.testing.assert_array_equal(getattr(s, name[0]), components(getattr(msg, name), dim))
    assert math.isfinite(s.t)


# =========================================================================== AffineTransform

AFFINE_ARRAYS = (("a", True, MAX_ABS_POSITION), ("b", False, MAX_ABS_POSITION))
AFFINE_ARRAYS += (("a_dot", True, MAX_ABS_VELOCITY), ("b_dot", False, MAX_ABS_VELOCITY))
AFFINE_ARRAYS += (("a_ddot", True, MAX_ABS_ACCELERATION), ("b_ddot", False, MAX_ABS_ACCELERATION))


def singular(dim: int) -> st.SearchStrategy[list[float]]:
    """A (nearly) singular linear part: rank-deficient, or so small that det A < 1e-12."""
    small = st.sampled_from([0.0, 1e-7, 1e-5]).map(lambda k: (k * np.eye(dim)).ravel().tolist())
    rows = st.lists(GOOD, min_size=dim, max_size=dim).map(lambda r: np.tile(r, dim).tolist())
    return st.one_of(small, rows)


AFFINE_FIELDS = ("dimension", *(name for name, _, _ in AFFINE_ARRAYS), "maneuver_time", "speed_scale")
AFFINE_FIELDS += tuple(STAMP_FIELDS)


@st.composite
def affine_transforms(draw: st.DrawFn, dim: int, field: str | None = None) -> AffineTransform:
    msg = AffineTransform()
    draw(valid_header(msg))
    msg.step, msg.dimension = draw(STEPS), dim
    angle, scale = draw(st.floats(-math.pi, math.pi)), draw(st.floats(0.1, 100.0))
    linear = np.eye(dim)
    linear[:2, :2] = [[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]]
    msg.a = (scale * linear).ravel().tolist()
    for name, square, _ in AFFINE_ARRAYS[1:]:
        size = dim * dim if square else dim
        setattr(msg, name, draw(st.lists(GOOD, min_size=size, max_size=size)))
    msg.maneuver_time, msg.speed_scale = draw(st.floats(0.0, 1e4)), draw(st.floats(0.0, 1.0, exclude_min=True))
    fields = {name: hostile_lists(dim * dim if square else dim) for name, square, _ in AFFINE_ARRAYS}
    fields["a"] = st.one_of(fields["a"], singular(dim))
    fields["dimension"] = st.one_of(st.sampled_from([0, 1, 4, 255]), UINT8)
    return draw(corrupted(msg, {**fields, **CLOCK_FIELDS, **STAMP_FIELDS}, field))


def affine_errors(msg: AffineTransform, dim: int) -> set[str]:
    if msg.dimension != dim:
        return {"dimension"}
    bad = clock_errors(msg)
    for name, square, limit in AFFINE_ARRAYS:
        values = list(getattr(msg, name))
        if len(values) != (dim * dim if square else dim) or vector_is_bad(values, limit):
            bad.add(name)
    if "a" not in bad and abs(np.linalg.det(np.reshape(msg.a, (dim, dim)))) < 1e-12:
        bad.add("a")
    return bad


@per_field(dict.fromkeys(AFFINE_FIELDS))
@PER_FIELD
@given(data=st.data(), dim=DIMS)
def test_affine_transform_is_rejected_or_valid(field: str | None, data: st.DataObject, dim: int) -> None:
    msg = received(data.draw(affine_transforms(dim, field), label="msg"))
    bad = affine_errors(msg, dim)
    try:
        s = affine_from_msg(msg, dim)
    except BadMessage as err:
        check_rejection(err, bad)
        return
    assert not bad, f"accepted a message with bad {sorted(bad)}"
    for attr, (name, _, _) in zip(("A", "b", "dA", "db", "ddA", "ddb"), AFFINE_ARRAYS, strict=True):
        np.testing.assert_array_equal(getattr(s, attr).ravel(), list(getattr(msg, name)))
    assert abs(np.linalg.det(s.A)) >= 1e-12
    assert (s.tau, s.speed_scale, s.step) == (msg.maneuver_time, msg.speed_scale, msg.step)


# =========================================================================== ObstacleArray

SHAPES = (Obstacle.SHAPE_CIRCLE, Obstacle.SHAPE_RECTANGLE, Obstacle.SHAPE_POLYGON)


@st.composite
def valid_obstacles(draw: st.DrawFn, ident: str) -> Obstacle:
    """A disc, a box or a convex polygon with a consistent activity window."""
    msg = Obstacle(id=ident, shape=draw(st.sampled_from(SHAPES)), active=draw(st.booleans()))
    x, y, size = draw(GOOD), draw(GOOD), draw(st.floats(0.5, 100.0))
    if msg.shape == Obstacle.SHAPE_CIRCLE:
        msg.geometry = [x, y, size]
    elif msg.shape == Obstacle.SHAPE_RECTANGLE:
        msg.geometry = [x, y, size, draw(st.floats(0.5, 100.0))]
    else:
        angles = np.linspace(0.0, 2.0 * math.pi, draw(st.integers(3, 8)), endpoint=False) + draw(st.floats(0.0, 1.0))
        msg.geometry = np.column_stack([x + size * np.cos(angles), y + size * np.sin(angles)]).ravel().tolist()
    msg.appear_at = draw(st.one_of(st.just(-math.inf), st.floats(-50.0, 50.0)))
    msg.vanish_at = draw(st.one_of(st.just(math.inf), st.floats(msg.appear_at + 0.1, 100.0)))
    return msg


OBSTACLE_FIELDS = {
    "shape": UINT8,
    "geometry": st.one_of(st.lists(st.one_of(GOOD, HOSTILE_FLOATS), max_size=12), hostile_lists(3), hostile_lists(4)),
    "appear_at": st.one_of(HOSTILE_FLOATS, st.floats(-50.0, 150.0)),
    "vanish_at": st.one_of(HOSTILE_FLOATS, st.floats(-50.0, 150.0)),
}


@st.composite
def obstacle_arrays(draw: st.DrawFn, field: str | None = None) -> list[Obstacle]:
    """Zero to four valid obstacles (distinct ids, some unnamed); then ``field`` of one of them corrupted
    (``"id"``: a repeated id), or (``field`` None) zero to two random corruptions."""
    names = draw(
        st.lists(st.sampled_from(["wall", "sudden", "obs1", "x", "y"]), min_size=1 if field else 0, max_size=4)
    )
    names = [draw(st.sampled_from([name, ""])) if k else name for k, name in enumerate(dict.fromkeys(names))]
    obstacles = [draw(valid_obstacles(name)) for name in names]
    fields = [field] if field else draw(st.lists(st.sampled_from(["id", *OBSTACLE_FIELDS]), max_size=2))
    for name in fields if obstacles else ():
        k = draw(st.integers(0, len(obstacles) - 1))
        if name == "id":
            k = draw(st.integers(1, len(obstacles) - 1)) if len(obstacles) > 1 else k
            obstacles[k].id = obstacles[0].id  # a repeat, unless both are unnamed
        else:
            setattr(obstacles[k], name, draw(OBSTACLE_FIELDS[name]))
    return obstacles


def obstacle_errors(obstacles: list[Obstacle], k: int) -> set[str]:
    """Fields of ``obstacles[k]`` the oracle finds bad (polygon simplicity is left to the validator)."""
    msg, where = obstacles[k], f"obstacles[{k}]"
    bad = set()
    if msg.id and any(o.id == msg.id for o in obstacles[:k]):
        bad.add(f"{where}.id")
    geometry = list(msg.geometry)
    if vector_is_bad(geometry, MAX_ABS_POSITION):
        bad.add(f"{where}.geometry")
    if msg.appear_at == math.inf or math.isnan(msg.appear_at):
        bad.add(f"{where}.appear_at")
    if msg.vanish_at == -math.inf or math.isnan(msg.vanish_at):
        bad.add(f"{where}.vanish_at")
    if not ({f"{where}.appear_at", f"{where}.vanish_at"} & bad) and msg.vanish_at <= msg.appear_at:
        bad.add(f"{where}.vanish_at")
    if msg.shape > Obstacle.SHAPE_POLYGON:
        bad.add(f"{where}.shape")
    elif not shape_fits(msg.shape, geometry):
        bad.add(f"{where}.geometry")
    return bad


def shape_fits(shape: int, geometry: list[float]) -> bool:
    """[cx, cy, r > 0], [x, y, w > 0, h > 0], or 3..MAX_POLYGON_VERTICES (x, y) pairs."""
    if shape == Obstacle.SHAPE_CIRCLE:
        return len(geometry) == 3 and geometry[2] > 0.0
    if shape == Obstacle.SHAPE_RECTANGLE:
        return len(geometry) == 4 and min(geometry[2:]) > 0.0
    return 6 <= len(geometry) <= 2 * MAX_POLYGON_VERTICES and len(geometry) % 2 == 0


def check_obstacle(obstacle: Any, msg: Obstacle) -> None:
    """An accepted obstacle matches its message: same id, shape, numbers and activity window."""
    kinds = {Obstacle.SHAPE_CIRCLE: Circle, Obstacle.SHAPE_RECTANGLE: Rectangle, Obstacle.SHAPE_POLYGON: Polygon}
    assert isinstance(obstacle, kinds[msg.shape]) and obstacle.id == msg.id
    if isinstance(obstacle, Circle):
        assert [*obstacle.center, obstacle.radius] == list(msg.geometry)
    elif isinstance(obstacle, Rectangle):
        assert [obstacle.x, obstacle.y, obstacle.width, obstacle.height] == list(msg.geometry)
    assert (obstacle.appear_at is None) == (msg.appear_at == -math.inf)
    assert (obstacle.vanish_at is None) == (msg.vanish_at == math.inf)
    distance = np.asarray(obstacle.signed_distance(np.array([[0.0, 0.0], [1e3, -1e3], [-MAX_ABS_POSITION, 0.0]])))
    assert np.all(np.isfinite(distance))


@per_field({"id": None, **OBSTACLE_FIELDS})
@PER_FIELD
@given(data=st.data())
def test_obstacle_array_is_rejected_or_valid(field: str | None, data: st.DataObject) -> None:
    """What the agent and planner nodes do with /formation/obstacles: ObstacleField(obstacles_from_msg(msg))."""
    sent = ObstacleArray()
    sent.obstacles = data.draw(obstacle_arrays(field), label="obstacles")
    msg = received(sent)
    got = list(msg.obstacles)
    try:
        field = ObstacleField(obstacles_from_msg(msg))
    except BadMessage as err:
        match = re.fullmatch(r"obstacles\[(\d+)\]\.(id|shape|geometry|appear_at|vanish_at)", err.field)
        assert match, str(err)
        k = int(match.group(1))
        bad = obstacle_errors(got, k)
        if got[k].shape == Obstacle.SHAPE_POLYGON and err.field.endswith(".geometry"):
            bad.add(err.field)  # not simple, zero area, repeated vertices: the validator's call
        check_rejection(err, bad)
        assert not any(obstacle_errors(got, j) for j in range(k)), "an earlier, bad obstacle went unreported"
        return
    for k, (obstacle, one) in enumerate(zip(field.obstacles, got, strict=True)):
        assert not obstacle_errors(got, k), obstacle_errors(got, k)
        check_obstacle(obstacle, one)


def test_oversized_polygon_is_rejected_before_its_quadratic_check() -> None:
    """A polygon of 5000 vertices would take minutes and gigabytes to check: rejected at once."""
    angles = np.linspace(0.0, 2.0 * math.pi, 5000, endpoint=False)
    sent = ObstacleArray()
    sent.obstacles = [Obstacle(id="huge", shape=Obstacle.SHAPE_POLYGON, appear_at=-math.inf, vanish_at=math.inf)]
    sent.obstacles[0].geometry = np.column_stack([np.cos(angles), np.sin(angles)]).ravel().tolist()
    with pytest.raises(BadMessage, match=r"obstacles\[0\]\.geometry: at most 1000 vertices"):
        obstacles_from_msg(received(sent))


# =========================================================================== round trips: good values pass

FINITE = st.floats(-1e3, 1e3)


@given(
    dim=DIMS,
    values=st.lists(FINITE, min_size=9, max_size=9),
    agent_id=st.integers(1, 7),
    step=st.integers(0, UINT64),
    t=st.floats(0.0, 1e6),
    force=st.floats(0.0, 1e3),
)
def test_valid_agent_state_round_trips(
    dim: int, values: list[float], agent_id: int, step: int, t: float, force: float
) -> None:
    p, v, a = (np.array(values[k : k + dim]) for k in (0, 3, 6))
    msg = agent_state_to_msg(
        AgentState(), agent_id=agent_id, role=1, status=0, step=step, t=t, p=p, v=v, a=a, apf_force=force
    )
    s = agent_state_from_msg(received(msg), dim, 7)
    assert (s.agent_id, s.step, s.apf_force) == (agent_id, step, force)
    np.testing.assert_array_equal(np.concatenate([s.p, s.v, s.a]), np.concatenate([p, v, a]))
    assert abs(s.t - t) <= 1e-9 * max(1.0, t)


@given(
    dim=DIMS,
    values=st.lists(FINITE, min_size=9, max_size=9),
    scale=st.floats(1e-3, 1.0),
    tau=st.floats(0.0, 1e4),
    agents=st.lists(st.integers(1, 7), max_size=7, unique=True),
)
def test_valid_virtual_leader_and_affine_round_trip(
    dim: int, values: list[float], scale: float, tau: float, agents: list[int]
) -> None:
    p, v, a = (np.array(values[k : k + dim]) for k in (0, 3, 6))
    vl = SimpleNamespace(t=tau, p=p, v=v, a=a, speed_scale=scale, tau=tau, max_force=1.0)
    vl_msg = virtual_leader_to_msg(VirtualLeaderState(), step=3, sample=vl)
    vl_msg.agents = agents
    got = virtual_leader_from_msg(received(vl_msg), dim, 7)
    assert (got.step, got.tau, got.speed_scale) == (3, tau, scale)
    np.testing.assert_array_equal(np.concatenate([got.p, got.v, got.a]), np.concatenate([p, v, a]))
    sample = SimpleNamespace(A=2.0 * np.eye(dim), b=p, dA=np.zeros((dim, dim)), db=v, ddA=np.eye(dim), ddb=a)
    affine = affine_to_msg(AffineTransform(), step=4, t=tau, tau=tau, speed_scale=scale, sample=sample)
    got_affine = affine_from_msg(received(affine), dim)
    np.testing.assert_array_equal(got_affine.A, sample.A)
    np.testing.assert_array_equal(got_affine.b, p)
    assert (got_affine.tau, got_affine.speed_scale) == (tau, scale)


# =========================================================================== inbox: duplicates


@given(puts=st.lists(st.tuples(st.integers(0, 3), st.sampled_from([1, 2, 3, "vl"]), st.integers()), max_size=40))
def test_inbox_keeps_the_first_copy_and_counts_every_repeat(puts: list[tuple[int, Any, int]]) -> None:
    """A source that sends the same step twice (a re-send, or two publishers claiming one id) is de-duplicated."""
    inbox = StepInbox()
    first: dict[tuple[int, Any], int] = {}
    for arrival, (step, source, item) in enumerate(puts):
        assert inbox.put(step, source, item, float(arrival)) == ((step, source) not in first)
        first.setdefault((step, source), item)
    assert inbox.duplicates == len(puts) - len(first)
    for (step, source), item in first.items():
        assert inbox.get(step, source) == item
