"""The view's CDR reader of agent states against rclpy's deserializer and the stack's converter.

Oracle: ``rclpy.serialization.serialize_message`` writes the bytes, and
``formation_ros.convert.agent_state_from_msg(deserialize_message(...))`` is what the view used
before reading the bytes itself; both paths must give the same sample or the same error."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

pytestmark = pytest.mark.ros


def _state(rng: np.random.Generator, frame_id: str, sender: str, signature: bytes):
    from formation_msgs.msg import AgentState

    m = AgentState()
    m.header.stamp.sec = int(rng.integers(0, 2**31 - 1))
    m.header.stamp.nanosec = int(rng.integers(0, 1_000_000_000))
    m.header.frame_id = frame_id
    m.agent_id = int(rng.integers(1, 8))
    m.role = int(rng.integers(0, 2))
    m.status = int(rng.integers(0, 3))
    m.step = int(rng.integers(0, 2**63 - 1))
    for vec, scale in ((m.position, 1e5), (m.velocity, 50.0), (m.acceleration, 5.0)):
        vec.x, vec.y, vec.z = (float(x) for x in rng.normal(0.0, scale, 3))
    m.apf_force = float(abs(rng.normal()))
    m.auth.sender, m.auth.sequence, m.auth.stamp_ns = sender, int(rng.integers(0, 2**40)), -5
    m.auth.signature = signature
    return m


def _both(msg, dim: int, max_id: int | None = 7):
    """(the CDR reader's outcome, the converter's outcome): a sample or the error's text."""
    from formation_bringup.view.cdr import agent_state_sample
    from formation_ros.convert import BadMessage, agent_state_from_msg
    from rclpy.serialization import deserialize_message, serialize_message

    from formation_msgs.msg import AgentState

    raw = serialize_message(msg)
    out = []
    for read in (
        lambda: agent_state_sample(raw, dim, max_id),
        lambda: agent_state_from_msg(deserialize_message(raw, AgentState), dim, max_id),
    ):
        try:
            out.append(read())
        except BadMessage as exc:
            out.append(f"BadMessage: {exc}")
    return out


def _same(a, b) -> None:
    assert not isinstance(a, str) and not isinstance(b, str), (a, b)
    for name in ("agent_id", "role", "status", "step", "t", "apf_force"):
        assert getattr(a, name) == getattr(b, name), name
    for name in ("p", "v", "a"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


@pytest.mark.parametrize("dim", [2, 3])
def test_reads_what_rclpy_deserializes(dim):
    """Every frame_id length (each alignment of the fields after it), with and without a signature."""
    rng = np.random.default_rng(dim)
    for n in range(0, 12):
        for sender, signature in (("", b""), ("uav3", bytes(range(64)))):
            fast, slow = _both(_state(rng, "m" * n, sender, signature), dim)
            _same(fast, slow)
            assert fast.p.shape == (dim,)


def test_bad_values_give_the_converters_errors():
    rng = np.random.default_rng(7)
    cases = {
        "agent_id": lambda m: setattr(m, "agent_id", 9),
        "role": lambda m: setattr(m, "role", 5),
        "status": lambda m: setattr(m, "status", 3),
        "position": lambda m: setattr(m.position, "x", math.nan),
        "velocity": lambda m: setattr(m.velocity, "y", 1e9),
        "apf_force": lambda m: setattr(m, "apf_force", -1.0),
    }
    for field, spoil in cases.items():
        msg = _state(rng, "map", "uav1", b"")
        spoil(msg)
        fast, slow = _both(msg, 3)
        assert isinstance(fast, str) and fast == slow, (field, fast, slow)
        assert field in fast


def test_unnormalised_stamp_and_truncated_bytes():
    from formation_bringup.view.cdr import agent_state_sample
    from formation_ros.convert import BadMessage
    from rclpy.serialization import serialize_message

    msg = _state(np.random.default_rng(1), "map", "", b"")
    raw = bytearray(serialize_message(msg))
    struct.pack_into("<I", raw, 8, 1_500_000_000)  # header.stamp.nanosec >= 1e9
    with pytest.raises(BadMessage, match="nanosec"):
        agent_state_sample(bytes(raw), 3, 7)
    with pytest.raises(struct.error):
        agent_state_sample(bytes(raw[:40]), 3, 7)


def test_other_encapsulations_are_left_to_rclpy():
    from formation_bringup.view.cdr import agent_state_sample
    from rclpy.serialization import serialize_message

    raw = bytearray(serialize_message(_state(np.random.default_rng(2), "map", "", b"")))
    raw[1] = 0x00  # CDR_BE
    assert agent_state_sample(bytes(raw), 3, 7) is None
