"""Hostile input: garbage bytes, truncated and corrupted frames, foreign systems. Nothing may raise or stop.

First the codec on its own (no sockets), then the vehicle process and the bridge's link
object on loopback: both keep running, answer valid traffic afterwards and count every drop.
"""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from mavlink_bridge.link import ATTITUDE_THRUST_MASK, MavCodec, MavlinkLink
from mavlink_bridge.process import VehicleProcess
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_bridge import frames

KEY = bytes(range(32))


def heartbeat_frame(codec: MavCodec) -> bytes:
    return codec.encode(
        codec.mav.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4)
    )


def setpoint_frame(codec: MavCodec, target: int, roll: float = 0.3) -> bytes:
    q = frames.euler_to_quaternion(roll, 0.05, 0.0)
    return codec.encode(
        codec.mav.set_attitude_target_encode(0, target, 1, ATTITUDE_THRUST_MASK, list(q), 0.0, 0.0, 0.0, 0.6)
    )


# --------------------------------------------------------------------------- codec, no sockets


def test_codec_resynchronises_inside_a_datagram():
    tx, rx = MavCodec(1, 1), MavCodec(255, 191)
    good = heartbeat_frame(tx)
    msgs = rx.decode_datagram(b"\x00\x13junk" + good + b"\x01\x02")
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
    assert rx.stats.counts["garbage"] == 2

    corrupted = bytearray(heartbeat_frame(tx))
    corrupted[-1] ^= 0xFF  # checksum byte
    msgs = rx.decode_datagram(bytes(corrupted) + heartbeat_frame(tx))
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
    assert rx.stats.counts["bad_crc"] == 1

    # a stray start marker claiming a long frame must not swallow the good frame behind it
    msgs = rx.decode_datagram(b"\xfd\xff\x00" + heartbeat_frame(tx))
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"]


def test_codec_truncated_frame_does_not_eat_the_next_datagram():
    tx, rx = MavCodec(1, 1), MavCodec(255, 191)
    frame = setpoint_frame(tx, 1)
    assert rx.decode_datagram(frame[:-7]) == []
    assert rx.stats.counts["truncated"] == 1
    assert [m.get_type() for m in rx.decode_datagram(setpoint_frame(tx, 1))] == ["SET_ATTITUDE_TARGET"]
    assert rx.decode_datagram(frame[:2]) == [] and rx.stats.counts["truncated"] == 2


def test_codec_unknown_message_id_and_bad_flags():
    tx, rx = MavCodec(1, 1), MavCodec(255, 191)
    frame = bytearray(heartbeat_frame(tx))
    frame[7:10] = (0xAB, 0xCD, 0x0E)  # message id no dialect has
    assert rx.decode_datagram(bytes(frame)) == []
    assert rx.stats.counts["unknown"] == 1
    frame = bytearray(heartbeat_frame(tx))
    frame[2] = 0x80  # unknown incompat flag
    assert rx.decode_datagram(bytes(frame)) == []
    assert rx.stats.counts["invalid"] == 1


def test_codec_fuzz_never_raises():
    rng = np.random.default_rng(3)
    tx, rx = MavCodec(1, 1), MavCodec(255, 191)
    good = 0
    for i in range(3000):
        frame = bytearray(setpoint_frame(tx, 1) if i % 2 else heartbeat_frame(tx))
        kind = i % 5
        if kind == 0:
            data = rng.integers(0, 256, int(rng.integers(1, 300))).astype(np.uint8).tobytes()
        elif kind == 1:  # flip random bytes
            for _ in range(int(rng.integers(1, 4))):
                frame[int(rng.integers(0, len(frame)))] ^= int(rng.integers(1, 256))
            data = bytes(frame)
        elif kind == 2:  # cut
            data = bytes(frame[: int(rng.integers(0, len(frame)))])
        elif kind == 3:  # glue to junk
            data = rng.integers(0, 256, 20).astype(np.uint8).tobytes() + bytes(frame)
        else:
            data = bytes(frame)
        good += len(rx.decode_datagram(data))
    assert rx.stats.counts["error"] == 0
    assert good >= 1200  # every intact frame (kinds 3 and 4) decodes
    assert rx.stats.dropped > 1000


def test_codec_signing_rejects_and_counts():
    signer, wrong, plain = MavCodec(1, 1, key=KEY), MavCodec(1, 1, key=bytes(32), link_id=5), MavCodec(1, 1)
    rx = MavCodec(255, 191, key=KEY)
    assert len(rx.decode_datagram(heartbeat_frame(signer))) == 1
    assert rx.decode_datagram(heartbeat_frame(plain)) == []
    assert rx.decode_datagram(heartbeat_frame(wrong)) == []
    assert rx.stats.counts["unsigned"] == 1 and rx.stats.counts["bad_signature"] == 1
    # a forged frame with a far-future timestamp on the genuine stream must not lock the genuine sender out
    forger = MavCodec(1, 1, key=bytes(32))
    forger.mav.signing.link_id = signer.mav.signing.link_id
    forger.mav.signing.timestamp = signer.mav.signing.timestamp + 10**9
    assert rx.decode_datagram(heartbeat_frame(forger)) == []
    assert len(rx.decode_datagram(heartbeat_frame(signer))) == 1


# --------------------------------------------------------------------------- the vehicle process


def counters(link: MavlinkLink, since: float, timeout: float = 3.0) -> dict[str, float]:
    """The vehicle's NAMED_VALUE_INT counters, as sent after ``since`` (monotonic)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        link.poll(0.05)
        fresh = {k: v for k, (v, t) in link.named_values.items() if t > since}
        if "failsafe" in fresh:  # the last one of a batch
            return fresh
    raise AssertionError(f"no counters from the vehicle within {timeout} s; have {link.named_values}")


def test_vehicle_survives_garbage_truncation_and_foreign_systems():
    args = ["--sysid", "3", "--accept-sysid", "3", "--accept-sysid", "255", "--initial", "0,0,1500,40,0", "--armed"]
    with VehicleProcess(args, duration=60) as vehicle:
        link = MavlinkLink(vehicle.url, sysid=3, vehicle_sysid=3)
        foreign = MavCodec(77, 191)  # not accepted
        misaddressed = MavCodec(3, 191)  # accepted source, but addressed to system 9
        try:
            assert link.wait_heartbeat(5.0) is not None
            assert link.set_mode_guided(3.0) == mavlink.MAV_RESULT_ACCEPTED
            rng = np.random.default_rng(1)
            for i in range(20):
                junk = rng.integers(0, 256, 64).astype(np.uint8).tobytes()
                link.send_raw(junk.replace(b"\xfd", b"\x00").replace(b"\xfe", b"\x00"))
                link.send_raw(setpoint_frame(link.codec, 3)[: 10 + i % 20])
                link.send_raw(setpoint_frame(foreign, 3))
                link.send_raw(setpoint_frame(misaddressed, 9))
            time.sleep(0.2)
            # still alive and obeying valid traffic
            for _ in range(10):
                link.send_attitude_target(frames.euler_to_quaternion(-0.35, 0.05, 0.0), 0.6)
                link.poll(0.02)
            att = link.wait_message("ATTITUDE", 2.0, lambda m: abs(m.roll + 0.35) < 1e-3)
            assert att is not None, "vehicle stopped obeying setpoints after the garbage"
            c = counters(link, time.monotonic())
            assert c["garbage"] >= 20, c
            assert c["truncated"] >= 20, c
            assert c["foreign"] >= 40, c
            assert c["error"] == 0, c
            assert c["setpoints"] >= 10, c
            assert vehicle.running()
        finally:
            link.close()
    out = vehicle.output
    assert "dropped garbage" in out and "dropped truncated" in out and "dropped foreign" in out
    assert "Traceback" not in out


# --------------------------------------------------------------------------- the bridge's link


def test_link_survives_garbage_truncation_and_foreign_systems():
    link = MavlinkLink("udpin:127.0.0.1:0", sysid=4, vehicle_sysid=4)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle, stranger = MavCodec(4, 1), MavCodec(8, 1)
    dest = ("127.0.0.1", link.local_port)
    try:
        for i in range(30):
            sender.sendto(bytes([i, 0x55, 0xAA]) * 7, dest)
            sender.sendto(heartbeat_frame(vehicle)[: 5 + i % 8], dest)
            sender.sendto(heartbeat_frame(stranger), dest)
            sender.sendto(stranger.encode(stranger.mav.command_ack_encode(400, 0, 0, 0, 4, 191)), dest)
            sender.sendto(vehicle.encode(vehicle.mav.command_ack_encode(400, 0, 0, 0, 99, 191)), dest)
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and link.stats.counts["foreign"] < 90:
            link.poll(0.05)
        assert link.stats.counts["garbage"] >= 30
        assert link.stats.counts["truncated"] >= 30
        assert link.stats.counts["foreign"] == 90  # 30 heartbeats + 30 ACKs from system 8, 30 ACKs to system 99
        assert link.get("COMMAND_ACK") is None and link.take_ack(400) is None
        sender.sendto(heartbeat_frame(vehicle), dest)
        assert link.wait_heartbeat(2.0) is not None
        assert link.stats.counts["error"] == 0
    finally:
        sender.close()
        link.close()


@pytest.mark.parametrize("url", ["tcp:127.0.0.1:5760", "udpout:127.0.0.1:0", "serial:/dev/ttyS0"])
def test_link_rejects_unsupported_urls(url):
    with pytest.raises(ValueError, match="connection"):
        MavlinkLink(url, sysid=1)
