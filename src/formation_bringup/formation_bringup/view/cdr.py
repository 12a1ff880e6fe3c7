"""The fields of an ``AgentState`` read straight from its CDR bytes (the view's hot path).

The view decodes every agent's state (7 aircraft at 10 Hz: 70 messages per second) only to
place it in the scene; rclpy's ``deserialize_message`` builds the whole message for that (the
header, three vectors, the ``Auth`` block with its signature: eight Python objects and their
setters' checks) and took about half of the view's Python time per message. This module reads
the header stamp, the id, role, status, step and the three vectors with two ``struct`` calls
and validates them with ``formation_ros.convert.agent_sample_from_fields``, the checks and the
errors ``agent_state_from_msg`` gives a deserialized message.

Layout (``formation_msgs/msg/AgentState``, plain CDR / XCDR1 as rmw_fastrtps writes it, after
the 4-byte encapsulation header; primitives aligned to their size from the end of that header):
``int32 sec, uint32 nanosec`` (header.stamp), ``uint32 n`` + n bytes (header.frame_id with its
NUL), ``uint32 agent_id, uint8 role, uint8 status``, ``uint64 step`` (8-aligned), then the
position, velocity and acceleration (3 float64 each) and ``float64 apf_force``; the ``Auth`` block
that follows is not read (formation_ros.auth verified it at the swarm's receivers; the view draws).
Any other encapsulation (big-endian, XCDR2) returns ``None``: the caller deserializes with rclpy.
"""

from __future__ import annotations

import struct

from formation_ros.convert import AgentSample, agent_sample_from_fields

_CDR_LE = b"\x00\x01"  # encapsulation kind CDR_LE (XCDR1, little endian), options follow
_STAMP_AND_FRAME_LEN = struct.Struct("<iII")  # header.stamp.sec, .nanosec, len(header.frame_id) + 1
_ID_ROLE_STATUS = struct.Struct("<IBB")
_STEP_AND_VECTORS = struct.Struct("<Q10d")  # step, position, velocity, acceleration, apf_force
_BODY = 4  # encapsulation header: alignment counts from here


def agent_state_sample(raw: bytes, dim: int, max_id: int | None = None) -> AgentSample | None:
    """The validated :class:`AgentSample` of a serialized ``AgentState``, or ``None`` when the
    bytes are not little-endian plain CDR (deserialize those with rclpy).

    Raises ``struct.error`` on truncated bytes and ``formation_ros.convert.BadMessage`` on
    invalid values (the same errors as ``agent_state_from_msg``)."""
    if raw[:2] != _CDR_LE:
        return None
    sec, nanosec, frame_len = _STAMP_AND_FRAME_LEN.unpack_from(raw, _BODY)
    rel = 12 + frame_len  # after header.frame_id, relative to the body
    rel = (rel + 3) & ~3  # uint32 agent_id
    agent_id, role, status = _ID_ROLE_STATUS.unpack_from(raw, _BODY + rel)
    rel = (rel + 6 + 7) & ~7  # uint64 step
    step, px, py, pz, vx, vy, vz, ax, ay, az, force = _STEP_AND_VECTORS.unpack_from(raw, _BODY + rel)
    return agent_sample_from_fields(
        agent_id, role, status, step, sec, nanosec, (px, py, pz), (vx, vy, vz), (ax, ay, az), force, dim, max_id
    )
