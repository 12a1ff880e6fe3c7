"""``formation analyze BAG`` reproduces the report of the run that was recorded, from the bag alone.

A short lockstep flight is launched with ``--record BAG --out RUN`` (fixture
``recorded_flight``); ``formation analyze BAG --out DIR`` must then write the same
``metrics.json`` -- every numeric key within 1e-9, every other key equal -- and the same
trajectory (``trajectory.npz``, bit for bit), without the scenario file.

Excluded: ``wall_time_s``. It is a wall-clock measurement, not a property of the flight: the
launcher times the flight with its own monotonic clock from the moment its monitor sees the
first virtual-leader sample, the analysis can only take the recorder's log times of the first
and last virtual-leader samples. Both come from different processes receiving the same
messages at slightly different instants, so they agree to milliseconds, not to 1e-9 (checked
below with a loose bound). ``startup_wall_s`` (the processes' start-up before the first step)
is the launcher's alone: the bag begins with the flight, so the analysis has no such key. Every
other key depends on the recorded data only.
"""

from __future__ import annotations

import json
import math
import subprocess

import numpy as np
import pytest
from bag_support import formation_cmd, ros_env

pytestmark = pytest.mark.ros

WALL_CLOCK_KEYS = {"wall_time_s"}
LAUNCH_ONLY_KEYS = {"startup_wall_s"}  # the launcher's own start-up: not in a bag


def test_analyze_reproduces_the_run_metrics(recorded_flight, tmp_path):
    from formation_core.record_io import load_trajectory

    out_dir = tmp_path / "analysis"
    env = ros_env("analyze")
    res = subprocess.run(
        # --no-figures: the figures come from the same FlightRecord through the same code
        # (report.write_outputs); test_bag_figures.py checks what they draw
        formation_cmd("analyze", str(recorded_flight.bag), "--out", str(out_dir), "--no-progress", "--no-figures"),
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    assert "mode lockstep (bag metadata)" in res.stderr
    run = json.loads((recorded_flight.run_dir / "metrics.json").read_text())
    got = json.loads((out_dir / "metrics.json").read_text())
    assert set(got) == set(run) - LAUNCH_ONLY_KEYS, f"keys differ: {set(got) ^ (set(run) - LAUNCH_ONLY_KEYS)}"
    assert run["startup_wall_s"] > 0.0
    assert run["steps"] == 30 and run["mode"] == "lockstep"
    numeric = [k for k, v in run.items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    assert {"track_accuracy_pct", "rms_tracking_error_m", "steps", "processes", "collisions"} <= set(numeric)
    for key in sorted(set(run) - WALL_CLOCK_KEYS - LAUNCH_ONLY_KEYS):
        if key in numeric:
            assert isinstance(got[key], (int, float)), key
            assert math.isclose(got[key], run[key], rel_tol=0.0, abs_tol=1e-9), f"{key}: {got[key]} != {run[key]}"
        else:
            assert got[key] == run[key], key
    # wall_time_s: measured by two processes on two clocks (launcher, recorder); only sanity-check it.
    assert got["wall_time_s"] > 0.0 and run["wall_time_s"] > 0.0

    a = load_trajectory(recorded_flight.run_dir / "trajectory.npz")
    b = load_trajectory(out_dir / "trajectory.npz")
    for name in ("t", "p", "v", "u", "p_star", "v_star", "crashed", "vl_p", "vl_v", "speed_scale", "nominal"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
    assert b.edges == a.edges and b.leaders == a.leaders
    assert [o.id for o in b.obstacles] == [o.id for o in a.obstacles]


def test_bag_is_self_describing(recorded_flight):
    """The recorded bag holds every topic of the swarm, its metadata and the launch's custom data."""
    from formation_bringup.bag_reader import open_bag

    bag = open_bag(recorded_flight.bag)
    assert not bag.salvaged and bag.storage == "mcap"
    expected = {"/formation/nominal", "/formation/maneuver", "/formation/affine", "/formation/virtual_leader"}
    expected |= {"/formation/obstacles", "/formation/markers", "/formation/metrics", "/clock"}
    expected |= {f"/uav{i}/state" for i in range(1, 8)} | {f"/uav{i}/cmd_accel" for i in range(1, 8)}
    assert expected <= set(bag.topics), expected - set(bag.topics)
    assert bag.topics["/uav3/cmd_accel"].msgtype == "formation_msgs/msg/AccelCommand"
    assert bag.topics["/formation/markers"].msgtype == "visualization_msgs/msg/MarkerArray"
    assert bag.custom["mode"] == "lockstep"
    assert bag.custom["report.processes"] == "11"  # 3 swarm nodes + 7 agents + the recorder
    assert bag.custom["report.mode"] == "lockstep"
    assert bag.custom["scenario"] == "contrast_short"
    nominal = bag.topics["/formation/nominal"]
    assert nominal.msgdef.startswith("# Nominal configuration r")  # the installed .msg text, comments and all
    assert "\nMSG: std_msgs/Header\n" in nominal.msgdef


def test_bag_opens_with_the_mcap_reference_reader(recorded_flight):
    """The MCAP reference reader and its ros2msg decoder (the parser Foxglove's tools share) read the
    whole bag: summary, rosbag2 metadata record, every message decoded from the bag's own schemas."""
    mcap_reader = pytest.importorskip("mcap.reader")
    ros2_decoder = pytest.importorskip("mcap_ros2.decoder")
    from formation_bringup.bag_reader import open_bag

    bag = open_bag(recorded_flight.bag)
    (storage_file,) = recorded_flight.bag.glob("*.mcap")
    counts: dict[str, int] = {}
    with storage_file.open("rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[ros2_decoder.DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == bag.message_count
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert "rosbag2" in [m.name for m in reader.iter_metadata()]
        for _, channel, _, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/formation/nominal":
                assert decoded.scenario == "contrast_short" and list(decoded.agent_ids) == [1, 2, 3, 4, 5, 6, 7]
    # a topic with no message (e.g. /formation/alarms of a flight nobody attacked) is a channel only
    assert counts == {name: t.count for name, t in bag.topics.items() if t.count}
    assert set(bag.topics) == {c.topic for c in summary.channels.values()}
