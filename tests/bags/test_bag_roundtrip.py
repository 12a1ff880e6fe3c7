"""A bag written by ``formation record`` holds exactly what was published (MCAP and SQLite 3).

A publisher process sends known messages (latched before the recorders subscribe, streams once
they have) and lists every message it sent; two recorders (MCAP, SQLite 3) run in their own
processes at the same time; each bag is then
read by rosbags alone in a third process, which decodes every message with the bag's own
message definitions. Every recorded topic, type, count and message (by a hash of its decoded
content, in order) must match what was sent, the recorded type hashes must be those of the
definitions, the QoS must be the publishers', and a topic of a type outside the default set
must be left out.
"""

from __future__ import annotations

import signal

import pytest
from bag_support import dump_bag, ros_env, run_publisher, start_recorder, stop

pytestmark = pytest.mark.ros

RECORDED = {
    "/formation/nominal": "formation_msgs/msg/NominalFormation",
    "/formation/obstacles": "formation_msgs/msg/ObstacleArray",
    "/formation/markers": "visualization_msgs/msg/MarkerArray",
    "/uav1/state": "formation_msgs/msg/AgentState",
    "/uav1/cmd_accel": "geometry_msgs/msg/Vector3Stamped",
    "/formation/virtual_leader": "formation_msgs/msg/VirtualLeaderState",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/formation/metrics": "formation_msgs/msg/FormationMetrics",
}
BEST_EFFORT = {"/formation/metrics"}
LATCHED = {"/formation/nominal", "/formation/obstacles", "/formation/markers"}
VOLATILE = {"/clock", "/formation/metrics"}


STORAGES = ("mcap", "sqlite3")


def test_recorded_bags_match_what_was_sent(tmp_path):
    """One publisher, two recorders at once (MCAP and SQLite 3): both bags hold what was sent."""
    env = ros_env("roundtrip")
    bags = {storage: tmp_path / f"bag_{storage}" for storage in STORAGES}
    recorders = {}
    try:
        for storage, bag in bags.items():
            recorders[storage] = start_recorder(bag, env, "--storage", storage)
        sent = run_publisher(
            tmp_path / "sent.jsonl", env, "--count", "40", "--rate", "40", "--wait-subscribers", "--subscribers", "2"
        )
    finally:
        logs = {storage: stop(rec, signal.SIGINT) for storage, rec in recorders.items()}
    for storage, bag in bags.items():
        assert recorders[storage].returncode == 0, logs[storage]
        assert not (bag / "formation_recording.json").exists(), "a clean stop removes the recording marker"
        check_bag(dump_bag(bag, env), storage, sent)
    assert len([m for m in sent if m["topic"] in LATCHED]) == 3


def check_bag(got: dict, storage: str, sent: list[dict]) -> None:
    assert got["storage"] == storage
    assert got["version"] == 9
    assert set(got["topics"]) == set(RECORDED), f"{storage}: exactly the default topic set (no /chatter)"
    for topic, msgtype in RECORDED.items():
        where = f"{storage} {topic}"
        entry = got["topics"][topic]
        expected = [m["sha"] for m in sent if m["topic"] == topic]
        assert entry["type"] == msgtype, where
        assert entry["msgdef_format"] == "MSG", where
        assert entry["digest"] == entry["digest_from_msgdef"] == got["hashes_in_metadata"][topic], where
        assert entry["digest"].startswith("RIHS01_"), where
        reliability = {q["reliability"] for q in entry["qos"]}
        durability = {q["durability"] for q in entry["qos"]}
        assert reliability == ({"best_effort"} if topic in BEST_EFFORT else {"reliable"}), where
        assert durability == ({"volatile"} if topic in VOLATILE else {"transient_local"}), where
        if topic in BEST_EFFORT:  # best effort on loopback: nothing expected to be lost, tolerate 10 %
            assert entry["shas"] == [s for s in expected if s in set(entry["shas"])], where
            assert entry["count"] >= 0.9 * len(expected), where
        else:
            assert entry["count"] == len(expected), where
            assert entry["shas"] == expected, f"{where}: messages differ from what was sent"
