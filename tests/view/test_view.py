"""``formation view``: a Foxglove WebSocket client sees the flight as it was flown.

One lockstep flight of the contrast set-up (3 s, its sudden obstacle moved to 1.5-2.5 s) is
flown with ``--view PORT --record BAG`` while a client (``websockets``, subprotocol
``foxglove.sdk.v1``) subscribes to every advertised channel (fixture ``viewed_flight``). The
oracles are independent of the view's code: the run's ``trajectory.npz`` (written by the
launcher from its own subscriptions), the bag read with rosbags, and the advertised schemas
(ros2msg decoded with rosbags, the SceneUpdate protobuf with a FileDescriptorSet decoder).
"""

from __future__ import annotations

import math
import subprocess
import time

import numpy as np
import pytest
from foxglove_client import FoxgloveClient
from view_support import APPEAR, DURATION, ROOT, VANISH, formation, free_port, view_env

pytestmark = pytest.mark.ros


def _trajectory(run_dir):
    from formation_core.record_io import load_trajectory

    return load_trajectory(run_dir / "trajectory.npz")


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _scene_time(update: dict) -> float:
    ts = update["entities"][0]["timestamp"]
    return ts.get("seconds", 0) + ts.get("nanos", 0) * 1e-9


def _entity_diff(live: dict, bag: dict) -> list[str]:
    """Which entities of two scene updates differ, and in which fields (an assertion's message)."""
    a = {e["id"]: e for e in live["entities"]}
    b = {e["id"]: e for e in bag["entities"]}
    out = [f"only live: {sorted(set(a) - set(b))}", f"only bag: {sorted(set(b) - set(a))}"]
    for key in sorted(set(a) & set(b)):
        fields = sorted(f for f in set(a[key]) | set(b[key]) if a[key].get(f) != b[key].get(f))
        if fields:
            out.append(f"{key}: {fields} live {[a[key].get(f) for f in fields]} bag {[b[key].get(f) for f in fields]}")
    return out[:6]


def test_live_view_shows_the_flown_trajectory(viewed_flight):
    rec = _trajectory(viewed_flight.run_dir)
    client = viewed_flight.client
    assert "ws://127.0.0.1:" in viewed_flight.address_line
    assert client.error.startswith("ConnectionClosedOK") or not client.error, client.error
    steps, n = rec.p.shape[0], rec.p.shape[1]
    assert steps == round(DURATION / 0.1) + 1
    dt = float(rec.t[1] - rec.t[0])
    # every agent's state channel, decoded with its advertised ros2msg schema
    for i in range(1, n + 1):
        channel = client.channel_of(f"/uav{i}/state")
        assert (channel["encoding"], channel["schemaEncoding"]) == ("cdr", "ros2msg")
        assert channel["schemaName"] == "formation_msgs/msg/AgentState"
        seen = set()
        for _, msg in client.decoded(f"/uav{i}/state"):
            k = int(msg.step)
            assert msg.agent_id == i
            np.testing.assert_allclose(_stamp(msg), rec.t[k], atol=1e-9)
            np.testing.assert_allclose([msg.position.x, msg.position.y], rec.p[k, i - 1], rtol=0, atol=1e-9)
            seen.add(k)
        missing = sorted(set(range(steps)) - seen)
        view_lines = [x for x in viewed_flight.launch_output.splitlines() if "view" in x]
        assert not missing, f"uav{i}: steps missing {missing}; server said {client.statuses}; {view_lines}"
    # the scene: every aircraft where the trajectory has it, at the scene's stamp
    scene = client.decoded("/view/scene")
    assert client.channel_of("/view/scene")["schemaName"] == "foxglove.SceneUpdate"
    frames = [(log, u) for log, u in scene if u["entities"]]
    assert len(frames) >= 10
    windows = {"before": 0, "during": 0, "after": 0}
    for _, update in frames:
        t = _scene_time(update)
        k = round(t / dt)
        entities = {e["id"]: e for e in update["entities"]}
        for i in range(1, n + 1):
            pos = entities[f"uav{i}"]["arrows"][0]["pose"]["position"]
            np.testing.assert_allclose([pos.get("x", 0.0), pos.get("y", 0.0)], rec.p[k, i - 1], rtol=0, atol=1e-9)
        window = "before" if t < APPEAR - 1e-9 else "during" if t < VANISH - 1e-9 else "after"
        windows[window] += 1
        if window == "during":
            cylinder = entities["obstacle/sudden"]["cylinders"][0]
            assert cylinder["pose"]["position"]["x"] == 720.0 and cylinder["size"]["x"] == 6.0
        else:
            assert "obstacle/sudden" not in entities, f"obstacle shown at t = {t}"
    assert all(windows.values()), windows
    # metrics: each agent's tracking error is |p - p*| of the trajectory
    metrics = client.decoded("/view/metrics")
    assert metrics
    for _, m in metrics:
        k = m["step"]
        for a in m["agents"]:
            expected = float(np.linalg.norm(rec.p[k, a["id"] - 1] - rec.p_star[k, a["id"] - 1]))
            assert math.isclose(a["tracking_error"], expected, abs_tol=1e-9)
    assert metrics[-1][1]["swarm"]["track_accuracy_pct"] is not None


def _bag_messages(bag):
    """(topic, log time, bytes) of a bag read with rosbags alone."""
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        return [(c.topic, int(ts), bytes(raw)) for c, ts, raw in reader.messages()]


def _wait(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


def test_bag_view_replays_in_stamp_order_and_seeks(viewed_flight):
    expected = _bag_messages(viewed_flight.bag)
    ros_topics = {t for t, _, _ in expected}
    port = free_port()
    proc = subprocess.Popen(
        formation("view", str(viewed_flight.bag), "--port", str(port)),
        env=view_env(1),
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    client = FoxgloveClient(f"ws://127.0.0.1:{port}", lambda topic: True)
    try:
        client.connect(timeout=30)
        assert _wait(lambda: len(client.channels) >= len(ros_topics) + 3 and client.server_info, 10)
        info = client.server_info
        assert "playbackControl" in info["capabilities"]
        start = info["dataStartTime"]["sec"] * 10**9 + info["dataStartTime"]["nsec"]
        assert start == expected[0][1]
        # garbage and an unknown channel: a clear status, and the server keeps serving
        client.send_text("not json{")
        client.send_text('{"op": "subscribe", "subscriptions": [{"id": 999, "channelId": 987654}]}')
        assert _wait(lambda: len(client.statuses) >= 2, 5), client.statuses
        assert any("987654" in s["message"] for s in client.statuses), client.statuses
        time.sleep(0.3)

        def ros_received():
            with client.lock:
                return [m for m in client.messages if m.topic in ros_topics]

        client.playback(True, 20.0)
        assert _wait(lambda: len(ros_received()) >= len(expected), 20), (len(ros_received()), len(expected))
        got = ros_received()
        assert [(m.topic, m.log_time, m.payload) for m in got] == expected  # the bag, in stamp order
        # the same messages as the live client received during the flight
        live = viewed_flight.client
        for topic in (f"/uav{i}/state" for i in range(1, 8)):
            live_payloads = {m.payload for m in live.messages if m.topic == topic}
            bag_payloads = {m.payload for m in got if m.topic == topic}
            order = [m.payload for m in got if m.topic == topic]
            live_order = [m.payload for m in live.messages if m.topic == topic]
            missing = [order.index(x) for x in bag_payloads - live_payloads]
            extra = [live_order.index(x) for x in live_payloads - bag_payloads]
            assert live_payloads == bag_payloads, (
                topic,
                "not in the bag",
                extra,
                len(live_order),
                "not live",
                missing,
                len(order),
            )
        live_scene = {_scene_time(u): u for _, u in live.decoded("/view/scene") if u["entities"]}
        bag_scene = {_scene_time(u): u for _, u in client.decoded("/view/scene") if u["entities"]}
        common = sorted(set(live_scene) & set(bag_scene))
        assert len(common) >= 10
        for t in common:
            assert live_scene[t]["entities"] == bag_scene[t]["entities"], (t, _entity_diff(live_scene[t], bag_scene[t]))
        # seek to the middle: from there on, the bag's messages from the seek time
        client.playback(False, 20.0)
        time.sleep(0.5)
        with client.lock:
            mark = len(client.messages)
        seek = expected[len(expected) // 2][1]
        later = [(t, ts, raw) for t, ts, raw in expected if ts >= seek]
        client.playback(True, 20.0, seek_ns=seek)

        def after():
            with client.lock:
                return [m for m in client.messages[mark:] if m.topic in ros_topics]

        assert _wait(
            lambda: len([m for m in after() if m.log_time > seek]) >= len([x for x in later if x[1] > seek]), 20
        )
        tail = after()
        assert all(m.log_time >= seek for m in tail)
        resent = [m for m in tail if m.log_time == seek and (m.topic, m.log_time, m.payload) not in later]
        assert {m.topic for m in resent} <= {
            "/formation/nominal",
            "/formation/maneuver",
            "/formation/obstacles",
            "/formation/markers",
        }
        assert "/formation/nominal" in {m.topic for m in resent}  # what a late subscriber holds
        assert [(m.topic, m.log_time, m.payload) for m in tail if m not in resent] == later
    finally:
        client.close()
        proc.terminate()
        out, _ = proc.communicate(timeout=15)
    assert proc.returncode == 0, out
