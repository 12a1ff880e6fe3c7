"""Message <-> numpy conversion and validation, the only place that knows both worlds.

Every ``*_from_msg`` validates what it reads (finite, in range, consistent lengths) and raises
:class:`BadMessage` naming the field and the reason; nodes log it, count the drop and carry on,
so a malformed or hostile message never crashes the swarm.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from formation_core.errors import FormationError
from formation_core.obstacles import Circle, Polygon, Rectangle

from formation_msgs.msg import (
    AffineKeyframe,
    AffineTransform,
    AgentState,
    AgentStateArray,
    NominalFormation,
    Obstacle,
    ObstacleArray,
    VirtualLeaderState,
)

#: Largest coordinate accepted from the network [m]; beyond it a value is garbage, not a position.
MAX_ABS_POSITION = 1.0e7
#: Largest speed / acceleration accepted from the network [m/s], [m/s^2].
MAX_ABS_VELOCITY = 1.0e4
MAX_ABS_ACCELERATION = 1.0e4
#: Real time: a ``vehicle_state`` stamped (with its measurement time, mavlink_bridge.node) more
#: than STAMP_MAX_AGE before the receiver's clock, or more than STAMP_MAX_AHEAD after it (a
#: vehicle's model runs up to a step ahead of the wall clock), means two clocks that disagree,
#: not a delay: the bridge then stamps it on arrival and an agent dates it by its arrival [s].
STAMP_MAX_AGE = 2.0
STAMP_MAX_AHEAD = 0.05
#: Most vertices accepted in a polygon obstacle (its simplicity check is quadratic in them).
MAX_POLYGON_VERTICES = 1000


class BadMessage(ValueError):
    """A received message failed validation; ``field`` names the culprit."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


# ----------------------------------------------------------------------------- time


def to_time(t: float) -> Time:
    """Seconds -> builtin_interfaces/Time (nanosecond exact for |t| < 2^53 ns)."""
    ns = round(t * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def from_time(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _stamp(stamp: Time) -> float:
    """A received header stamp in seconds; BadMessage when ``nanosec`` is not below 1e9 (not normalised)."""
    if not 0 <= stamp.nanosec < 1_000_000_000:
        raise BadMessage("header.stamp.nanosec", f"must be in [0, 1e9), got {stamp.nanosec}")
    return from_time(stamp)


def _clock(tau: float, scale: float) -> tuple[float, float]:
    """Validated maneuver_time (finite, >= 0: the virtual leader's clock starts at 0) and speed_scale (0, 1]."""
    tau, scale = float(tau), float(scale)
    if not (math.isfinite(tau) and tau >= 0.0):
        raise BadMessage("maneuver_time", f"must be finite and >= 0, got {tau}")
    if not (math.isfinite(scale) and 0.0 < scale <= 1.0):
        raise BadMessage("speed_scale", f"must be in (0, 1], got {scale}")
    return tau, scale


# ----------------------------------------------------------------------------- helpers


def _vec(obj, dim: int) -> np.ndarray:
    """geometry_msgs Point/Vector3 -> (dim,) array."""
    return np.array((obj.x, obj.y, obj.z)[:dim], dtype=float)


def _set_vec(obj, values: np.ndarray) -> None:
    vals = [float(x) for x in values] + [0.0] * (3 - len(values))
    obj.x, obj.y, obj.z = vals[0], vals[1], vals[2]


def _check(field: str, values: np.ndarray, limit: float) -> np.ndarray:
    if not np.all(np.isfinite(values)):
        raise BadMessage(field, f"must be finite, got {values.tolist()}")
    if np.any(np.abs(values) > limit):
        raise BadMessage(field, f"magnitude above {limit:g}: {values.tolist()}")
    return values


def _checked_vec(field: str, obj, dim: int, limit: float) -> np.ndarray:
    """:func:`_vec` then :func:`_check`, with the test done on the floats themselves (the hot path of
    every received state: no numpy call unless a value is bad, and then the same error)."""
    return _checked_values(field, (obj.x, obj.y, obj.z)[:dim], limit)


def _checked_values(field: str, values: tuple[float, ...], limit: float) -> np.ndarray:
    """The (d,) array of ``values`` after :func:`_check`'s test, done on the floats themselves."""
    for x in values:
        if not -limit <= x <= limit:  # also false for NaN
            _check(field, np.array(values, dtype=float), limit)  # raises, naming the field
    return np.array(values, dtype=float)


def _array(field: str, seq: Sequence[float], length: int, limit: float = math.inf) -> np.ndarray:
    values = np.asarray(seq, dtype=float)
    if values.shape != (length,):
        raise BadMessage(field, f"must have {length} entries, got {values.size}")
    return _check(field, values, limit)


# ----------------------------------------------------------------------------- agent state


@dataclass(frozen=True)
class AgentSample:
    """A validated AgentState: 1-based id, step, time and the (d,) vectors."""

    agent_id: int
    role: int
    status: int
    step: int
    t: float
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    apf_force: float

    @property
    def crashed(self) -> bool:
        return self.status == AgentState.STATUS_CRASHED


def agent_state_to_msg(
    msg: AgentState,
    *,
    agent_id: int,
    role: int,
    status: int,
    step: int,
    t: float,
    p: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    apf_force: float,
    frame_id: str = "map",
) -> AgentState:
    """Fill ``msg`` in place (messages are reused by publishers: no per-step allocation)."""
    msg.header.stamp = to_time(t)
    msg.header.frame_id = frame_id
    msg.agent_id = int(agent_id)
    msg.role = int(role)
    msg.status = int(status)
    msg.step = int(step)
    _set_vec(msg.position, p)
    _set_vec(msg.velocity, v)
    _set_vec(msg.acceleration, a)
    msg.apf_force = float(apf_force)
    return msg


def agent_state_from_msg(msg: AgentState, dim: int, max_id: int | None = None) -> AgentSample:
    stamp = msg.header.stamp
    p, v, a = msg.position, msg.velocity, msg.acceleration
    return agent_sample_from_fields(
        msg.agent_id,
        msg.role,
        msg.status,
        msg.step,
        stamp.sec,
        stamp.nanosec,
        (p.x, p.y, p.z),
        (v.x, v.y, v.z),
        (a.x, a.y, a.z),
        msg.apf_force,
        dim,
        max_id,
    )


def agent_sample_from_fields(
    agent_id: int,
    role: int,
    status: int,
    step: int,
    sec: int,
    nanosec: int,
    p: tuple[float, float, float],
    v: tuple[float, float, float],
    a: tuple[float, float, float],
    apf_force: float,
    dim: int,
    max_id: int | None = None,
) -> AgentSample:
    """The validated sample of an AgentState given as its field values (:func:`agent_state_from_msg`
    on a message; ``formation_bringup.view.cdr`` on values read straight from CDR bytes): the same
    checks and errors either way."""
    if agent_id < 1 or (max_id is not None and agent_id > max_id):
        raise BadMessage("agent_id", f"must be in 1..{max_id}, got {agent_id}")
    if role not in (AgentState.ROLE_LEADER, AgentState.ROLE_FOLLOWER):
        raise BadMessage("role", f"unknown role {role}")
    if status not in (AgentState.STATUS_OK, AgentState.STATUS_DEGRADED, AgentState.STATUS_CRASHED):
        raise BadMessage("status", f"unknown status {status}")
    pos = _checked_values("position", p[:dim], MAX_ABS_POSITION)
    vel = _checked_values("velocity", v[:dim], MAX_ABS_VELOCITY)
    acc = _checked_values("acceleration", a[:dim], MAX_ABS_ACCELERATION)
    force = float(apf_force)
    if not math.isfinite(force) or force < 0.0:
        raise BadMessage("apf_force", f"must be finite and >= 0, got {force}")
    if not 0 <= nanosec < 1_000_000_000:
        raise BadMessage("header.stamp.nanosec", f"must be in [0, 1e9), got {nanosec}")
    return AgentSample(
        agent_id=int(agent_id),
        role=int(role),
        status=int(status),
        step=int(step),
        t=sec + nanosec * 1e-9,
        p=pos,
        v=vel,
        a=acc,
        apf_force=force,
    )


def agent_states_to_msg(msg: AgentStateArray, states: Sequence[AgentState], frame_id: str = "map") -> AgentStateArray:
    """Fill ``msg`` in place with ``states`` — the AgentState messages themselves, as their agents
    published them — stamped with the latest of their stamps (zero when empty)."""
    msg.states = list(states)
    msg.header.frame_id = frame_id
    if states:
        msg.header.stamp = max((s.header.stamp for s in states), key=lambda st: (st.sec, st.nanosec))
    else:
        msg.header.stamp = Time()
    return msg


def agent_states_from_msg(
    msg: AgentStateArray, dim: int, max_id: int | None = None
) -> tuple[list[AgentSample], list[BadMessage]]:
    """Every element of an AgentStateArray validated as :func:`agent_state_from_msg` does.

    Returns the valid samples and one :class:`BadMessage` per malformed element (its field named
    ``states[k].<field>``) — one bad element does not cost the others. An agent id repeated in
    the message is malformed from its second occurrence on."""
    samples: list[AgentSample] = []
    errors: list[BadMessage] = []
    seen: set[int] = set()
    for k, element in enumerate(msg.states):
        try:
            sample = agent_state_from_msg(element, dim, max_id)
        except BadMessage as exc:
            errors.append(BadMessage(f"states[{k}].{exc.field}", str(exc).split(": ", 1)[-1]))
            continue
        if sample.agent_id in seen:
            errors.append(BadMessage(f"states[{k}].agent_id", f"uav{sample.agent_id} appears twice"))
            continue
        seen.add(sample.agent_id)
        samples.append(sample)
    return samples, errors


# ----------------------------------------------------------------------------- affine transform


@dataclass(frozen=True)
class AffineMsgSample:
    """A validated AffineTransform, with the fields of formation_core.maneuver.AffineSample."""

    step: int
    t: float
    tau: float
    speed_scale: float
    A: np.ndarray
    b: np.ndarray
    dA: np.ndarray
    db: np.ndarray
    ddA: np.ndarray
    ddb: np.ndarray


def affine_to_msg(
    msg: AffineTransform, *, step: int, t: float, tau: float, speed_scale: float, sample
) -> AffineTransform:
    """Fill ``msg`` from an AffineSample (A, b, dA, db, ddA, ddb)."""
    d = int(np.asarray(sample.b).shape[0])
    msg.header.stamp = to_time(t)
    msg.header.frame_id = "map"
    msg.step = int(step)
    msg.dimension = d
    msg.a = np.asarray(sample.A, dtype=float).ravel().tolist()
    msg.b = np.asarray(sample.b, dtype=float).tolist()
    msg.a_dot = np.asarray(sample.dA, dtype=float).ravel().tolist()
    msg.b_dot = np.asarray(sample.db, dtype=float).tolist()
    msg.a_ddot = np.asarray(sample.ddA, dtype=float).ravel().tolist()
    msg.b_ddot = np.asarray(sample.ddb, dtype=float).tolist()
    msg.maneuver_time = float(tau)
    msg.speed_scale = float(speed_scale)
    return msg


def affine_from_msg(msg: AffineTransform, dim: int) -> AffineMsgSample:
    if msg.dimension != dim:
        raise BadMessage("dimension", f"must be {dim}, got {msg.dimension}")
    d2 = dim * dim
    A = _array("a", msg.a, d2, MAX_ABS_POSITION).reshape(dim, dim)
    if abs(np.linalg.det(A)) < 1e-12:
        raise BadMessage("a", "A is singular: it would collapse the formation")
    tau, scale = _clock(msg.maneuver_time, msg.speed_scale)
    return AffineMsgSample(
        step=int(msg.step),
        t=_stamp(msg.header.stamp),
        tau=tau,
        speed_scale=scale,
        A=A,
        b=_array("b", msg.b, dim, MAX_ABS_POSITION),
        dA=_array("a_dot", msg.a_dot, d2, MAX_ABS_VELOCITY).reshape(dim, dim),
        db=_array("b_dot", msg.b_dot, dim, MAX_ABS_VELOCITY),
        ddA=_array("a_ddot", msg.a_ddot, d2, MAX_ABS_ACCELERATION).reshape(dim, dim),
        ddb=_array("b_ddot", msg.b_ddot, dim, MAX_ABS_ACCELERATION),
    )


def keyframes_from_msgs(frames: Sequence[AffineKeyframe], dim: int, offset: float = 0.0) -> list:
    """SetManeuver request keyframes -> formation_core.maneuver.Keyframe list (validated)."""
    from formation_core.maneuver import Keyframe

    out = []
    for k, frame in enumerate(frames):
        t = float(frame.t)
        if not math.isfinite(t):
            raise BadMessage(f"keyframes[{k}].t", f"must be finite, got {t}")
        A = _array(f"keyframes[{k}].a", frame.a, dim * dim, MAX_ABS_POSITION).reshape(dim, dim)
        b = _array(f"keyframes[{k}].b", frame.b, dim, MAX_ABS_POSITION)
        out.append(Keyframe(t=t + offset, A=A, b=b))
    return out


# ----------------------------------------------------------------------------- virtual leader


def virtual_leader_to_msg(msg: VirtualLeaderState, *, step: int, sample) -> VirtualLeaderState:
    """Fill ``msg`` from a formation_core.virtual_leader.VirtualLeaderSample."""
    msg.header.stamp = to_time(sample.t)
    msg.header.frame_id = "map"
    msg.step = int(step)
    _set_vec(msg.position, sample.p)
    _set_vec(msg.velocity, sample.v)
    _set_vec(msg.acceleration, sample.a)
    msg.speed_scale = float(sample.speed_scale)
    msg.maneuver_time = float(sample.tau)
    msg.max_apf_force = float(sample.max_force)
    return msg


@dataclass(frozen=True)
class VirtualLeaderMsgSample:
    step: int
    t: float
    tau: float
    speed_scale: float
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    agents: tuple[int, ...] = ()  # the agents the virtual leader counted at this step


def virtual_leader_from_msg(msg: VirtualLeaderState, dim: int, max_id: int | None = None) -> VirtualLeaderMsgSample:
    """Validate a virtual-leader sample; ``agents`` must hold distinct ids in 1..max_id (nodes read it as is)."""
    tau, scale = _clock(msg.maneuver_time, msg.speed_scale)
    agents = [int(a) for a in msg.agents]
    if len(set(agents)) != len(agents) or any(a < 1 or (max_id is not None and a > max_id) for a in agents):
        raise BadMessage("agents", f"must be distinct agent ids in 1..{max_id or 'N'}, got {agents}")
    return VirtualLeaderMsgSample(
        step=int(msg.step),
        t=_stamp(msg.header.stamp),
        tau=tau,
        speed_scale=scale,
        p=_check("position", _vec(msg.position, dim), MAX_ABS_POSITION),
        v=_check("velocity", _vec(msg.velocity, dim), MAX_ABS_VELOCITY),
        a=_check("acceleration", _vec(msg.acceleration, dim), MAX_ABS_ACCELERATION),
        agents=tuple(agents),
    )


# ----------------------------------------------------------------------------- obstacles


def _window(value: float | None, default: float) -> float:
    return default if value is None else float(value)


def obstacle_to_msg(obstacle, t: float | None = None) -> Obstacle:
    """formation_core obstacle -> formation_msgs/Obstacle (active evaluated at ``t`` if given)."""
    msg = Obstacle()
    msg.id = obstacle.id
    if isinstance(obstacle, Circle):
        msg.shape = Obstacle.SHAPE_CIRCLE
        msg.geometry = [float(obstacle.center[0]), float(obstacle.center[1]), float(obstacle.radius)]
    elif isinstance(obstacle, Rectangle):
        msg.shape = Obstacle.SHAPE_RECTANGLE
        msg.geometry = [float(obstacle.x), float(obstacle.y), float(obstacle.width), float(obstacle.height)]
    elif isinstance(obstacle, Polygon):
        msg.shape = Obstacle.SHAPE_POLYGON
        msg.geometry = [float(c) for vertex in obstacle.vertices for c in vertex]
    else:
        raise TypeError(f"unknown obstacle type {type(obstacle).__name__}")
    msg.appear_at = _window(obstacle.appear_at, -math.inf)
    msg.vanish_at = _window(obstacle.vanish_at, math.inf)
    msg.active = True if t is None else bool(obstacle.active(t))
    return msg


def obstacle_from_msg(msg: Obstacle, where: str = "obstacle"):
    """formation_msgs/Obstacle -> formation_core obstacle; BadMessage naming the field."""
    geometry = np.asarray(msg.geometry, dtype=float)
    if not np.all(np.isfinite(geometry)) or np.any(np.abs(geometry) > MAX_ABS_POSITION):
        raise BadMessage(f"{where}.geometry", f"must be finite and below {MAX_ABS_POSITION:g}")
    appear = None if msg.appear_at == -math.inf else float(msg.appear_at)
    vanish = None if msg.vanish_at == math.inf else float(msg.vanish_at)
    for name, value in (("appear_at", appear), ("vanish_at", vanish)):
        if value is not None and not math.isfinite(value):
            raise BadMessage(f"{where}.{name}", f"must be finite, -inf (appear) or +inf (vanish), got {value}")
    if appear is not None and vanish is not None and vanish <= appear:
        raise BadMessage(f"{where}.vanish_at", f"must be > appear_at = {appear}, got {vanish} (empty activity window)")
    geometry = [float(g) for g in geometry]
    common = {"id": msg.id, "appear_at": appear, "vanish_at": vanish}
    try:
        if msg.shape == Obstacle.SHAPE_CIRCLE:
            if len(geometry) != 3:
                raise BadMessage(f"{where}.geometry", f"a circle needs [cx, cy, r], got {len(geometry)} values")
            return Circle(center=(geometry[0], geometry[1]), radius=geometry[2], **common)
        if msg.shape == Obstacle.SHAPE_RECTANGLE:
            if len(geometry) != 4:
                raise BadMessage(f"{where}.geometry", f"a rectangle needs [x, y, w, h], got {len(geometry)} values")
            return Rectangle(x=geometry[0], y=geometry[1], width=geometry[2], height=geometry[3], **common)
        if msg.shape == Obstacle.SHAPE_POLYGON:
            if len(geometry) > 2 * MAX_POLYGON_VERTICES:
                raise BadMessage(
                    f"{where}.geometry", f"at most {MAX_POLYGON_VERTICES} vertices, got {len(geometry)} values"
                )
            if len(geometry) < 6 or len(geometry) % 2:
                raise BadMessage(f"{where}.geometry", f"a polygon needs >= 3 (x, y) pairs, got {len(geometry)} values")
            return Polygon(vertices=tuple(zip(geometry[0::2], geometry[1::2], strict=True)), **common)
    except FormationError as exc:
        raise BadMessage(f"{where}.geometry", str(exc)) from None
    raise BadMessage(f"{where}.shape", f"unknown shape {msg.shape}")


def obstacles_to_msg(msg: ObstacleArray, obstacles: Sequence, t: float) -> ObstacleArray:
    msg.header.stamp = to_time(t)
    msg.header.frame_id = "map"
    msg.obstacles = [obstacle_to_msg(o, t) for o in obstacles]
    return msg


def obstacles_from_msg(msg: ObstacleArray) -> list:
    """All obstacles of the array; BadMessage also for a repeated non-empty id (ObstacleField refuses those)."""
    out, first = [], {}
    for k, o in enumerate(msg.obstacles):
        if o.id and o.id in first:
            raise BadMessage(f"obstacles[{k}].id", f"duplicate id {o.id!r} (also obstacles[{first[o.id]}])")
        first.setdefault(o.id, k)
        out.append(obstacle_from_msg(o, f"obstacles[{k}]"))
    return out


# ----------------------------------------------------------------------------- nominal formation


@dataclass(frozen=True)
class NominalPlan:
    """A validated NominalFormation, with 0-based indices as formation_core uses them."""

    scenario: str
    method: str
    agent_ids: list[int]
    nominal: np.ndarray
    edges: list[tuple[int, int]]
    leaders: list[int]
    stress: np.ndarray
    agent_radius: float
    tracking_tolerance: float
    dt: float

    def row_of(self, agent_id: int) -> int:
        return self.agent_ids.index(agent_id)


def nominal_to_msg(
    msg: NominalFormation,
    *,
    scenario: str,
    method: str,
    agent_ids: Sequence[int],
    nominal: np.ndarray,
    edges: Sequence[tuple[int, int]],
    leaders: Sequence[int],
    stress: np.ndarray,
    agent_radius: float,
    tracking_tolerance: float,
    dt: float,
    t: float,
) -> NominalFormation:
    """``edges`` and ``leaders`` are 0-based rows; they are written as 1-based agent ids."""
    ids = [int(i) for i in agent_ids]
    msg.header.stamp = to_time(t)
    msg.header.frame_id = "map"
    msg.scenario = scenario
    msg.method = method
    msg.dimension = int(nominal.shape[1])
    msg.agent_ids = ids
    msg.nominal = np.asarray(nominal, dtype=float).ravel().tolist()
    msg.edges = [ids[k] for edge in edges for k in edge]
    msg.leaders = [ids[k] for k in leaders]
    msg.stress = np.asarray(stress, dtype=float).ravel().tolist()
    msg.agent_radius = float(agent_radius)
    msg.tracking_tolerance = float(tracking_tolerance)
    msg.dt = float(dt)
    return msg


def nominal_from_msg(msg: NominalFormation) -> NominalPlan:
    ids = [int(i) for i in msg.agent_ids]
    n, d = len(ids), int(msg.dimension)
    if d not in (2, 3):
        raise BadMessage("dimension", f"must be 2 or 3, got {d}")
    if n < d + 1 or len(set(ids)) != n:
        raise BadMessage("agent_ids", f"need >= {d + 1} distinct ids, got {ids}")
    row = {agent: k for k, agent in enumerate(ids)}
    nominal = _array("nominal", msg.nominal, n * d, MAX_ABS_POSITION).reshape(n, d)
    stress = _array("stress", msg.stress, n * n).reshape(n, n)
    if len(msg.edges) % 2:
        raise BadMessage("edges", "must hold pairs of ids")
    try:
        edges = [(row[int(msg.edges[k])], row[int(msg.edges[k + 1])]) for k in range(0, len(msg.edges), 2)]
        leaders = [row[int(i)] for i in msg.leaders]
    except KeyError as exc:
        raise BadMessage("edges/leaders", f"id {exc.args[0]} is not in agent_ids") from None
    return NominalPlan(
        scenario=msg.scenario,
        method=msg.method,
        agent_ids=ids,
        nominal=nominal,
        edges=edges,
        leaders=leaders,
        stress=stress,
        agent_radius=float(msg.agent_radius),
        tracking_tolerance=float(msg.tracking_tolerance),
        dt=float(msg.dt),
    )
