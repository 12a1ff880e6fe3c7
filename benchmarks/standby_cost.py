"""What a following standby costs, two code versions side by side in the same run (no flight).

    python benchmarks/standby_cost.py --domain 175 [--before REV] [--seconds 30] [--mode realtime]

Starts a standby planner and a standby virtual leader (``replicas:=2 replica:=1``, real-time
``takeover_timeout`` 0.3 s as ``formation launch --replicas 2 --mode realtime`` gives them, or
``--takeover-timeout``) of
this tree and, beside them, the same two of git revision ``REV`` (default ``HEAD``: the
committed code, extracted to a temporary directory that goes first on ``PYTHONPATH``), and plays
the active replicas to all four at once from this process: the latched maneuver, then every dt a
virtual-leader sample and the planner's answer to it (unsigned, term 0). Measured from
``/proc/PID/stat`` (user + system CPU): each process's start-up (from its start to the first
sample it could follow) and its cores while following, over ``--seconds``. The four processes
see the same load, so the ratio of each version's following cost is robust to the machine's
load; the absolute figures are not. Not measured here: the agents' states (a standby holds them
undecoded, :class:`formation_ros.auth.Deferral`, the same in both versions) and the Ed25519
checks of signed messages (the same in both).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import proc_cpu, ros_env

ROOT = Path(__file__).resolve().parents[1]
#: the packages whose code differs between versions (the standby nodes)
PACKAGES = ("affine_planner_node", "virtual_leader_node")
MODULES = {"planner": "affine_planner_node.node", "virtual_leader": "virtual_leader_node.node"}


def extract(rev: str, into: Path) -> Path:
    """The standby nodes' packages at ``rev`` (git archive) under ``into``; returns the PYTHONPATH entry."""
    for pkg in PACKAGES:
        archive = subprocess.run(
            ["git", "-C", str(ROOT), "archive", rev, f"src/{pkg}/{pkg}"], check=True, capture_output=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into / "src"


def start(
    module: str, scenario: Path, mode: str, takeover: float, env: dict[str, str], pythonpath: Path | None
) -> subprocess.Popen:
    env = dict(env)
    if pythonpath is not None:
        entries = [str(pythonpath / pkg) for pkg in PACKAGES]
        env["PYTHONPATH"] = os.pathsep.join([*entries, env.get("PYTHONPATH", "")])
    args = ["-p", f"scenario:={scenario}", "-p", f"mode:={mode}", "-p", "replicas:=2", "-p", "replica:=1"]
    args += ["-p", f"takeover_timeout:={takeover!r}"]
    return subprocess.Popen(
        [sys.executable, "-m", module, "--ros-args", *args],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def play_active(scenario: Path, seconds: float, procs: dict[str, subprocess.Popen], domain: int) -> dict:
    """Publish what the active replicas would, every dt, for ``seconds``; CPU of ``procs`` at the
    first sample and at the end."""
    os.environ.update(ros_env(domain))
    import numpy as np
    import rclpy
    from formation_core.scenario import load_scenario

    from formation_msgs.msg import AffineKeyframe, AffineTransform, ManeuverPlan, VirtualLeaderState
    from formation_ros import names, qos

    sc = load_scenario(scenario)
    rclpy.init()
    node = rclpy.create_node("standby_cost_active")
    maneuver = ManeuverPlan()
    maneuver.dimension = sc.dim
    for kf in sc.keyframes:
        frame = AffineKeyframe()
        frame.t, frame.a, frame.b = float(kf.t), np.ravel(kf.A).tolist(), np.ravel(kf.b).tolist()
        maneuver.keyframes.append(frame)
    node.create_publisher(ManeuverPlan, names.MANEUVER, qos.LATCHED).publish(maneuver)
    vl = node.create_publisher(VirtualLeaderState, names.VIRTUAL_LEADER, qos.STREAM)
    affine = node.create_publisher(AffineTransform, names.AFFINE, qos.STREAM)
    newer: dict[str, int] = {}  # messages of a term above 0 per topic: a standby took over
    for msg_type, topic in ((VirtualLeaderState, names.VIRTUAL_LEADER), (AffineTransform, names.AFFINE)):

        def count(m, topic: str = topic) -> None:
            if m.epoch:
                newer[topic] = newer.get(topic, 0) + 1

        node.create_subscription(msg_type, topic, count, 10)
    t0 = time.monotonic()
    while vl.get_subscription_count() < len(procs) or affine.get_subscription_count() < len(procs) // 2:
        if time.monotonic() - t0 > 300.0:
            raise SystemExit("standby_cost: the standbys did not subscribe within 300 s")
        time.sleep(0.1)
    time.sleep(1.0)  # their latched maneuver
    started = {name: proc_cpu(p.pid) for name, p in procs.items()}
    begin = time.monotonic()
    k = 0
    while time.monotonic() - begin < seconds:
        msg = VirtualLeaderState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * int(sc.dt * 1e9), 10**9)
        msg.step, msg.maneuver_time, msg.speed_scale = k, k * sc.dt, 1.0
        msg.agents = list(range(1, sc.num_agents + 1))
        vl.publish(msg)
        answer = AffineTransform()
        answer.header = msg.header
        answer.step, answer.dimension = k, sc.dim
        answer.a_ddot, answer.b_ddot = [0.0] * sc.dim**2, [0.0] * sc.dim
        answer.a = np.eye(sc.dim).ravel().tolist()
        answer.b = [0.0] * sc.dim
        answer.a_dot = [0.0] * sc.dim**2
        answer.b_dot = [0.0] * sc.dim
        affine.publish(answer)
        k += 1
        while (left := begin + k * sc.dt - time.monotonic()) > 0.0:
            rclpy.spin_once(node, timeout_sec=left)
    span = time.monotonic() - begin
    ended = {name: proc_cpu(p.pid) for name, p in procs.items()}
    node.destroy_node()
    rclpy.try_shutdown()
    return {
        name: {"startup_s": started[name], "following_cores": (ended[name] - started[name]) / span}
        for name in procs
        if started[name] is not None and ended[name] is not None
    } | {"_samples": k, "_span_s": span, "_takeovers": newer}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--domain", type=int, required=True)
    ap.add_argument("--before", default="HEAD", help="git revision of the other version (default HEAD)")
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--mode", default="realtime", choices=("realtime", "lockstep"))
    ap.add_argument(
        "--takeover-timeout",
        type=float,
        default=0.3,
        help="the standbys' takeover_timeout [s] (0.3: formation launch's real-time value; a longer one keeps "
        "a loaded machine's stalls of this process from looking like a dead active)",
    )
    ap.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "contrast.yaml")
    args = ap.parse_args(argv)
    env = ros_env(args.domain)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # a stopped run still stops its standbys
    with tempfile.TemporaryDirectory() as tmp:
        old = extract(args.before, Path(tmp))
        procs: dict[str, subprocess.Popen] = {}
        try:
            for version, path in (("this tree", None), (args.before, old)):
                for name, module in MODULES.items():
                    procs[f"{name} ({version})"] = start(
                        module, args.scenario.resolve(), args.mode, args.takeover_timeout, env, path
                    )
            res = play_active(args.scenario.resolve(), args.seconds, procs, args.domain)
        finally:
            for p in procs.values():
                p.terminate()
            for p in procs.values():
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
    print(
        f"{res['_samples']} samples in {res['_span_s']:.1f} s, load {os.getloadavg()[0]:.2f}, "
        f"messages of a standby that took over: {res['_takeovers']} (none: every figure is a follower's)"
    )
    print(f"{'process':<36} {'start-up CPU [s]':>17} {'following [cores]':>18}")
    for name, row in res.items():
        if not name.startswith("_"):
            print(f"{name:<36} {row['startup_s']:>17.2f} {row['following_cores']:>18.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
