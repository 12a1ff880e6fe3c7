"""formation_msgs: every generated interface imports, serialises and crosses processes."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
MSG_DIR = ROOT / "src" / "formation_msgs" / "msg"
SRV_DIR = ROOT / "src" / "formation_msgs" / "srv"
MESSAGES = sorted(p.stem for p in MSG_DIR.glob("*.msg"))
SERVICES = sorted(p.stem for p in SRV_DIR.glob("*.srv"))


def test_interface_files_are_all_generated() -> None:
    """A fresh interpreter imports every .msg/.srv in the package (no stale build)."""
    code = textwrap.dedent(
        f"""
        import importlib
        msg = importlib.import_module("formation_msgs.msg")
        srv = importlib.import_module("formation_msgs.srv")
        missing = [n for n in {MESSAGES!r} if not hasattr(msg, n)]
        missing += [n for n in {SERVICES!r} if not hasattr(srv, n)]
        print("MISSING" if missing else "OK", missing)
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("OK"), out.stdout
    assert len(MESSAGES) >= 9 and len(SERVICES) >= 4


def _fill(msg: object, seed: float = 1.0) -> object:
    import array

    for name, typ in msg.get_fields_and_field_types().items():  # type: ignore[attr-defined]
        cur = getattr(msg, name)
        if typ in ("double", "float"):
            setattr(msg, name, seed * 1.25 + len(name))
        elif typ.startswith("uint") or typ.startswith("int"):
            setattr(msg, name, int(seed) + len(name) % 3)
        elif typ == "boolean":
            setattr(msg, name, True)
        elif typ == "string":
            setattr(msg, name, f"{name}-{seed}")
        elif typ.startswith("sequence<double") or typ.startswith("sequence<float"):
            setattr(msg, name, array.array("d", [seed, -2.5 * seed, math.pi]))
        elif typ.startswith("sequence<uint32"):
            setattr(msg, name, array.array("I", [1, 2, 3]))
        elif typ.startswith("sequence<uint8"):  # Auth.signature
            setattr(msg, name, bytes(range(64)))
        elif typ.startswith("sequence<"):
            elem_cls = _sequence_element_class(msg, name)
            setattr(msg, name, [_fill(elem_cls(), seed + 1), _fill(elem_cls(), seed + 2)])
        elif hasattr(cur, "get_fields_and_field_types"):
            _fill(cur, seed + 0.5)
    return msg


def _sequence_element_class(msg: object, name: str) -> type:
    import importlib

    typ = msg.get_fields_and_field_types()[name]  # type: ignore[attr-defined]
    inner = typ[len("sequence<") : -1]
    pkg, cls = inner.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), cls)


@pytest.mark.parametrize("name", MESSAGES)
def test_message_roundtrip_serialization(name: str) -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    import formation_msgs.msg as msgs

    cls = getattr(msgs, name)
    original = _fill(cls())
    data = serialize_message(original)
    back = deserialize_message(data, cls)
    assert back == original
    assert back != cls() or not cls.get_fields_and_field_types()


@pytest.mark.parametrize("name", SERVICES)
def test_service_roundtrip_serialization(name: str) -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    import formation_msgs.srv as srvs

    srv = getattr(srvs, name)
    for part in (srv.Request, srv.Response):
        original = _fill(part())
        assert deserialize_message(serialize_message(original), part) == original


PUBLISHER = textwrap.dedent(
    """
    import sys, time
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy
    from formation_msgs.msg import AgentState
    rclpy.init()
    node = rclpy.create_node("test_publisher")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = node.create_publisher(AgentState, "/uav4/state", qos)
    msg = AgentState()
    msg.agent_id = 4
    msg.role = AgentState.ROLE_FOLLOWER
    msg.position.x, msg.position.y = 12.5, -3.25
    msg.velocity.x = 45.0
    msg.apf_force = 0.75
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and pub.get_subscription_count() == 0:
        rclpy.spin_once(node, timeout_sec=0.05)
    for k in range(50):
        msg.step = k
        pub.publish(msg)
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.shutdown()
    """
)


def test_publish_receive_across_processes(tmp_path: Path) -> None:
    """A message published by one OS process is received intact by another."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from formation_msgs.msg import AgentState

    script = tmp_path / "pub.py"
    script.write_text(PUBLISHER)
    rclpy.init()
    try:
        node = rclpy.create_node("test_subscriber")
        got: list[AgentState] = []
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(AgentState, "/uav4/state", got.append, qos)
        proc = subprocess.Popen([sys.executable, str(script)])
        try:
            import time

            deadline = time.monotonic() + 40.0
            while time.monotonic() < deadline and not got:
                rclpy.spin_once(node, timeout_sec=0.1)
        finally:
            proc.wait(timeout=60)
        assert proc.returncode == 0
        assert got, "no AgentState received from the other process"
        msg = got[0]
        assert msg.agent_id == 4
        assert msg.role == AgentState.ROLE_FOLLOWER
        assert (msg.position.x, msg.position.y, msg.velocity.x, msg.apf_force) == (12.5, -3.25, 45.0, 0.75)
        node.destroy_node()
    finally:
        rclpy.shutdown()
