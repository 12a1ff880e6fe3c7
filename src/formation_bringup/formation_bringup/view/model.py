"""The swarm as the view sees it: decoded formation messages grouped into one frame per step.

A :class:`SwarmModel` is fed ``(topic, raw CDR bytes)`` pairs -- from the live ROS graph or
from a bag, the same way -- and decodes the few types it draws with the generated rclpy
classes (``rclpy.serialization.deserialize_message``) and the validating converters of
``formation_ros.convert``; the agent states, most of the traffic, are read straight from their
CDR bytes (:mod:`.cdr`, the same validation). It emits the :class:`Frame` of step k once the affine planner's
``AffineTransform``, the virtual leader's sample and every agent's state of step k have
arrived (in lockstep they all come; messages of different publishers may arrive in any
order), or, failing that (a lost agent), when ``lost_after`` seconds of later steps have
arrived; in real time, where every agent counts its own steps, when the next step's
transform arrives. An agent without its step's state is drawn at its newest state.

The target of agent i (its place in the formation) is the affine image of its nominal
position, p_i*(t) = A(t) r_i + b(t) (eq. 22 of *Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System*, Appl. Sci. 2024, DOI 10.3390/app14062292).
"""

from __future__ import annotations

import math
import re
from collections import deque
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from formation_ros import names

AGENT_STATE_TOPIC = re.compile(r"^/uav(\d+)/state$")
#: types the model decodes (the others are only re-served)
DECODED_TOPICS = {
    names.NOMINAL: "formation_msgs/msg/NominalFormation",
    names.OBSTACLES: "formation_msgs/msg/ObstacleArray",
    names.VIRTUAL_LEADER: "formation_msgs/msg/VirtualLeaderState",
    names.AFFINE: "formation_msgs/msg/AffineTransform",
    names.AGENT_STATES: "formation_msgs/msg/AgentStateArray",
}

ROLE_NAMES = {0: "leader", 1: "follower"}
MAX_TRAIL_POINTS = 20  # per aircraft: a longer trail is sampled more sparsely (the scene's cost is per point)
STATUS_NAMES = {0: "OK", 1: "DEGRADED", 2: "CRASHED"}


@dataclass(frozen=True)
class AgentView:
    """One aircraft in a frame."""

    agent_id: int
    role: str  # leader / follower / promoted (a follower made leader after a leader was lost)
    status: str  # OK / DEGRADED / CRASHED / lost (no state for `lost_after` seconds of flight time)
    step: int  # the step of the state drawn (== the frame's step unless it is late or lost)
    t: float
    p: np.ndarray  # (3,) [m], z = 0 for planar scenarios
    v: np.ndarray  # (3,) [m/s]
    target: np.ndarray | None  # (3,) p_i* = A r_i + b [m]
    trail: list[np.ndarray]  # positions over the last trail_seconds (<= MAX_TRAIL_POINTS + 1), oldest first, p last


@dataclass(frozen=True)
class Frame:
    """Everything the scene and the metrics need at one control step."""

    step: int
    t: float
    agents: list[AgentView]
    vl_p: np.ndarray | None
    vl_v: np.ndarray | None
    edges: list[tuple[int, int]]
    obstacles: list  # formation_core obstacles, active at t
    agent_radius: float
    tracking_tolerance: float


@cache
def _codec() -> tuple:
    """The CDR reader of agent states, rclpy's deserializer, the converters and the message
    classes (imported once, on first use: importing this module needs no rclpy)."""
    from rclpy.serialization import deserialize_message

    from formation_bringup.view.cdr import agent_state_sample
    from formation_msgs.msg import (
        AffineTransform,
        AgentState,
        AgentStateArray,
        NominalFormation,
        ObstacleArray,
        VirtualLeaderState,
    )
    from formation_ros import convert

    return (
        agent_state_sample,
        deserialize_message,
        convert,
        AffineTransform,
        AgentState,
        AgentStateArray,
        NominalFormation,
        ObstacleArray,
        VirtualLeaderState,
    )


def _vec3(values) -> np.ndarray:
    out = np.zeros(3)
    arr = np.asarray(values, dtype=float).ravel()[:3]
    out[: arr.size] = arr
    return out


#: Lockstep: how many steps a frame waits for its states at most (the stream topics' transient-local
#: history, formation_ros.qos.STREAM: a state not in it never arrives).
LOCKSTEP_WAIT_STEPS = 100


@dataclass
class SwarmModel:
    """Accumulates decoded messages and turns each step into a :class:`Frame`."""

    trail_seconds: float = 5.0
    lost_after: float = 1.0
    plan: object | None = None
    obstacles: dict[str, object] = field(default_factory=dict)
    latest: dict[int, object] = field(default_factory=dict)  # agent id -> newest AgentSample
    by_step: dict[int, dict[int, object]] = field(default_factory=dict)  # step -> id -> sample
    trails: dict[int, deque] = field(default_factory=dict)
    vl: dict[int, object] = field(default_factory=dict)
    last_frame_step: int = -1
    early: list[tuple[str, bytes]] = field(default_factory=list)  # states / steps heard before the plan
    pending: list = field(default_factory=list)  # AffineMsgSamples waiting for their step's states
    lockstep: bool = False
    bad_messages: int = 0
    last_error: str = ""

    # ------------------------------------------------------------------ decoding
    def wants(self, topic: str) -> bool:
        return topic in DECODED_TOPICS or topic == names.CLOCK or AGENT_STATE_TOPIC.match(topic) is not None

    def ingest(self, topic: str, raw: bytes) -> list[Frame]:
        """Decode one message; returns the frames it completes (usually none or one). A malformed
        message is counted (``bad_messages``, ``last_error``) and ignored."""
        from formation_ros.convert import BadMessage

        if not self.wants(topic):
            return []
        try:
            self._ingest(topic, raw)
        except (BadMessage, ValueError, TypeError, AttributeError) as exc:
            self.bad_messages += 1
            self.last_error = f"{topic}: {exc}"
            return []
        except Exception as exc:  # rclpy raises a bare RuntimeError-like error on bad CDR
            self.bad_messages += 1
            self.last_error = f"{topic}: undecodable CDR ({type(exc).__name__}: {exc})"
            return []
        return self._ready_frames()

    def _expected(self, t: float) -> list[int]:
        """The agents a frame at time t waits for: every agent of the plan that is neither crashed
        nor lost (silent for ``lost_after`` seconds of flight time); never heard of counts."""
        out = []
        for aid in self.plan.agent_ids:
            sample = self.latest.get(aid)
            if sample is None or (not sample.crashed and t - sample.t <= self.lost_after):
                out.append(aid)
        return out

    def _ready_frames(self) -> list[Frame]:
        """Lockstep (``/clock`` seen): a frame waits for the states of its step of every agent the
        virtual leader counted at that step (it published the step once it had them all), for up to
        ``LOCKSTEP_WAIT_STEPS`` steps: the topics' histories reach a late subscriber in any order
        across topics. Real time (agents count their own steps): until the next transform."""
        frames = []
        depth = LOCKSTEP_WAIT_STEPS if self.lockstep else 2
        while self.pending:
            affine = self.pending[0]
            states = self.by_step.get(affine.step, {})
            vl = self.vl.get(affine.step)
            wanted = vl.agents if self.lockstep and vl is not None and vl.agents else self._expected(affine.t)
            complete = vl is not None and all(aid in states for aid in wanted)
            if not complete and len(self.pending) < depth:
                break
            self.pending.pop(0)
            frames.append(self._frame(affine))
        return frames

    def _ingest(self, topic: str, raw: bytes) -> None:
        agent_state_sample, deserialize_message, convert, AffineTransform, AgentState, AgentStateArray = _codec()[:6]
        NominalFormation, ObstacleArray, VirtualLeaderState = _codec()[6:]
        if topic == names.CLOCK:  # only lockstep runs publish it
            self.lockstep = True
            return
        if topic == names.NOMINAL:
            plan = convert.nominal_from_msg(deserialize_message(raw, NominalFormation))
            if self.plan is None:
                self.plan = plan
                early, self.early = self.early, []
                for early_topic, early_raw in early:
                    self._ingest(early_topic, early_raw)
            return
        if topic == names.OBSTACLES:
            for o in convert.obstacles_from_msg(deserialize_message(raw, ObstacleArray)):
                self.obstacles[o.id] = o
            return
        if self.plan is None:  # nothing can be placed before the plan: keep it until the plan comes
            if len(self.early) < 10_000:
                self.early.append((topic, raw))
            return
        dim = self.plan.nominal.shape[1]
        max_id = max(self.plan.agent_ids)
        if topic == names.AGENT_STATES:
            for state in deserialize_message(raw, AgentStateArray).states:
                self._add_state(convert.agent_state_from_msg(state, dim, max_id))
            return
        if AGENT_STATE_TOPIC.match(topic):  # the hot path: read from the CDR bytes (view.cdr)
            sample = agent_state_sample(raw, dim, max_id)
            if sample is None:  # not little-endian plain CDR: rclpy decodes it
                sample = convert.agent_state_from_msg(deserialize_message(raw, AgentState), dim, max_id)
            self._add_state(sample)
            return
        if topic == names.VIRTUAL_LEADER:
            sample = convert.virtual_leader_from_msg(deserialize_message(raw, VirtualLeaderState), dim)
            self.vl[sample.step] = sample
            return
        if topic == names.AFFINE:
            sample = convert.affine_from_msg(deserialize_message(raw, AffineTransform), dim)
            if sample.step <= self.last_frame_step:
                return
            self.last_frame_step = sample.step
            self.pending.append(sample)

    def _add_state(self, sample) -> None:
        self.latest[sample.agent_id] = sample
        self.by_step.setdefault(sample.step, {}).setdefault(sample.agent_id, sample)  # the first, as FlightLog

    # ------------------------------------------------------------------ frames
    def _frame(self, affine) -> Frame:
        plan = self.plan
        k, t = affine.step, affine.t
        for old in [s for s in self.by_step if s < k - 50]:
            del self.by_step[old]
        for old in [s for s in self.vl if s < k - 50]:
            del self.vl[old]
        at_k = self.by_step.get(k, {})
        leaders = set(plan.leaders)
        dt = plan.dt if plan.dt > 0 else 0.1
        steps = max(2, round(self.trail_seconds / dt))
        stride = max(1, math.ceil(steps / MAX_TRAIL_POINTS))  # a trail point every `stride` steps
        trail_len = max(2, math.ceil(steps / stride))
        agents = []
        for row, agent_id in enumerate(plan.agent_ids):
            sample = at_k.get(agent_id) or self.latest.get(agent_id)
            if sample is None:
                continue
            p, v = _vec3(sample.p), _vec3(sample.v)
            target = _vec3(plan.nominal[row] @ affine.A.T + affine.b)
            role = ROLE_NAMES.get(sample.role, str(sample.role))
            if role == "leader" and agent_id not in leaders:
                role = "promoted"
            status = STATUS_NAMES.get(sample.status, str(sample.status))
            if t - sample.t > self.lost_after and status != "CRASHED":
                status = "lost"
            trail = self.trails.setdefault(agent_id, deque(maxlen=trail_len))
            if trail.maxlen != trail_len:
                trail = self.trails[agent_id] = deque(trail, maxlen=trail_len)
            if k % stride == 0 and (not trail or not np.array_equal(trail[-1], p)):
                trail.append(p)
            points = list(trail) if trail and np.array_equal(trail[-1], p) else [*trail, p]
            agents.append(AgentView(agent_id, role, status, sample.step, sample.t, p, v, target, points))
        vl = self.vl.get(k)
        active = [o for o in self.obstacles.values() if o.active(t)]
        return Frame(
            step=k,
            t=t,
            agents=agents,
            vl_p=None if vl is None else _vec3(vl.p),
            vl_v=None if vl is None else _vec3(vl.v),
            edges=list(plan.edges),
            obstacles=active,
            agent_radius=float(plan.agent_radius),
            tracking_tolerance=float(plan.tracking_tolerance) if math.isfinite(plan.tracking_tolerance) else 10.0,
        )
