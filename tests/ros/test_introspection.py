"""`formation topics | nodes | echo | hz` against a real node (the obstacle server), without ros2cli."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from launch_support import domain_for

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.ros


def _cli(*args: str, domain: int, timeout: float = 60.0) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "formation_bringup.cli", *args, "--domain", str(domain)]
    if args[0] in ("topics", "nodes") and "--wait" not in args:
        cmd += ["--wait", "8"]  # Fast DDS discovery on a busy machine can take several seconds
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)


@pytest.fixture(scope="module")
def server():
    domain = domain_for(61)  # leased for the session: no other run flies in it
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "obstacle_server.node",
            "--ros-args",
            "-p",
            f"scenario:={ROOT / 'scenarios' / 'phase3.yaml'}",
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    time.sleep(3.0)
    yield domain
    os.killpg(proc.pid, signal.SIGINT)
    proc.wait(timeout=20)


def test_topics_and_nodes_list_the_graph(server: int) -> None:
    topics = _cli("topics", "-v", domain=server)
    assert topics.returncode == 0, topics.stderr
    assert "/formation/obstacles [formation_msgs/msg/ObstacleArray]" in topics.stdout
    assert "/formation/markers [visualization_msgs/msg/MarkerArray]" in topics.stdout
    assert "publisher /obstacle_server: reliable, transient_local" in topics.stdout
    nodes = _cli("nodes", domain=server)
    assert nodes.returncode == 0 and "/obstacle_server" in nodes.stdout.split()


def test_echo_prints_the_latched_obstacles(server: int) -> None:
    echo = _cli("echo", "/formation/obstacles", "--once", domain=server)
    assert echo.returncode == 0, echo.stderr
    # phase3.yaml's three rectangles, as the server latched them
    for name in ("obstacle1", "obstacle2", "obstacle3"):
        assert f"id: {name}" in echo.stdout
    assert "geometry: [-10.0, -30.0, 30.0, 50.0]" in echo.stdout


def test_hz_measures_a_publishing_rate(server: int) -> None:
    """A 10 Hz AgentState stream published from here; `formation hz` must measure about 10 Hz."""
    import threading

    import rclpy

    from formation_msgs.msg import AgentState

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=server)
    node = rclpy.create_node("rate_source", context=ctx)
    pub = node.create_publisher(AgentState, "/uav1/state", 10)
    stop = threading.Event()

    def publish() -> None:
        msg = AgentState(agent_id=1)
        while not stop.is_set():
            msg.step += 1
            pub.publish(msg)
            time.sleep(0.1)

    thread = threading.Thread(target=publish, daemon=True)
    thread.start()
    try:
        hz = _cli("hz", "/uav1/state", "--duration", "5", domain=server)
    finally:
        stop.set()
        thread.join()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert hz.returncode == 0, hz.stderr
    rates = [float(line.split()[-1]) for line in hz.stdout.splitlines() if line.startswith("average rate:")]
    assert rates and 7.0 <= rates[-1] <= 11.0


def test_echo_of_an_unknown_topic_fails_clearly(server: int) -> None:
    echo = _cli("echo", "/no/such/topic", "--once", "--wait", "0.5", domain=server)
    assert echo.returncode == 2 and "not in the graph" in echo.stderr and "Traceback" not in echo.stderr
