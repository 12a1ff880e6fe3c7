"""A :class:`~formation_bringup.view.model.Frame` as a Foxglove 3-D scene.

Everything is in frame ``map`` (the world frame of every formation message; z = 0 for the planar
scenarios). One ``foxglove.SceneUpdate`` per frame replaces these entities:

* ``uav<i>``: an arrow along the velocity (the heading), a translucent sphere of the agent's
  collision radius (the safety radius), a label ``uav<i> <role> <status>``; the colour is the
  role's (leader blue, follower green, promoted orange) unless the status says otherwise
  (DEGRADED amber, CRASHED red, lost grey);
* ``targets``: a small sphere at each agent's affine target p_i* = A r_i + b and a line from the
  aircraft to it (its place in the formation);
* ``trails``: each aircraft's positions over the last seconds;
* ``graph``: the formation graph's edges between the aircraft;
* ``virtual_leader``: a magenta cube and velocity arrow;
* ``obstacle/<id>``: every obstacle active at the frame's time (a cylinder for a circle, a box for
  a rectangle, an outline for a polygon); a sudden obstacle appears in the first frame at or
  after its ``appear_at`` and is deleted in the first frame at or after ``vanish_at``.

``foxglove.FrameTransforms`` gives each aircraft its frame ``uav<i>`` (position and heading in
``map``), so the 3-D panel can follow one.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CubePrimitive,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector3,
)

from formation_bringup.view.model import AgentView, Frame

FRAME_ID = "map"
ROLE_COLOURS = {"leader": (0.2, 0.45, 1.0), "follower": (0.2, 0.8, 0.3), "promoted": (1.0, 0.55, 0.1)}
STATUS_COLOURS = {"DEGRADED": (1.0, 0.8, 0.0), "CRASHED": (0.9, 0.1, 0.1), "lost": (0.55, 0.55, 0.55)}


def colour_of(agent: AgentView) -> tuple[float, float, float]:
    """The aircraft's colour: its status's if not OK, else its role's."""
    return STATUS_COLOURS.get(agent.status, ROLE_COLOURS.get(agent.role, (1.0, 1.0, 1.0)))


@cache
def _c(rgb: tuple[float, float, float], a: float = 1.0) -> Color:
    """The colour (one object per colour: the primitives copy it)."""
    return Color(r=rgb[0], g=rgb[1], b=rgb[2], a=a)


def _p(v: np.ndarray) -> Point3:
    return Point3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _yaw_quaternion(v: np.ndarray) -> Quaternion:
    yaw = math.atan2(float(v[1]), float(v[0])) if float(np.hypot(v[0], v[1])) > 1e-9 else 0.0
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _pose(p: np.ndarray, v: np.ndarray | None = None) -> Pose:
    q = _yaw_quaternion(v) if v is not None else Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
    return Pose(position=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])), orientation=q)


def timestamp(t: float) -> Timestamp:
    sec = math.floor(t)
    return Timestamp(sec=int(sec), nsec=round((t - sec) * 1e9) % 1_000_000_000)


class SceneBuilder:
    """Builds the SceneUpdate of each frame; remembers which obstacles are shown to delete them."""

    def __init__(self, arrow_length: float = 6.0) -> None:
        self.arrow_length = arrow_length
        self.shown_obstacles: set[str] = set()

    def reset(self) -> None:
        self.shown_obstacles.clear()

    def update(self, frame: Frame) -> SceneUpdate:
        stamp = timestamp(frame.t)
        entities = [self._aircraft(a, frame, stamp) for a in frame.agents]
        entities.append(self._targets(frame, stamp))
        entities.append(self._trails(frame, stamp))
        entities.append(self._graph(frame, stamp))
        if frame.vl_p is not None:
            entities.append(self._virtual_leader(frame, stamp))
        active = set()
        for o in frame.obstacles:
            active.add(o.id)
            entities.append(self._obstacle(o, stamp))
        deletions = [
            SceneEntityDeletion(timestamp=stamp, type=SceneEntityDeletionType.MatchingId, id=f"obstacle/{oid}")
            for oid in sorted(self.shown_obstacles - active)
        ]
        self.shown_obstacles = active
        return SceneUpdate(deletions=deletions, entities=entities)

    def transforms(self, frame: Frame) -> FrameTransforms:
        stamp = timestamp(frame.t)
        return FrameTransforms(
            transforms=[
                FrameTransform(
                    timestamp=stamp,
                    parent_frame_id=FRAME_ID,
                    child_frame_id=f"uav{a.agent_id}",
                    translation=Vector3(x=float(a.p[0]), y=float(a.p[1]), z=float(a.p[2])),
                    rotation=_yaw_quaternion(a.v),
                )
                for a in frame.agents
            ]
        )

    # ------------------------------------------------------------------ entities
    def _entity(self, eid: str, stamp: Timestamp, **primitives) -> SceneEntity:
        return SceneEntity(timestamp=stamp, frame_id=FRAME_ID, id=eid, **primitives)

    def _aircraft(self, a: AgentView, frame: Frame, stamp: Timestamp) -> SceneEntity:
        rgb = colour_of(a)
        r = max(frame.agent_radius, 0.1)
        label = f"uav{a.agent_id} {a.role}" + ("" if a.status == "OK" else f" {a.status}")
        top = a.p + np.array([0.0, 0.0, 2.0 * r + 1.0])
        return self._entity(
            f"uav{a.agent_id}",
            stamp,
            arrows=[
                ArrowPrimitive(
                    pose=_pose(a.p, a.v),
                    shaft_length=0.6 * self.arrow_length,
                    shaft_diameter=0.6,
                    head_length=0.4 * self.arrow_length,
                    head_diameter=1.6,
                    color=_c(rgb),
                )
            ],
            spheres=[SpherePrimitive(pose=_pose(a.p), size=Vector3(x=2 * r, y=2 * r, z=2 * r), color=_c(rgb, 0.3))],
            texts=[
                TextPrimitive(
                    pose=_pose(top), billboard=True, font_size=14.0, scale_invariant=True, color=_c(rgb), text=label
                )
            ],
        )

    def _targets(self, frame: Frame, stamp: Timestamp) -> SceneEntity:
        d = 0.8
        spheres, points = [], []
        for a in frame.agents:
            if a.target is None:
                continue
            spheres.append(
                SpherePrimitive(pose=_pose(a.target), size=Vector3(x=d, y=d, z=d), color=_c(colour_of(a), 0.8))
            )
            points += [_p(a.p), _p(a.target)]
        lines = (
            [
                LinePrimitive(
                    type=LinePrimitiveLineType.LineList,
                    thickness=1.5,
                    scale_invariant=True,
                    points=points,
                    color=_c((0.8, 0.8, 0.8), 0.6),
                )
            ]
            if points
            else []
        )
        return self._entity("targets", stamp, spheres=spheres, lines=lines)

    def _trails(self, frame: Frame, stamp: Timestamp) -> SceneEntity:
        lines = [
            LinePrimitive(
                type=LinePrimitiveLineType.LineStrip,
                thickness=2.0,
                scale_invariant=True,
                points=[_p(q) for q in a.trail],
                color=_c(colour_of(a), 0.7),
            )
            for a in frame.agents
            if len(a.trail) >= 2
        ]
        return self._entity("trails", stamp, lines=lines)

    def _graph(self, frame: Frame, stamp: Timestamp) -> SceneEntity:
        where = {a.agent_id: a.p for a in frame.agents}
        points = []
        for i, j in frame.edges:
            if i in where and j in where:
                points += [_p(where[i]), _p(where[j])]
        lines = (
            [
                LinePrimitive(
                    type=LinePrimitiveLineType.LineList,
                    thickness=1.0,
                    scale_invariant=True,
                    points=points,
                    color=_c((0.6, 0.6, 1.0), 0.5),
                )
            ]
            if points
            else []
        )
        return self._entity("graph", stamp, lines=lines)

    def _virtual_leader(self, frame: Frame, stamp: Timestamp) -> SceneEntity:
        rgb = (0.9, 0.2, 0.9)
        arrows = []
        if frame.vl_v is not None:
            arrows.append(
                ArrowPrimitive(
                    pose=_pose(frame.vl_p, frame.vl_v),
                    shaft_length=0.6 * self.arrow_length,
                    shaft_diameter=0.4,
                    head_length=0.4 * self.arrow_length,
                    head_diameter=1.2,
                    color=_c(rgb),
                )
            )
        return self._entity(
            "virtual_leader",
            stamp,
            arrows=arrows,
            cubes=[CubePrimitive(pose=_pose(frame.vl_p), size=Vector3(x=1.5, y=1.5, z=1.5), color=_c(rgb, 0.9))],
        )

    def _obstacle(self, o, stamp: Timestamp) -> SceneEntity:
        from formation_core.obstacles import Circle, Rectangle

        rgb, height = (0.9, 0.3, 0.2), 4.0
        eid = f"obstacle/{o.id}"
        if isinstance(o, Circle):
            c = np.array([o.center[0], o.center[1], 0.0])
            size = Vector3(x=2 * o.radius, y=2 * o.radius, z=height)
            return self._entity(
                eid,
                stamp,
                cylinders=[
                    CylinderPrimitive(pose=_pose(c), size=size, bottom_scale=1.0, top_scale=1.0, color=_c(rgb, 0.6))
                ],
            )
        if isinstance(o, Rectangle):
            c = np.array([o.x + o.width / 2, o.y + o.height / 2, 0.0])
            return self._entity(
                eid,
                stamp,
                cubes=[CubePrimitive(pose=_pose(c), size=Vector3(x=o.width, y=o.height, z=height), color=_c(rgb, 0.6))],
            )
        outline = [Point3(x=float(x), y=float(y), z=0.0) for x, y in np.asarray(o.as_polygon())[:, :2]]
        return self._entity(
            eid,
            stamp,
            lines=[
                LinePrimitive(
                    type=LinePrimitiveLineType.LineLoop,
                    thickness=3.0,
                    scale_invariant=True,
                    points=outline,
                    color=_c(rgb),
                )
            ],
        )
