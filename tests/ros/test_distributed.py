"""The distributed system as separate OS processes: lockstep equals the batch simulator,
the topic graph is what docs/architecture.md says, a sudden obstacle injected through the service
is avoided, a killed follower is dropped while the others fly on, and real time tracks like the
batch run. Every test runs `formation launch` in its own ROS domain."""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from launch_support import SCENARIOS
from launch_support import domain_for as _domain
from launch_support import launch as _launch
from launch_support import write_scenario as _write

pytestmark = pytest.mark.ros


def _contrast_mapping(**changes) -> dict:
    mapping = yaml.safe_load((SCENARIOS / "contrast.yaml").read_text())
    mapping.update(changes)
    return mapping


def _environ(pid: str) -> bytes:
    try:
        return Path(f"/proc/{pid}/environ").read_bytes()
    except OSError:
        return b""


def _cmdline(pid: str) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def _watch_nodes(domain: int, stop: threading.Event, found: dict) -> None:
    """Runs next to a swarm: the (name, namespace) pairs of the graph once every agent is seen."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("node_watcher", context=ctx)
    try:
        while not stop.is_set():
            found["nodes"] = set(node.get_node_names_and_namespaces())
            if found["nodes"] >= EXPECTED_NODES:
                break
            time.sleep(0.2)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


@pytest.mark.parametrize("per_process", [1, 3], ids=["one-agent-per-process", "three-agents-per-process"])
def test_lockstep_processes_reproduce_the_batch_simulator(tmp_path: Path, per_process: int) -> None:
    from formation_core.record_io import load_trajectory
    from formation_core.scenario import load_scenario
    from formation_core.simulator import simulate

    # phase3.yaml itself (the distributed system's acceptance run): random start, three obstacles, 400 steps;
    # also with three agents per process (--agents-per-process, shared inputs).
    path = SCENARIOS / "phase3.yaml"
    domain = _domain(1 if per_process == 1 else 4)
    stop, found = threading.Event(), {}
    watcher = threading.Thread(target=_watch_nodes, args=(domain, stop, found))
    if per_process > 1:
        watcher.start()
    try:
        run = _launch(path, tmp_path / "run", domain, "--agents-per-process", str(per_process))
    finally:
        stop.set()
        if watcher.is_alive():
            watcher.join(timeout=30)
    assert run.returncode == 0, run.stderr[-3000:]
    if per_process > 1:  # the same graph: node "agent" in /uav1 ... /uav7, one process per 3 of them
        assert found["nodes"] >= EXPECTED_NODES, found.get("nodes")
    record = load_trajectory(tmp_path / "run" / "trajectory.npz")
    batch = simulate(load_scenario(path), "proposed")
    assert record.p.shape == batch.p.shape
    np.testing.assert_allclose(record.p, batch.p, rtol=0, atol=1e-6)
    np.testing.assert_allclose(record.p_star, batch.p_star, rtol=0, atol=1e-6)
    assert np.abs(record.p - batch.p).max() < 1e-6
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    # planner, virtual leader, obstacle server, 7 agents (or 3 agent hosts: uav1-3, uav4-6, uav7)
    assert metrics["processes"] == (10 if per_process == 1 else 6)
    assert metrics["steps"] == 400 and metrics["collisions"] == 0
    # Nothing left behind: no process of this run survives it, and the run never used DDS shared
    # memory (UDP transport only), so no /dev/shm segment can be left either.
    leftovers = [
        pid
        for pid in os.listdir("/proc")
        if pid.isdigit() and f"ROS_DOMAIN_ID={domain}".encode() in _environ(pid) and b"agent_node" in _cmdline(pid)
    ]
    assert not leftovers, f"processes of the run still alive: {leftovers}"
    from formation_bringup.commands.launch import run_environment

    saved = os.environ.get("FASTDDS_BUILTIN_TRANSPORTS")
    os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = "SHM"  # even a user's shared-memory setting is overridden
    try:
        assert run_environment(domain)["FASTDDS_BUILTIN_TRANSPORTS"] == "UDPv4"
    finally:
        if saved is None:
            os.environ.pop("FASTDDS_BUILTIN_TRANSPORTS", None)
        else:
            os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = saved


def test_lockstep_flies_the_3d_scenario_as_the_batch_simulator(tmp_path: Path) -> None:
    """scenarios/phase3_3d.yaml (d = 3, 8 agents, 4 non-coplanar leaders): the messages carry the
    third axis (states, nominal, maneuver, virtual leader) and the agents' compiled 3-D step gives
    the batch record (the whole 240 steps: 2.1e-12 m observed). Its first 14 s keep the test
    short: the gathering from the random start, the 15 m climb and the formation standing up
    (z extent 20 -> 36 m) up to the walls; the passage itself is the batch tests'."""
    from formation_core.record_io import load_trajectory
    from formation_core.scenario import load_scenario
    from formation_core.simulator import simulate

    mapping = yaml.safe_load((SCENARIOS / "phase3_3d.yaml").read_text())
    mapping["duration"] = 14.0
    path = _write(tmp_path, "phase3_3d", mapping)
    run = _launch(path, tmp_path / "run", _domain(5))
    assert run.returncode == 0, run.stderr[-3000:]
    record = load_trajectory(tmp_path / "run" / "trajectory.npz")
    batch = simulate(load_scenario(path), "proposed")
    assert record.p.shape == batch.p.shape == (141, 8, 3)
    np.testing.assert_allclose(record.p, batch.p, rtol=0, atol=1e-6)
    np.testing.assert_allclose(record.p_star, batch.p_star, rtol=0, atol=1e-6)
    assert np.ptp(record.p[-1, :, 2]) > 30.0  # the third axis flown, not dropped
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["steps"] == 140 and metrics["collisions"] == 0


EXPECTED_TOPICS = {
    "/formation/nominal": "formation_msgs/msg/NominalFormation",
    "/formation/maneuver": "formation_msgs/msg/ManeuverPlan",
    "/formation/affine": "formation_msgs/msg/AffineTransform",
    "/formation/virtual_leader": "formation_msgs/msg/VirtualLeaderState",
    "/formation/obstacles": "formation_msgs/msg/ObstacleArray",
    "/formation/markers": "visualization_msgs/msg/MarkerArray",
    "/formation/metrics": "formation_msgs/msg/FormationMetrics",
    "/clock": "rosgraph_msgs/msg/Clock",
    **{f"/uav{i}/state": "formation_msgs/msg/AgentState" for i in range(1, 8)},
    **{f"/uav{i}/cmd_accel": "formation_msgs/msg/AccelCommand" for i in range(1, 8)},
}


EXPECTED_NODES = {("affine_planner", "/"), ("virtual_leader", "/"), ("obstacle_server", "/")} | {
    ("agent", f"/uav{i}") for i in range(1, 8)
}


def _graph_and_injection(domain: int, stop: threading.Event, found: dict, keys: Path) -> None:
    """Runs in the test process next to the swarm: checks the graph, injects an obstacle (a call
    signed with the operator key of the run's keystore ``keys``, as ``formation obstacle --keys``)."""
    import rclpy
    from formation_ros.signed_services import operator_signer, sign_request
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from formation_msgs.msg import AgentState, Obstacle
    from formation_msgs.srv import AddObstacle

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("graph_checker", context=ctx)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    latest: dict[int, AgentState] = {}
    node.create_subscription(AgentState, "/uav1/state", lambda m: latest.__setitem__(1, m), 10)
    client = node.create_client(AddObstacle, "/formation/add_obstacle")
    try:
        deadline = time.monotonic() + 90.0
        while time.monotonic() < deadline and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
            topics = dict(node.get_topic_names_and_types())
            names = set(node.get_node_names_and_namespaces())  # (name, namespace): 7 "agent"s
            discovered = all(t in topics for t in EXPECTED_TOPICS) and names >= EXPECTED_NODES
            if 1 in latest and latest[1].step > 20 and discovered:
                break  # discovery of 10+ processes can take seconds on a loaded machine: wait for all
        found["topics"] = {k: v for k, v in node.get_topic_names_and_types()}
        found["nodes"] = set(node.get_node_names_and_namespaces())
        qos = {}
        for topic in ("/formation/nominal", "/formation/obstacles", "/formation/maneuver", "/uav1/state"):
            infos = node.get_publishers_info_by_topic(topic)
            qos[topic] = [(i.qos_profile.reliability, i.qos_profile.durability) for i in infos]
        found["qos"] = qos
        found["reliable"], found["transient"] = ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL
        # Drop a sudden obstacle onto uav1's path: uav1 is the only agent on its row (y = 0) and
        # flies p1*(t) = (20 + 40 t, 0). The obstacle sits where uav1 will be 6 s (sim time) from
        # now and appears 2.5 s from now — scheduled in sim time, so a loaded machine (a slower
        # lockstep) cannot make it arrive too late.
        s = latest[1]
        t_now = s.header.stamp.sec + s.header.stamp.nanosec * 1e-9
        ahead = np.array([20.0 + 40.0 * (t_now + 6.0), 1.5])  # 1.5 m off its line (see issue note)
        req = AddObstacle.Request()
        req.obstacle = Obstacle(
            id="injected",
            shape=Obstacle.SHAPE_CIRCLE,
            geometry=[float(ahead[0]), float(ahead[1]), 3.0],
            appear_at=t_now + 2.5,
            vanish_at=float("inf"),
        )
        assert client.wait_for_service(timeout_sec=20.0)
        sign_request(req, "/formation/add_obstacle", operator_signer(str(keys)))
        future = client.call_async(req)
        while not future.done():
            executor.spin_once(timeout_sec=0.1)
        found["add"] = future.result()
        found["injected_at_step"] = int(s.step)
        found["center"] = ahead
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def test_graph_sudden_obstacle_and_killed_follower(tmp_path: Path) -> None:
    from formation_core.record_io import load_trajectory

    # 30 s straight flight at 40 m/s in the nominal shape, capped at 10 steps per wall second so
    # the test has time to discover the whole graph and drop an obstacle in before uav6 (whose
    # topics the graph check expects) is killed, 12 s into the flight.
    mapping = _contrast_mapping(
        name="injection",
        duration=30.0,
        maneuver=[
            {"t": 0.0, "A": [[10, 0], [0, 10]], "b": [0, 0]},
            {"t": 30.0, "A": [[10, 0], [0, 10]], "b": [1200, 0]},
        ],
        initial={
            "positions": (10.0 * np.array(_contrast_mapping()["formation"]["nominal"])).tolist(),
            "velocities": [[40.0, 0.0]] * 7,
        },
        obstacles=[],
    )
    path = _write(tmp_path, "injection", mapping)
    from formation_ros.keys import create_keystore, swarm_members

    keys = tmp_path / "keys"  # the run's keystore: the test holds its operator key
    create_keystore(keys, swarm_members(7), scenario="injection")
    domain = _domain(2)
    stop = threading.Event()
    found: dict = {}
    checker = threading.Thread(target=_graph_and_injection, args=(domain, stop, found, keys))
    checker.start()
    try:
        run = _launch(
            path, tmp_path / "run", domain, "--max-rate", "10", "--kill", "uav6@12", "--keys", str(keys), timeout=300
        )
    finally:
        stop.set()
        checker.join(timeout=60)
    assert run.returncode == 0, run.stderr[-3000:]

    # The graph: names and types of docs/architecture.md, QoS on purpose.
    topics = found["topics"]
    for topic, typ in EXPECTED_TOPICS.items():
        assert topic in topics and typ in topics[topic], f"{topic}: {topics.get(topic)}"
    for latched in ("/formation/nominal", "/formation/obstacles", "/formation/maneuver"):
        assert found["qos"][latched] == [(found["reliable"], found["transient"])], latched
    assert all(rel == found["reliable"] for rel, _ in found["qos"]["/uav1/state"])
    names = found["nodes"]
    assert names >= EXPECTED_NODES

    # The sudden obstacle was accepted, reached the swarm, and uav1 flew around it.
    assert found["add"].success, found["add"].message
    record = load_trajectory(tmp_path / "run" / "trajectory.npz")
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["collisions"] == 0
    injected = next(o for o in record.obstacles if o.id == "injected")
    k0 = found["injected_at_step"]
    clearance = injected.signed_distance(record.p[k0:, 0, :2])
    assert clearance.min() > record.agent_radius, "uav1 hit the injected obstacle"
    deviation = np.abs(record.p[k0:, 0, 1] - record.p_star[k0:, 0, 1]).max()
    assert deviation > 1.0, "uav1 did not change its path for the obstacle"

    # uav6 was killed: dropped (lost) while the six others flew to the end of the scenario.
    assert metrics["steps"] == 300
    assert record.crashed[-1, 5]
    others = [0, 1, 2, 3, 4, 6]
    lost_at = {f"uav{i + 1}": int(np.argmax(record.crashed[:, i])) for i in others if record.crashed[-1, i]}
    why = {k: metrics.get(k) for k in ("faults", "leaderless", "missing_samples", "refused_by_monitor", "alarms")}
    assert not lost_at, (f"lost from step {lost_at}", why, run.stderr[-6000:])
    final_error = np.linalg.norm(record.p[-1] - record.p_star[-1], axis=1)[[0, 1, 2, 3, 4, 6]]
    assert final_error.max() < record.tracking_tolerance
    assert "uav6 exited with status -9" in run.stderr


@pytest.mark.realtime
def test_realtime_contrast_flies_and_reports(tmp_path: Path) -> None:
    """Real time (10 Hz wall-clock timers) on contrast.yaml: the real-time acceptance criterion, no collision
    and a track accuracy within 3 points of the batch run.

    Measured on this 2-core machine: 98.64-98.96 % against the batch 98.86 % in 6 of 6 runs at
    load averages 4-13 (docs/results.md). Real time depends on the machine: an agent process
    that starts late is held at its first state by the recorder (formation_ros.flight_log),
    not counted as lost, which was the cause of the one earlier failing run.
    """
    from formation_core.metrics import compute_metrics
    from formation_core.record_io import load_trajectory
    from formation_core.scenario import load_scenario
    from formation_core.simulator import simulate

    run = _launch(SCENARIOS / "contrast.yaml", tmp_path / "run", _domain(3), "--mode", "realtime", timeout=400)
    assert run.returncode == 0, run.stderr[-3000:]
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    batch = compute_metrics(simulate(load_scenario(SCENARIOS / "contrast.yaml"), "proposed"))
    assert metrics["mode"] == "realtime" and metrics["sim_time_s"] >= 39.0
    assert metrics["collisions"] == 0
    assert metrics["track_accuracy_pct"] >= batch["track_accuracy_pct"] - 3.0, (metrics, batch)
    # no fault in a flight without one: no process died, and no planner "silent" to the end (it
    # answers a moment after the virtual leader's last sample); a sample a best-effort link lost
    # on a loaded machine is reported as a one-step silence, which it is for the record
    assert not [f for f in metrics["faults"] if f["kind"] == "process_exited"], metrics["faults"]
    assert not [f for f in metrics["faults"] if f["kind"] == "planner_silent" and f["until_s"] is None], metrics[
        "faults"
    ]
    record = load_trajectory(tmp_path / "run" / "trajectory.npz")
    assert record.p.shape[0] >= 380  # at most a few ticks lost on best-effort links
