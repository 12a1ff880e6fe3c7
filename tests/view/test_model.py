"""The view's model and scene without a swarm: messages serialized by the stack's own converters,
fed in the orders DDS may deliver them."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

pytestmark = pytest.mark.ros

NOMINAL = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])


def _raw(msg) -> bytes:
    from rclpy.serialization import serialize_message

    return serialize_message(msg)


def _plan() -> bytes:
    from formation_ros.convert import nominal_to_msg

    from formation_msgs.msg import NominalFormation

    return _raw(
        nominal_to_msg(
            NominalFormation(),
            scenario="s",
            method="proposed",
            agent_ids=[1, 2, 3],
            nominal=NOMINAL,
            edges=[(0, 1), (1, 2)],
            leaders=[0, 1],
            stress=np.eye(3),
            agent_radius=1.0,
            tracking_tolerance=2.0,
            dt=0.1,
            t=0.0,
        )
    )


def _state(i: int, k: int, p, role: int = 1, status: int = 0) -> bytes:
    from formation_ros.convert import agent_state_to_msg

    from formation_msgs.msg import AgentState

    return _raw(
        agent_state_to_msg(
            AgentState(),
            agent_id=i,
            role=role,
            status=status,
            step=k,
            t=0.1 * k,
            p=np.array(p, float),
            v=np.array([10.0, 0.0]),
            a=np.zeros(2),
            apf_force=0.0,
        )
    )


def _affine(k: int, b) -> bytes:
    from formation_ros.convert import affine_to_msg

    from formation_msgs.msg import AffineTransform

    sample = SimpleNamespace(
        A=2 * np.eye(2),
        b=np.array(b, float),
        dA=np.zeros((2, 2)),
        db=np.zeros(2),
        ddA=np.zeros((2, 2)),
        ddb=np.zeros(2),
    )
    return _raw(affine_to_msg(AffineTransform(), step=k, t=0.1 * k, tau=0.1 * k, speed_scale=1.0, sample=sample))


def _vl(k: int) -> bytes:
    from formation_ros.convert import virtual_leader_to_msg

    from formation_msgs.msg import VirtualLeaderState

    sample = SimpleNamespace(
        t=0.1 * k,
        p=np.array([float(k), 0.0]),
        v=np.array([10.0, 0.0]),
        a=np.zeros(2),
        speed_scale=1.0,
        tau=0.1 * k,
        max_force=0.0,
    )
    return _raw(virtual_leader_to_msg(VirtualLeaderState(), step=k, sample=sample))


def test_a_frame_waits_for_its_steps_states_in_any_order():
    from formation_bringup.view.model import SwarmModel

    model = SwarmModel()
    # the plan arrives after a state (buffered), the /clock marks lockstep
    assert model.ingest("/uav1/state", _state(1, 0, [2.0, 0.0], role=0)) == []
    assert model.ingest("/clock", b"\x00\x01\x00\x00" + bytes(8)) == []
    assert model.ingest("/formation/nominal", _plan()) == []
    assert model.ingest("/formation/affine", _affine(0, [5.0, 0.0])) == []  # before agents 2, 3 and the VL
    assert model.ingest("/uav2/state", _state(2, 0, [0.0, 2.5], role=0)) == []
    assert model.ingest("/formation/virtual_leader", _vl(0)) == []
    (frame,) = model.ingest("/uav3/state", _state(3, 0, [-2.0, 0.0], status=1))
    assert frame.step == 0 and [a.agent_id for a in frame.agents] == [1, 2, 3]
    by_id = {a.agent_id: a for a in frame.agents}
    np.testing.assert_allclose(by_id[2].p[:2], [0.0, 2.5])
    np.testing.assert_allclose(by_id[2].target[:2], 2 * NOMINAL[1] + [5.0, 0.0])  # p* = A r + b
    assert (by_id[1].role, by_id[3].status) == ("leader", "DEGRADED")
    # a malformed message is counted, not raised
    assert model.ingest("/uav3/state", b"\x00\x01\x00\x00garbage") == []
    assert model.bad_messages == 1 and "/uav3/state" in model.last_error


def test_scene_metrics_and_a_sudden_obstacle():
    from formation_bringup.view.metrics import MetricsAccumulator
    from formation_bringup.view.model import SwarmModel
    from formation_bringup.view.scene import SceneBuilder

    from formation_msgs.msg import Obstacle, ObstacleArray

    model, scene, metrics = SwarmModel(), SceneBuilder(), MetricsAccumulator()
    model.ingest("/formation/nominal", _plan())
    sudden = Obstacle(
        id="sudden",
        shape=Obstacle.SHAPE_CIRCLE,
        geometry=[50.0, 0.0, 3.0],
        active=False,
        appear_at=0.15,
        vanish_at=0.25,
    )
    model.ingest("/formation/obstacles", _raw(ObstacleArray(obstacles=[sudden])))
    shown, frames = [], []
    for k in range(4):
        for i, row in enumerate(NOMINAL, start=1):
            frames += model.ingest(f"/uav{i}/state", _state(i, k, 2 * row + [k, 0.0], role=1 if i == 2 else 0))
        frames += model.ingest("/formation/virtual_leader", _vl(k))
        frames += model.ingest("/formation/affine", _affine(k, [k, 0.0]))
    for frame in frames:
        ids = {e.id for e in _entities(scene.update(frame))}
        shown.append((frame.step, "obstacle/sudden" in ids))
        m = metrics.update(frame)
        assert all(abs(a["tracking_error"]) < 1e-12 for a in m["agents"])  # exactly on target
        assert m["agents"][0]["closest_neighbour"] == pytest.approx(np.sqrt(8.0))
        assert {a["id"]: a["role"] for a in m["agents"]} == {1: "leader", 2: "follower", 3: "promoted"}
    assert dict(shown) == {0: False, 1: False, 2: True, 3: False}  # active for 0.15 <= t < 0.25
    assert m["swarm"]["track_accuracy_pct"] == 100.0


def test_metrics_counted_without_a_message():
    """Nobody subscribes to ``/view/metrics``: no message is built, the accuracy so far counts the same."""
    from formation_bringup.view.metrics import MetricsAccumulator
    from formation_bringup.view.model import SwarmModel

    model = SwarmModel()
    model.ingest("/formation/nominal", _plan())
    frames = []
    for k in range(4):
        for i, row in enumerate(NOMINAL, start=1):
            off = [3.0, 0.0] if i == 3 and k in (1, 2) else [0.0, 0.0]  # 3 m > the 2 m tolerance
            frames += model.ingest(f"/uav{i}/state", _state(i, k, 2 * row + [k, 0.0] + off))
        frames += model.ingest("/formation/virtual_leader", _vl(k))
        frames += model.ingest("/formation/affine", _affine(k, [k, 0.0]))
    full, counted = MetricsAccumulator(), MetricsAccumulator()
    for frame in frames:
        m = full.update(frame)
        assert counted.update(frame, message=False) is None
    assert len(frames) == 4
    assert (counted.within, counted.samples, counted.steps_seen) == (full.within, full.samples, full.steps_seen)
    assert m["swarm"]["track_accuracy_pct"] == pytest.approx(100.0 * 10 / 12)


def _entities(update):
    """SceneUpdate -> its entities (decoded back through the schema's own protobuf)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from foxglove.messages import SceneUpdate
    from protowire import Descriptors

    schema = SceneUpdate.get_schema()
    decoded = Descriptors(bytes(schema.data)).decode("foxglove.SceneUpdate", update.encode())
    return [SimpleNamespace(id=e["id"]) for e in decoded["entities"]]
