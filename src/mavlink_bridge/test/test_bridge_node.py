"""The ROS bridge node against the vehicle, both as subprocesses: cmd_accel in, attitude setpoints and state out.

The bridge must request GUIDED and arm (the vehicle logs both), publish AttitudeSetpoint for
the commanded acceleration, publish the vehicle's state on vehicle_state in the world frame,
and the vehicle must then accelerate at the command (feedback linearisation, eqs. 3-4).  When
the commands stop, the bridge stops the setpoints and the vehicle's failsafe takes over.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the sourced ROS workspace (source ros2_ws/activate.sh)")

from formation_core.priority import autogroup_nice, autogroups_enabled, nice_for_shares  # noqa: E402
from mavlink_bridge.process import LoggedProcess, VehicleProcess  # noqa: E402

from formation_msgs.msg import AccelCommand, AgentState, AttitudeSetpoint, VirtualLeaderState  # noqa: E402
from formation_ros import names, qos  # noqa: E402

pytestmark = pytest.mark.ros

AGENT = 42  # an id no other test uses: its topics cannot collide with theirs


@pytest.fixture(scope="module")
def ros_env():
    """Isolated discovery for this test and its children: the session's leased domain and
    transports (the repository's conftest.py), or these defaults when run without it."""
    with pytest.MonkeyPatch.context() as mp:
        for key, value in (
            ("ROS_DOMAIN_ID", str(100 + os.getpid() % 100)),
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
            ("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4"),
        ):
            mp.setenv(key, os.environ.get(key, value))
        mp.setenv("PYTHONUNBUFFERED", "1")
        mp.setenv("RCUTILS_LOGGING_BUFFERED_STREAM", "0")
        yield dict(os.environ)


def bridge_cmd(port: int, *params: str) -> list[str]:
    args = [sys.executable, "-m", "mavlink_bridge.node", "--ros-args", "-r", f"__ns:=/uav{AGENT}"]
    for p in (f"agent_id:={AGENT}", f"connection:=udpout:127.0.0.1:{port}", *params):
        args += ["-p", p]
    return args


class Probe:
    """Test-side ROS node: publishes cmd_accel, records attitude setpoints and vehicle states."""

    def __init__(self) -> None:
        self.node = rclpy.create_node("mavlink_bridge_probe")
        self.pub = self.node.create_publisher(AccelCommand, names.agent_command(AGENT), qos.STREAM)
        self.setpoints: list[tuple[float, AttitudeSetpoint]] = []
        self.states: list[tuple[float, AgentState]] = []
        self.node.create_subscription(
            AttitudeSetpoint,
            names.attitude_setpoint(AGENT),
            lambda m: self.setpoints.append((time.monotonic(), m)),
            qos.STREAM,
        )
        self.node.create_subscription(
            AgentState, names.vehicle_state(AGENT), lambda m: self.states.append((time.monotonic(), m)), qos.STREAM
        )

    def spin(self, seconds: float, u: np.ndarray | None = None, rate: float = 20.0) -> None:
        end = time.monotonic() + seconds
        next_pub = 0.0
        while time.monotonic() < end:
            if u is not None and time.monotonic() >= next_pub:
                msg = AccelCommand(agent_id=AGENT)
                msg.header.frame_id = "map"
                msg.acceleration.x, msg.acceleration.y, msg.acceleration.z = (float(c) for c in u)
                self.pub.publish(msg)
                next_pub = time.monotonic() + 1.0 / rate
            rclpy.spin_once(self.node, timeout_sec=0.01)

    def spin_until(self, predicate, timeout: float, u: np.ndarray | None = None) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.spin(0.05, u)
            if predicate():
                return True
        return False


@contextlib.contextmanager
def flying(
    vehicles: list[VehicleProcess], bridge: Callable[[], list[str]], env: dict[str, str]
) -> Iterator[tuple[LoggedProcess, Probe]]:
    """The vehicles, then the bridge (or bridge host) process of command ``bridge()`` (built once
    the vehicles run: their ports are known then; in a session of its own, as ``formation
    launch`` starts it) and a :class:`Probe`, all running; afterwards the bridge's output must
    hold no traceback."""
    with contextlib.ExitStack() as running:
        for vehicle in vehicles:
            running.enter_context(vehicle)
        process = LoggedProcess(bridge(), env=env, new_session=True)
        rclpy.init()
        try:
            with process:
                probe = Probe()
                try:
                    yield process, probe
                finally:
                    probe.node.destroy_node()
        finally:
            rclpy.try_shutdown()
    assert "Traceback" not in process.output, process.output


@pytest.mark.realtime  # the vehicle, the bridge and this probe run in wall-clock time: alone on the machine
def test_bridge_flies_the_vehicle(ros_env, tmp_path):
    key = tmp_path / "uav.key"
    key.write_bytes(bytes(range(100, 132)))  # both ends sign: the bridge's signing_key parameter is exercised
    args = ["--sysid", str(AGENT), "--initial", "0,0,1200,40,90deg", "--signing-key", str(key)]
    vehicle = VehicleProcess(args, duration=60, env=ros_env)
    # vehicle_state at 20 Hz from the vehicle's 50 Hz telemetry (RateGate)
    params = ("setpoint_timeout:=0.3", "rate:=50.0", "state_rate:=20.0", f"signing_key:={key}")
    with flying([vehicle], lambda: bridge_cmd(vehicle.port, *params), ros_env) as (bridge, probe):
        vehicle.wait_for(r"mode GUIDED", 15.0)
        vehicle.wait_for(r"\barmed\b", 5.0)
        assert probe.spin_until(lambda: len(probe.states) >= 5, 10.0), bridge.output
        _, s = probe.states[-1]
        assert s.agent_id == AGENT and s.header.frame_id == "map"
        assert s.position.z == pytest.approx(1200.0, abs=60.0)
        v = np.array((s.velocity.x, s.velocity.y, s.velocity.z))
        assert abs(v[0]) < 3.0 and v[1] == pytest.approx(40.0, abs=3.0), v  # heading north (+y)

        # vehicle_state is stamped when the vehicle measured it (its SYSTEM_TIME dates the
        # telemetry), not when the bridge got it: a bridge stopped for 0.4 s publishes the oldest
        # telemetry queued meanwhile, dated 0.4 s back (stamped on arrival: 16 m off across the
        # stop and 0.1-0.25 m between the other states; dated by the vehicle's clock: 0.00 m)
        probe.spin(1.2)  # the vehicle's SYSTEM_TIME comes once a second
        before = len(probe.states)
        os.kill(bridge.proc.pid, signal.SIGSTOP)
        time.sleep(0.4)
        os.kill(bridge.proc.pid, signal.SIGCONT)
        probe.spin(1.0)
        straight = [m for _, m in probe.states[before - 3 :]]
        stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in straight])
        y, vy = (np.array([getattr(m, f).y for m in straight]) for f in ("position", "velocity"))
        assert np.diff(stamps).max() > 0.3, np.diff(stamps)  # the stop is in the stamps
        flown = np.abs(np.diff(y) - 0.5 * (vy[1:] + vy[:-1]) * np.diff(stamps))
        assert flown.max() < 0.05, f"distance flown between states against their stamps: {flown.round(2)}"

        # command a left turn with a gentle climb: u = west + up
        u = np.array((-1.5, 0.0, 0.4))
        t_cmd = time.monotonic()
        probe.spin(3.5, u)
        sps = [m for t, m in probe.setpoints if t > t_cmd + 0.5]
        assert len(sps) > 50, f"{len(sps)} attitude setpoints in 3 s; bridge log:\n{bridge.output}"
        last = sps[-1]
        np.testing.assert_allclose(
            (last.commanded_acceleration.x, last.commanded_acceleration.y, last.commanded_acceleration.z), u
        )
        assert last.agent_id == AGENT and not last.saturated
        assert last.bank_angle < 0.0, "a left turn is a negative (left wing down) roll"
        assert 0.0 < last.thrust_normalized < 1.0 and last.load_factor > 1.0
        assert last.airspeed == pytest.approx(40.0, abs=5.0)
        # the vehicle accelerates at u (measured from its telemetry), within the loop's latency
        accel = np.array(
            [(m.acceleration.x, m.acceleration.y, m.acceleration.z) for t, m in probe.states if t > t_cmd + 1.5]
        )
        assert len(accel) > 25
        # at most state_rate vehicle states a second, each the telemetry sample just received
        window = [t for t, _ in probe.states if t_cmd + 0.5 < t <= t_cmd + 3.5]
        assert len(window) <= 20.0 * 3.0 * 1.1 + 1, f"{len(window)} vehicle states in 3 s at state_rate 20 Hz"
        assert len(window) >= 20.0 * 3.0 * 0.5, f"only {len(window)} vehicle states in 3 s"
        mean = accel.mean(axis=0)
        assert np.max(np.abs(mean - u)) < 0.15, f"mean acceleration {mean} vs commanded {u}"
        assert all(m.status == AgentState.STATUS_OK for t, m in probe.states if t > t_cmd + 1.5)

        # commands stop: the bridge stops the setpoints, the vehicle's failsafe takes over
        n_sp = len(probe.setpoints)
        t_stop = time.monotonic()
        probe.spin(1.5)
        late = [t for t, _ in probe.setpoints[n_sp:] if t > t_stop + 0.5]
        assert not late, "setpoints continued after setpoint_timeout"
        vehicle.wait_for("FAILSAFE: setpoint timeout", 3.0)
        assert probe.spin_until(lambda: probe.states[-1][1].status == AgentState.STATUS_DEGRADED, 3.0), (
            "vehicle_state not DEGRADED during the vehicle failsafe"
        )
    assert "GUIDED acknowledged" in bridge.output and "arming acknowledged" in bridge.output
    assert "signing on" in bridge.output and "signing on" in vehicle.output
    assert vehicle.stats()["unsigned"] == 0 and vehicle.stats()["bad_signature"] == 0


def test_bridge_rejects_bad_parameters(ros_env):
    with LoggedProcess(bridge_cmd(14999, "connection:=tcp:127.0.0.1:5760"), env=ros_env) as bad:
        bad.proc.wait(20)
        assert bad.proc.returncode == 2
        bad.wait_for(r"bridge: error: connection 'tcp:127.0.0.1:5760'", 5.0)


@pytest.mark.realtime
def test_the_aircraft_leaves_its_start_when_the_swarm_clock_starts(ros_env):
    """``setpoints_on_mission`` in real time: the frozen vehicle stays at its start until the
    virtual leader's first sample, then flies at once on a zero-acceleration setpoint, before
    any command of its agent (so all aircraft of a swarm leave together at t = 0)."""
    vehicle = VehicleProcess(
        ["--sysid", str(AGENT), "--initial", "0,0,1200,40,90deg", "--freeze-until-setpoint"], duration=60, env=ros_env
    )
    with flying([vehicle], lambda: bridge_cmd(vehicle.port, "setpoints_on_mission:=true"), ros_env) as (bridge, probe):
        clock = probe.node.create_publisher(VirtualLeaderState, names.VIRTUAL_LEADER, qos.STREAM)
        bridge.wait_for("arming acknowledged", 15.0)  # (a frozen vehicle logs its events once released)
        probe.spin(1.5)  # armed in GUIDED, the clock not started: no setpoint, still frozen
        # (the probe's reader may match the bridge's vehicle_state writer later than that)
        assert probe.spin_until(lambda: bool(probe.states), 20.0), bridge.output
        assert not probe.setpoints and "released from the start point" not in vehicle.output
        assert probe.states[-1][1].position.y == pytest.approx(0.0, abs=1e-6)
        start = VirtualLeaderState()
        start.header.frame_id = "map"
        t_clock = time.monotonic()
        clock.publish(start)
        assert probe.spin_until(lambda: bool(probe.setpoints), 5.0), bridge.output
        vehicle.wait_for("released from the start point", 3.0)
        first = probe.setpoints[0][1]
        a = first.commanded_acceleration
        assert (a.x, a.y, a.z) == (0.0, 0.0, 0.0)  # no agent command yet: straight and level
        assert probe.spin_until(lambda: probe.states[-1][1].position.y > 20.0, 5.0)
        moving = next(t for t, m in probe.states if m.position.y > 1e-3)
        assert moving - t_clock < 1.0, f"the aircraft left {moving - t_clock:.2f} s after the clock started"


@pytest.mark.realtime
def test_a_bridge_host_hears_the_clock_once_and_releases_all_its_aircraft(ros_env):
    """A host of K bridges holds one clock subscription, not K (mavlink_bridge.clock_start): its
    first sample releases every aircraft of the host, and later samples release nothing more."""
    ids = (AGENT, AGENT + 1)
    base = 20000 + 100 * (int(os.environ["ROS_DOMAIN_ID"]) % 100)  # as formation launch numbers its ports
    vehicles = [
        VehicleProcess(
            [
                *("--sysid", str(i), "--initial", f"{100 * i},0,1200,40,90deg", "--freeze-until-setpoint"),
                *("--listen", f"udp:127.0.0.1:{base + i}"),
            ],
            duration=60,
            env=ros_env,
        )
        for i in ids
    ]
    host_cmd = [sys.executable, "-m", "mavlink_bridge.host", "--agents", f"{ids[0]}-{ids[1]}"]
    host_cmd += ["--port-base", str(base), "--ros-args", "-p", "setpoints_on_mission:=true"]
    with flying(vehicles, lambda: host_cmd, ros_env) as (host, probe):
        clock = probe.node.create_publisher(VirtualLeaderState, names.VIRTUAL_LEADER, qos.STREAM)
        deadline = time.monotonic() + 20.0
        while host.output.count("arming acknowledged") < 2 and time.monotonic() < deadline:
            rclpy.spin_once(probe.node, timeout_sec=0.05)
        assert host.output.count("arming acknowledged") == 2, host.output
        while probe.node.count_subscribers(names.VIRTUAL_LEADER) == 0 and time.monotonic() < deadline:
            rclpy.spin_once(probe.node, timeout_sec=0.05)
        end = time.monotonic() + 1.0  # discovery of a second reader, if any, comes within this
        while time.monotonic() < end:
            rclpy.spin_once(probe.node, timeout_sec=0.05)
        assert probe.node.count_subscribers(names.VIRTUAL_LEADER) == 1  # the host's one, for both bridges
        for k in range(3):
            sample = VirtualLeaderState()
            sample.header.frame_id = "map"
            sample.header.stamp.nanosec = k * 100_000_000
            clock.publish(sample)
            rclpy.spin_once(probe.node, timeout_sec=0.1)
        for vehicle in vehicles:
            vehicle.wait_for("released from the start point", 5.0)
        time.sleep(0.5)
        heard = [line for line in host.output.splitlines() if "the swarm's clock runs" in line]
        assert len(heard) == 2 and all("virtual-leader t = 0.00 s" in line for line in heard), heard
        # two bridges in one process: the CPU weight of two processes (formation_core.priority)
        assert autogroup_nice(host.proc.pid) == nice_for_shares(2) or not autogroups_enabled(), host.output
