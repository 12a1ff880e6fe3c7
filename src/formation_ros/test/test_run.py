"""formation_ros.run: a node stopped by SIGINT or SIGTERM exits with status 0 and no traceback.

The node under test is busy (a 1 ms timer: the executor builds a Task per callback), so the
signal lands at arbitrary points of the executor. With Python's default SIGINT handler, which
rclpy chains to, a KeyboardInterrupt half-way through building a Task printed "Exception
ignored ... AttributeError: 'Task' object has no attribute '_exception'" (seen at the end of
MAVLink swarm runs), and an RCL error raised by the shutdown itself could beat
``rclpy.ok()`` turning False and end the process with status 1.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

BUSY_NODE = """
import sys
from rclpy.node import Node
from formation_ros.run import spin_node

class Busy(Node):
    def __init__(self):
        super().__init__("busy")
        self.n = 0
        self.create_timer(0.001, self.tick)

    def tick(self):
        self.n += 1
        if self.n == 50:
            print("spinning", flush=True)

sys.exit(spin_node(Busy, "busy"))
"""


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_busy_node_stops_cleanly_on_a_signal(signum: int, ros_domain: int) -> None:
    env = {**os.environ, "ROS_DOMAIN_ID": str(ros_domain)}
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # the repository's conftest.py chose already
    for delay in (0.0, 0.013, 0.031, 0.077):
        proc = subprocess.Popen(
            [sys.executable, "-c", BUSY_NODE], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env
        )
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "spinning"
        time.sleep(delay)
        proc.send_signal(signum)
        out, _ = proc.communicate(timeout=10)
        assert proc.returncode == 0, out
        assert "Traceback" not in out and "Exception ignored" not in out, out


SIGNAL_OUTSIDE_SPIN = """
import os, signal, time
import rclpy
from formation_ros.run import STOP, init_ros

init_ros(None)
os.kill(os.getpid(), signal.SIGINT)
time.sleep(0.3)  # Python's default handler would raise KeyboardInterrupt here
print("stop requested" if STOP.is_set() else "no stop", "context up" if rclpy.ok() else "context down", flush=True)
"""


def test_a_signal_requests_a_stop_and_keeps_the_context_up(ros_domain: int) -> None:
    env = {**os.environ, "ROS_DOMAIN_ID": str(ros_domain)}
    cmd = [sys.executable, "-c", SIGNAL_OUTSIDE_SPIN]
    run = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=20)
    assert run.returncode == 0, run.stderr
    # the context must outlive the signal: the stop still delivers what was published (flush_publishers)
    assert run.stdout.strip() == "stop requested context up", run.stdout + run.stderr
    assert "KeyboardInterrupt" not in run.stderr


class _FakeTimer:
    def __init__(self) -> None:
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True


class _FakePublisher:
    """wait_for_all_acked as DDS answers it: True once acknowledged, or False at the timeout."""

    def __init__(self, acked_after: float, calls: list) -> None:
        self.acked_after, self.calls = acked_after, calls

    def wait_for_all_acked(self, timeout) -> bool:
        allowed = timeout.nanoseconds * 1e-9
        self.calls.append(allowed)
        time.sleep(min(allowed, self.acked_after))
        return self.acked_after <= allowed


class _FakeNode:
    def __init__(self, publishers, timers) -> None:
        self.publishers, self.timers = publishers, timers


def test_flush_stops_the_timers_and_waits_for_acknowledgements_within_its_bound() -> None:
    from formation_ros.run import flush_publishers

    calls: list[float] = []
    timers = [_FakeTimer(), _FakeTimer()]
    quick = _FakeNode([_FakePublisher(0.01, calls), _FakePublisher(0.01, calls)], timers[:1])
    stuck = _FakeNode([_FakePublisher(10.0, calls), _FakePublisher(0.0, calls)], timers[1:])  # a dead reader
    started = time.monotonic()
    flush_publishers([quick, stuck], timeout=0.3)
    elapsed = time.monotonic() - started
    assert all(t.cancelled for t in timers)  # nothing is published any more while the writers drain
    assert calls[0] == pytest.approx(0.3, abs=0.02)  # each writer gets what is left of the bound
    assert calls[1] == pytest.approx(0.29, abs=0.02)
    assert calls[2] < calls[1] and len(calls) == 3  # the stuck writer used the rest: the last one is skipped
    assert 0.3 <= elapsed < 0.5


def test_shutting_down_waits_for_a_shutdown_in_flight(monkeypatch: pytest.MonkeyPatch) -> None:
    import rclpy

    from formation_ros import run

    answers = iter([True, True, True, False])
    monkeypatch.setattr(rclpy, "ok", lambda: next(answers))
    assert run.shutting_down(settle=1.0)  # the context went down on the 4th look
    monkeypatch.setattr(rclpy, "ok", lambda: True)
    started = time.monotonic()
    assert not run.shutting_down(settle=0.05)  # it stays up: a real error
    assert time.monotonic() - started >= 0.05
