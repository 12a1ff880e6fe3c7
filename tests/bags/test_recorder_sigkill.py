"""A recorder killed with SIGKILL mid-stream loses at most the last second of messages.

The publisher streams at a steady 50 Hz on several topics to two recorders (MCAP and SQLite 3);
about 2.5 s into the stream both get SIGKILL (no chance to close the bag: no metadata.yaml, for
MCAP no summary or footer, for SQLite an open transaction). Then, for each bag:

* ``formation analyze``'s reader (:func:`formation_bringup.bag_reader.open_bag`) reads the
  damaged bag as it is, without changing it;
* ``formation record --repair BAG`` rewrites it into a complete bag that rosbags opens in
  another process;
* per topic, the recorded messages are exactly the first ones sent (no gap, no corruption) and
  every message sent more than one second before the kill is there.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest
from bag_support import dump_bag, formation_cmd, read_manifest, ros_env, start_recorder, stop

pytestmark = pytest.mark.ros

STREAMS = ("/uav1/state", "/uav1/cmd_accel", "/formation/virtual_leader", "/clock")
KILL_AFTER = 2.5  # [s] into the stream
MAX_LOSS = 1.0  # [s] what a killed recorder may lose


STORAGES = ("mcap", "sqlite3")


def test_sigkill_loses_at_most_the_last_second(tmp_path):
    """Two recorders (MCAP, SQLite 3) of one stream, both killed at the same moment."""
    import sys

    from bag_support import PUBLISHER
    from formation_bringup.bag_reader import needs_repair, open_bag

    env = ros_env("sigkill")
    bags = {storage: tmp_path / f"killed_{storage}" for storage in STORAGES}
    manifest = tmp_path / "sent.jsonl"
    recorders = {}
    publisher = None
    try:
        for storage, bag in bags.items():
            recorders[storage] = start_recorder(bag, env, "--storage", storage)
        publisher = subprocess.Popen(
            [
                *(sys.executable, str(PUBLISHER), "--manifest", str(manifest), "--count", "600", "--rate", "50"),
                *("--wait-subscribers", "--subscribers", "2", "--linger", "0.2"),
            ],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        noise = []  # DDS may log transport warnings before the publisher's own first line
        line = publisher.stdout.readline()
        while line and not line.startswith("STREAMING"):
            noise.append(line)
            line = publisher.stdout.readline()
        assert line.startswith("STREAMING"), "".join(noise) + publisher.stdout.read()
        time.sleep(KILL_AFTER)
        for storage, rec in recorders.items():
            assert rec.poll() is None, f"the {storage} recorder died by itself"
        t_kill = time.time()
        for rec in recorders.values():
            os.killpg(rec.pid, signal.SIGKILL)
        time.sleep(2.0)  # the stream goes on past the kill (a cold machine is slow to send); the rest is not needed
        publisher.terminate()
        publisher.communicate(timeout=30)
    finally:
        for rec in recorders.values():
            stop(rec, signal.SIGKILL)
        if publisher is not None and publisher.poll() is None:
            publisher.kill()
            publisher.wait()
    for rec in recorders.values():
        assert rec.returncode == -signal.SIGKILL
    sent = read_manifest(manifest)

    for storage, bag in bags.items():
        assert not (bag / "metadata.yaml").exists(), "a killed recorder cannot have closed the bag"
        assert needs_repair(bag)

        # the analysis reader reads the damaged bag as it is (and leaves it alone)
        before = sorted(p.name for p in bag.iterdir())
        salvaged = open_bag(bag)
        assert salvaged.salvaged
        salvaged_counts = {t: salvaged.topics[t].count for t in STREAMS}
        assert sorted(p.name for p in bag.iterdir()) == before

        repair = subprocess.run(
            formation_cmd("record", "--repair", str(bag)), env=env, capture_output=True, text=True, timeout=60
        )
        assert repair.returncode == 0, repair.stdout + repair.stderr
        assert "repaired" in repair.stdout
        assert not needs_repair(bag)
        got = dump_bag(bag, env)
        assert got["storage"] == storage
        assert got["custom"] == {}, "a bag recorded without --meta has no custom_data"

        # The kill came during the stream. (Not on every topic: once the recorders are dead, a
        # reliable writer whose history is full of samples they never acknowledged blocks in
        # publish() for 1 s each time (FastDDS; measured in a CI run: state, cmd_accel, then
        # virtual_leader each 1.0 s later, /clock not at all before the publisher was stopped).)
        assert any(m["t"] > t_kill for m in sent if m["topic"] in STREAMS), f"{storage}: the kill came after the stream"
        for topic in STREAMS:
            where = f"{storage} {topic}"
            expected = [m for m in sent if m["topic"] == topic]
            recorded = got["topics"][topic]["shas"]
            assert len(recorded) == salvaged_counts[topic], where
            assert recorded == [m["sha"] for m in expected[: len(recorded)]], f"{where}: not a prefix of what was sent"
            old_enough = [m for m in expected if m["t"] <= t_kill - MAX_LOSS]
            assert len(old_enough) >= 50, "the stream ran too short before the kill to test anything"
            assert len(recorded) >= len(old_enough), (
                f"{where}: {len(old_enough) - len(recorded)} messages sent more than {MAX_LOSS} s before the kill lost"
            )
        for topic in ("/formation/nominal", "/formation/obstacles", "/formation/markers"):
            assert got["topics"][topic]["count"] == 1, f"{storage} {topic}"
        if storage == "mcap":  # the repaired file is a complete, indexed MCAP for the reference reader too
            mcap_reader = pytest.importorskip("mcap.reader")
            (mcap_file,) = bag.glob("*.mcap")
            with mcap_file.open("rb") as f:
                summary = mcap_reader.make_reader(f).get_summary()
            assert summary.statistics.message_count == sum(t["count"] for t in got["topics"].values())
            assert summary.chunk_indexes
