"""A stalled client does not hold the view: the SDK drops its oldest messages, the view
counts the episode, and a client that reads still gets the newest message."""

from __future__ import annotations

import json
import time

import pytest
from foxglove_client import SUBPROTOCOL, FoxgloveClient

pytestmark = pytest.mark.ros

TOPIC = "/formation/markers"


def test_stalled_client_is_skipped_and_counted():
    from formation_bringup.view.channels import ViewServer
    from websockets.sync.client import connect

    view = ViewServer("127.0.0.1", 0, backlog=8)
    try:
        view.add_topic(TOPIC, "visualization_msgs/msg/MarkerArray")
        good = FoxgloveClient(f"ws://127.0.0.1:{view.port}", lambda topic: topic == TOPIC)
        good.connect()
        with connect(
            f"ws://127.0.0.1:{view.port}", subprotocols=[SUBPROTOCOL], max_size=None, max_queue=1, close_timeout=0.5
        ) as stalled:
            channel = None
            while channel is None:  # serverInfo, then the advertisement
                message = json.loads(stalled.recv(timeout=5))
                if message["op"] == "advertise":
                    channel = next(c["id"] for c in message["channels"] if c["topic"] == TOPIC)
            stalled.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": channel}]}))
            deadline = time.monotonic() + 10
            while not (good.messages or time.monotonic() > deadline):  # both subscribed: log until seen
                view.forward(TOPIC, "visualization_msgs/msg/MarkerArray", b"\x00\x01\x00\x00" + b"\x00" * 8, 1)
                time.sleep(0.05)
            sent_before = len(good.messages)
            payload = b"\x00\x01\x00\x00" + bytes(200_000)  # far more than the socket buffers hold
            for k in range(300):  # returns at once: the SDK queues (and drops), never blocks the producer
                view.forward(TOPIC, "visualization_msgs/msg/MarkerArray", payload, 10 + k)
            assert _wait(lambda: view.slow.episodes >= 1, 10), "the SDK never reported the stalled client"
        assert "outbox" in view.slow.last
        # the reading client lost old messages too (a backlog of 8 against a burst of 300) but got the newest
        assert _wait(lambda: any(m.log_time == 309 for m in good.messages[sent_before:]), 10)
        assert view.stats.forwarded >= 300
        good.close()
    finally:
        view.stop()


def _wait(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


def test_frame_rate_cap_holds_the_newest_frame_and_shows_it(monkeypatch):
    """Over ``max_frame_rate`` a burst of frames (a lockstep flight's last steps) is not cut off:
    the newest is held and published once the rate allows; the ones it replaced are counted."""
    import numpy as np
    from formation_bringup.view import channels
    from formation_bringup.view.channels import ViewServer
    from formation_bringup.view.model import AgentView, Frame

    def frame(k: int) -> Frame:
        p = np.array([float(k), 0.0, 0.0])
        agent = AgentView(1, "leader", "OK", k, 0.1 * k, p, np.array([1.0, 0.0, 0.0]), p, [p])
        return Frame(k, 0.1 * k, [agent], None, None, [], [], 0.5, 10.0)

    clock = [100.0]  # the view's wall clock, stepped by the test
    fake = type("FakeTime", (), {"monotonic": staticmethod(lambda: clock[0]), "time": staticmethod(time.time)})
    monkeypatch.setattr(channels, "time", fake)
    view = ViewServer("127.0.0.1", 0, max_frame_rate=2.0)
    try:
        client = FoxgloveClient(f"ws://127.0.0.1:{view.port}", lambda topic: topic == "/view/scene")
        client.connect()

        def scene_times() -> list[int]:
            with client.lock:
                return [m.log_time for m in client.messages if m.topic == "/view/scene"]

        deadline = time.monotonic() + 10  # until the server has the client's subscription
        while not scene_times() and time.monotonic() < deadline:
            view.publish_frame(frame(0), log_time=1, force=True)
            time.sleep(0.05)
        assert scene_times(), "the client never got a scene"
        clock[0] += 1.0
        warm_up = view.stats.frames
        published = [view.publish_frame(frame(k), log_time=1000 + k) for k in range(10)]
        assert published == [True] + [False] * 9
        clock[0] += 0.4
        assert not view.flush_held(), "flushed before the rate allows"
        clock[0] += 0.2
        assert view.flush_held(), "the held frame was not published once the rate allowed"
        assert (view.stats.frames - warm_up, view.stats.frames_skipped) == (2, 8)
        assert _wait(lambda: [t for t in scene_times() if t != 1] == [1000, 1009], 10), scene_times()
        assert not view.flush_held(force=True), "nothing is held any more"
        client.close()
    finally:
        view.stop()
