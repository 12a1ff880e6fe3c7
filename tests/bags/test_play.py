"""``formation play`` republishes a bag with its types, QoS, content and (scaled) timing.

A bag with known content and timing is written directly (the recorder's writer, in-process):
latched topics at t0, then 40 samples at 20 Hz on stream topics (reliable transient-local),
/clock (reliable volatile) and a best-effort topic. ``formation play`` plays it twice -- at
``--rate 2``, then at ``--rate 0`` -- while ``formation record`` records the playback. The
player waits for the recorder's subscriptions (``--wait-subscribers``) so that even the
volatile /clock misses nothing. The recording must hold the same topics, types and publisher
QoS (latched topics transient-local, best effort where it was) and, on every reliable topic,
the bag's messages in order, once per playback; at rate 2 the stream takes half its recorded
time, at rate 0 much less.
"""

from __future__ import annotations

import subprocess

import pytest
from bag_support import dump_bag, formation_cmd, ros_env, start_recorder, stop

pytestmark = pytest.mark.ros

STREAM = "/uav1/state"
SAMPLES, RATE_HZ = 40, 20.0


def write_source_bag(path) -> None:
    import bag_publisher as pub
    from formation_bringup.bag_reader import qos_to_rosbags
    from formation_bringup.recorder import BagRecorder
    from rclpy.serialization import serialize_message

    from formation_ros import names, qos

    topics = {
        names.NOMINAL: ("formation_msgs/msg/NominalFormation", qos.LATCHED),
        names.OBSTACLES: ("formation_msgs/msg/ObstacleArray", qos.LATCHED),
        names.MARKERS: ("visualization_msgs/msg/MarkerArray", qos.LATCHED),
        STREAM: ("formation_msgs/msg/AgentState", qos.STREAM),
        "/uav1/cmd_accel": ("geometry_msgs/msg/Vector3Stamped", qos.STREAM),
        names.CLOCK: ("rosgraph_msgs/msg/Clock", qos.CLOCK),
        names.METRICS: ("formation_msgs/msg/FormationMetrics", pub.BEST_EFFORT),
    }
    bag = BagRecorder(path, "mcap")
    for topic, (msgtype, profile) in topics.items():
        bag.add_topic(topic, msgtype, [qos_to_rosbags(profile)])
    t0 = 1_700_000_000_000_000_000
    bag.write(names.NOMINAL, t0, serialize_message(pub.nominal()))
    bag.write(names.OBSTACLES, t0, serialize_message(pub.obstacles()))
    bag.write(names.MARKERS, t0 + 1000, serialize_message(pub.markers()))
    for i in range(SAMPLES):
        ts = t0 + 500_000_000 + round(i * 1e9 / RATE_HZ)
        bag.write(STREAM, ts, serialize_message(pub.state(i)))
        bag.write("/uav1/cmd_accel", ts, serialize_message(pub.accel(i)))
        bag.write(names.CLOCK, ts, serialize_message(pub.clock(i)))
        bag.write(names.METRICS, ts, serialize_message(pub.metrics(i)))
    bag.close()


def _stream_times(bag_path) -> list[int]:
    from formation_bringup.bag_reader import open_bag

    return [ts for _, ts, _ in open_bag(bag_path).messages([STREAM])]


def test_play_republishes_the_bag(tmp_path):
    env = ros_env("play")
    source, played = tmp_path / "source", tmp_path / "played"
    write_source_bag(source)
    a = dump_bag(source, env)
    total = sum(t["count"] for t in a["topics"].values())
    recorder = start_recorder(played, env)
    try:
        for rate in ("2", "0"):
            res = subprocess.run(
                formation_cmd(
                    *("play", str(source), "--rate", rate, "--wait-subscribers", "20"),
                    *("--delay", "0.5", "--linger", "0.5", "--no-progress"),
                ),
                env=env,
                capture_output=True,
                text=True,
                timeout=40,
            )
            assert res.returncode == 0, res.stdout + res.stderr
            assert f"published {total} messages" in res.stderr, res.stderr
            assert "no subscriber yet" not in res.stderr, res.stderr
    finally:
        log = stop(recorder)
    b = dump_bag(played, env)
    assert set(b["topics"]) == set(a["topics"]), log
    for topic, entry in a["topics"].items():
        other = b["topics"][topic]
        assert other["type"] == entry["type"], topic
        assert {q["reliability"] for q in other["qos"]} == {q["reliability"] for q in entry["qos"]}, topic
        assert {q["durability"] for q in other["qos"]} == {q["durability"] for q in entry["qos"]}, topic
        if {q["reliability"] for q in entry["qos"]} == {"reliable"}:
            assert other["shas"] == entry["shas"] * 2, f"{topic}: played messages differ from the bag"
        else:
            assert set(other["shas"]) <= set(entry["shas"]), topic
    recorded = _stream_times(source)
    span = (recorded[-1] - recorded[0]) * 1e-9
    assert span == pytest.approx((SAMPLES - 1) / RATE_HZ)
    times = _stream_times(played)
    at_2, at_0 = times[:SAMPLES], times[SAMPLES:]
    assert (at_2[-1] - at_2[0]) * 1e-9 == pytest.approx(span / 2, abs=0.25)
    assert (at_0[-1] - at_0[0]) * 1e-9 < 0.3 * span
