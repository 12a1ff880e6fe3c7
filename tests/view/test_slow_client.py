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
