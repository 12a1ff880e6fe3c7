"""Helpers of the bag tests: isolated ROS environments, the recorder process, a bag read by rosbags.

Not a test module. The scripts next to it run as separate processes:
``bag_publisher.py`` publishes known messages and writes what it sent to a manifest;
``bag_dump.py`` reads a bag with rosbags only (no rclpy) and prints what it holds as JSON.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zlib
from pathlib import Path

import yaml
from launch_support import isolated_env

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
PUBLISHER = HERE / "bag_publisher.py"
DUMP = HERE / "bag_dump.py"
MARKER = "formation_recording.json"


def ros_env(tag: str) -> dict[str, str]:
    """Environment of one test: its own leased ROS domain (one per tag), loopback UDP, no shared memory."""
    return isolated_env(100 + zlib.crc32(tag.encode()) % 900)


def formation_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "formation_bringup.cli", *args]


def start_recorder(bag: Path, env: dict[str, str], *extra: str, timeout: float = 90.0) -> subprocess.Popen:
    """``formation record -o BAG`` in its own session; returns once it listens (its marker exists).

    ``timeout``: the recorder's start-up (imports of rclpy and rosbags, the bag, its node) took
    over 20 s in a full suite run at load average 38 on 2 cores; the wait ends as soon as it listens."""
    proc = subprocess.Popen(
        formation_cmd("record", "-o", str(bag), *extra),
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    deadline = time.monotonic() + timeout
    while not (bag / MARKER).exists():
        if proc.poll() is not None:
            raise AssertionError(f"recorder exited with {proc.returncode}: {proc.stdout.read()}")
        if time.monotonic() > deadline:
            stop(proc, signal.SIGKILL)
            raise AssertionError("recorder did not start")
        time.sleep(0.05)
    return proc


def stop(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 15.0) -> str:
    """Signal the process group, wait, return the output."""
    if proc.poll() is None:
        os.killpg(proc.pid, sig)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
    return out or ""


def run_publisher(manifest: Path, env: dict[str, str], *args: str, timeout: float = 45.0) -> list[dict]:
    out = subprocess.run(
        [sys.executable, str(PUBLISHER), "--manifest", str(manifest), *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    return read_manifest(manifest)


def read_manifest(manifest: Path) -> list[dict]:
    return [json.loads(line) for line in manifest.read_text().splitlines() if line.strip()]


def dump_bag(bag: Path, env: dict[str, str] | None = None) -> dict:
    """What rosbags (in a separate process, no rclpy) reads from a bag."""
    out = subprocess.run([sys.executable, str(DUMP), str(bag)], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    return json.loads(out.stdout)


def short_scenario(tmp_path: Path, duration: float = 3.0, name: str = "contrast_short") -> Path:
    """The contrast set-up of scenarios/contrast.yaml, cut to ``duration`` seconds."""
    data = yaml.safe_load((ROOT / "scenarios" / "contrast.yaml").read_text())
    data["name"] = name
    data["duration"] = float(duration)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path
