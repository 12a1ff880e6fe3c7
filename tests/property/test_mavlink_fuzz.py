"""Bounded fuzz of the simulated MAVLink vehicle's UDP socket (docs/reliability.md, "Bad input").

The vehicle runs as its own process (``VehicleProcess``, as in
``src/mavlink_bridge/test/test_garbage.py``, whose helpers this file reuses) on a loopback
port. For ``FUZZ_SECONDS`` (default 10 s) a seeded ``random.Random`` (``FUZZ_SEED``; a fresh
seed when unset, printed and quoted in every failure) sends it a mix of

* random bytes, and valid MAVLink 2 frames (built with pymavlink) that are cut short,
  bit-flipped, byte-overwritten or glued to junk;
* valid frames from a foreign system and frames addressed to another system;
* well-formed frames with unusable content: NaN / inf / zero quaternions and thrust, an
  "ignore the attitude" mask, COMMAND_LONGs with NaN / inf in a parameter they read (all
  counted as invalid), and commands with finite but absurd parameters (refused, not counted);
* valid attitude setpoints, interleaved throughout.

Every datagram is first decoded by a local codec (the oracle) so the test knows what the
vehicle must count. Every 64 datagrams a ping (REQUEST_AUTOPILOT_CAPABILITIES, a command the
fuzz never sends) waits for its COMMAND_ACK: the vehicle has then read everything sent before
it (UDP on loopback keeps order), so its socket never overflows and the counts can be compared
exactly. Afterwards the vehicle must
still run, stream telemetry, be GUIDED and armed, obey a new setpoint, report no handler
error, and its drop counters must equal what was sent.
"""

from __future__ import annotations

import math
import os
import random
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from mavlink_bridge.link import ATTITUDE_THRUST_MASK, DROP_KINDS, MavCodec, MavlinkLink
from mavlink_bridge.process import VehicleProcess
from mavlink_bridge.vehicle import COUNTER_NAMES
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_bridge import frames

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src" / "mavlink_bridge" / "test"))
from test_garbage import counters, heartbeat_frame, setpoint_frame  # helpers of the garbage test

FUZZ_SECONDS = float(os.environ.get("FUZZ_SECONDS", "10"))
SEED = int(os.environ["FUZZ_SEED"]) if os.environ.get("FUZZ_SEED") else random.SystemRandom().randrange(2**32)
VEHICLE, LINK_SYSID = 3, 3
#: Datagrams between two pings (each ping waits until the vehicle has read all of them).
PING_EVERY = 64
NON_FINITE = (math.nan, math.inf, -math.inf)
#: Drop kinds decided by the codec alone (the oracle predicts them); foreign and content are the handler's.
CODEC_KINDS = ("garbage", "bad_crc", "truncated", "unsigned", "bad_signature", "unknown", "invalid")
#: Commands the vehicle executes, with the (0-based) parameters each one reads.
USED_PARAMS = {
    mavlink.MAV_CMD_DO_SET_MODE: (0, 1),
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: (0, 1),
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: (0, 1),
    mavlink.MAV_CMD_REQUEST_MESSAGE: (0,),
}
#: Finite but absurd parameters per command: refused or ignored, never a change of state.
ODD_PARAMS = {
    mavlink.MAV_CMD_DO_SET_MODE: ([1.0, 0.0, -1.0, 1e9], [1e9, -1.0, 2.0**31, 12345.0]),
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: ([0.5, -1.0, 2.0, 1e9], [0.0, 1e9, -1e9]),
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: ([1e9, -5.0, 0.0, 3e38], [0.0, 1e6, -1.0, 1e30]),
    mavlink.MAV_CMD_REQUEST_MESSAGE: ([1e9, -5.0, 3e38, 2.5], [0.0, 1e30]),
    31000: ([math.nan, 1e30], [math.inf, 0.0]),  # a command this vehicle does not know
}
#: The ping: a command the fuzz never sends, so its ACK can only answer a ping.
PING = mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES


def context() -> str:
    return f"fuzz seed {SEED} (FUZZ_SEED={SEED} FUZZ_SECONDS={FUZZ_SECONDS:g} replays the sequence)"


# --------------------------------------------------------------------------- what is sent


@dataclass
class Tally:
    """What the fuzzer sent, and what the vehicle must have counted for it."""

    datagrams: Counter[str] = field(default_factory=Counter)  # by generator
    expected: Counter[str] = field(default_factory=Counter)  # drop kind -> count
    setpoints: int = 0
    pings: int = 0
    most_drops_per_datagram: int = 1

    def summary(self) -> str:
        kinds = ", ".join(f"{k}={v}" for k, v in sorted(self.datagrams.items()))
        return (
            f"{sum(self.datagrams.values())} datagrams ({kinds}); {self.setpoints} valid setpoints; {self.pings} pings"
        )


class Fuzzer:
    """Builds one datagram at a time from a seeded generator and tallies what it must cost the vehicle."""

    def __init__(self, rng: random.Random, link: MavlinkLink) -> None:
        self.rng = rng
        self.link = link
        self.oracle = MavCodec(254, 190)  # decodes exactly as the vehicle's codec (same dialect, no signing)
        self.foreign = MavCodec(77, 191)  # a system the vehicle does not accept
        self.misaddressed = MavCodec(255, 190)  # accepted system, but talking to system 9
        self.tally = Tally()
        self.generators: list[tuple[str, Callable[[], bytes], int]] = [
            ("random", self.random_bytes, 3),
            ("truncated", self.truncated, 3),
            ("bitflip", self.bit_flipped, 3),
            ("overwritten", self.overwritten, 2),
            ("glued", self.glued, 2),
            ("foreign", self.foreign_frame, 2),
            ("content", self.bad_content, 3),
            ("odd_command", self.odd_command, 1),
            ("setpoint", self.valid_setpoint, 3),
        ]

    # ---------------------------------------------------------------- frames
    def valid_frame(self) -> bytes:
        """A valid frame from the link's identity: heartbeat, setpoint or a harmless command."""
        kind = self.rng.randrange(3)
        if kind == 0:
            return heartbeat_frame(self.link.codec)
        if kind == 1:
            return setpoint_frame(self.link.codec, VEHICLE, roll=self.rng.uniform(-0.3, 0.3))
        return self.command([0.0] * 7, mavlink.MAV_CMD_REQUEST_MESSAGE)

    def command(self, params: list[float], command: int) -> bytes:
        msg = self.link.codec.mav.command_long_encode(VEHICLE, 1, command, 0, *params)
        return self.link.codec.encode(msg)

    # ---------------------------------------------------------------- generators (garbage)
    def random_bytes(self) -> bytes:
        return self.rng.randbytes(self.rng.randint(1, 300))

    def truncated(self) -> bytes:
        frame = self.valid_frame()
        return frame[: self.rng.randint(1, len(frame) - 1)]

    def bit_flipped(self) -> bytes:
        frame = bytearray(self.valid_frame())
        for _ in range(self.rng.randint(1, 3)):
            frame[self.rng.randrange(len(frame))] ^= 1 << self.rng.randrange(8)
        return bytes(frame)

    def overwritten(self) -> bytes:
        frame = bytearray(self.valid_frame())
        for _ in range(self.rng.randint(1, 4)):
            frame[self.rng.randrange(len(frame))] = self.rng.randrange(256)
        return bytes(frame)

    def glued(self) -> bytes:
        """Junk (free of start markers), a valid heartbeat, more junk: the heartbeat must still get through."""
        junk = [
            bytes(b for b in self.rng.randbytes(self.rng.randint(1, 40)) if b not in (0xFD, 0xFE)) for _ in range(2)
        ]
        return junk[0] + heartbeat_frame(self.link.codec) + junk[1]

    # ---------------------------------------------------------------- generators (well-formed)
    def foreign_frame(self) -> bytes:
        self.tally.expected["foreign"] += 1
        if self.rng.random() < 0.5:
            return setpoint_frame(self.foreign, VEHICLE)
        return setpoint_frame(self.misaddressed, 9)

    def bad_content(self) -> bytes:
        """A well-formed frame whose content the vehicle must refuse (counted as invalid)."""
        self.tally.expected["invalid"] += 1
        rng, mav = self.rng, self.link.codec.mav
        kind = rng.randrange(4)
        if kind == 0:  # quaternion with NaN / inf, or all zero
            q = [rng.choice(NON_FINITE) if rng.random() < 0.5 else 0.0 for _ in range(4)]
            if all(c == 0.0 for c in q) and rng.random() < 0.5:
                q[rng.randrange(4)] = rng.choice(NON_FINITE)
            msg = mav.set_attitude_target_encode(0, VEHICLE, 1, ATTITUDE_THRUST_MASK, q, 0.0, 0.0, 0.0, 0.6)
        elif kind == 1:  # valid attitude, NaN / inf thrust
            q = list(frames.euler_to_quaternion(0.1, 0.05, 0.0))
            msg = mav.set_attitude_target_encode(
                0, VEHICLE, 1, ATTITUDE_THRUST_MASK, q, 0, 0, 0, rng.choice(NON_FINITE)
            )
        elif kind == 2:  # "ignore the attitude": this vehicle flies attitude only
            mask = ATTITUDE_THRUST_MASK | mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
            msg = mav.set_attitude_target_encode(0, VEHICLE, 1, mask, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.6)
        else:  # a command with a NaN / inf in a parameter it reads
            command = rng.choice(list(USED_PARAMS))
            params = [rng.choice([*NON_FINITE, 0.0, 1.0, 15.0, 30.0]) for _ in range(7)]
            params[rng.choice(USED_PARAMS[command])] = rng.choice(NON_FINITE)
            msg = mav.command_long_encode(VEHICLE, 1, command, 0, *params)
        return self.link.codec.encode(msg)

    def odd_command(self) -> bytes:
        """A well-formed command with finite but absurd parameters: refused or ignored, nothing counted."""
        command = self.rng.choice(list(ODD_PARAMS))
        first, second = ODD_PARAMS[command]
        params = [self.rng.choice(first), self.rng.choice(second), *(0.0 for _ in range(5))]
        return self.command(params, command)

    def valid_setpoint(self) -> bytes:
        self.tally.setpoints += 1
        return setpoint_frame(self.link.codec, VEHICLE, roll=self.rng.uniform(-0.3, 0.3))

    # ---------------------------------------------------------------- driving
    def cost(self, data: bytes) -> tuple[int, Counter[str]]:
        """(messages decoded, drops counted) when a codec like the vehicle's reads ``data``."""
        before = Counter(self.oracle.stats.counts)
        decoded = self.oracle.decode_datagram(data)
        return len(decoded), Counter(self.oracle.stats.counts) - before

    def next_datagram(self) -> bytes:
        """One datagram; garbage that happens to hold a valid frame is redrawn (the tally stays exact)."""
        names, makers, weights = zip(*self.generators, strict=True)
        while True:
            index = self.rng.choices(range(len(makers)), weights=weights)[0]
            expected_before = Counter(self.tally.expected)
            data = makers[index]()
            decoded, cost = self.cost(data)
            if names[index] in ("random", "truncated", "bitflip", "overwritten") and decoded:
                continue
            assert cost["error"] == 0, f"the oracle codec raised on {data.hex()}; {context()}"
            assert expected_before <= self.tally.expected
            self.tally.datagrams[names[index]] += 1
            self.tally.expected.update(cost)
            self.tally.most_drops_per_datagram = max(self.tally.most_drops_per_datagram, sum(cost.values()))
            return data


# --------------------------------------------------------------------------- helpers


def udp_drops(port: int) -> int:
    """Datagrams the kernel dropped at the vehicle's socket (receive buffer full), from /proc/net/udp."""
    try:
        lines = Path("/proc/net/udp").read_text().splitlines()[1:]
    except OSError:
        return 0
    for line in lines:
        fields = line.split()
        if int(fields[1].split(":")[1], 16) == port:
            return int(fields[-1])
    return 0


def ping(link: MavlinkLink, timeout: float = 10.0) -> None:
    """REQUEST_AUTOPILOT_CAPABILITIES and wait for its ACK: the vehicle has read everything sent before it."""
    result = link.command_and_wait(lambda: link.command_long(PING, (1.0,)), PING, timeout)
    assert result == mavlink.MAV_RESULT_ACCEPTED, f"no ACK to a ping within {timeout} s ({result}); {context()}"


def streams(link: MavlinkLink, seconds: float) -> Counter[str]:
    """How many messages of each type arrived within ``seconds``."""
    seen: Counter[str] = Counter()
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        seen.update(m.get_type() for m in link.poll(0.05))
    return seen


def fuzz(link: MavlinkLink, fuzzer: Fuzzer, seconds: float) -> None:
    """Send fuzz datagrams for ``seconds``, a valid setpoint at least every 0.1 s, and a ping every PING_EVERY."""
    deadline = time.monotonic() + seconds
    sent, last_setpoint = 0, 0.0
    while time.monotonic() < deadline:
        link.send_raw(fuzzer.next_datagram())
        sent += 1
        if time.monotonic() - last_setpoint > 0.1:
            link.send_raw(fuzzer.valid_setpoint())
            last_setpoint = time.monotonic()
        if sent % PING_EVERY == 0:
            ping(link)
            fuzzer.tally.pings += 1
    ping(link)


# --------------------------------------------------------------------------- the test


def test_vehicle_survives_a_bounded_fuzz_of_its_socket() -> None:
    print(f"\n{context()}")
    args = ["--sysid", str(VEHICLE), "--accept-sysid", str(LINK_SYSID), "--accept-sysid", "255"]
    args += ["--initial", "0,0,1500,40,0", "--armed"]
    with VehicleProcess(args, duration=FUZZ_SECONDS + 90.0) as vehicle:
        link = MavlinkLink(vehicle.url, sysid=LINK_SYSID, vehicle_sysid=VEHICLE)
        try:
            assert link.wait_heartbeat(10.0) is not None, context()
            assert link.set_mode_guided(5.0) == mavlink.MAV_RESULT_ACCEPTED, context()
            ping(link)
            before, drops_before = counters(link, time.monotonic(), 10.0), udp_drops(vehicle.port)
            fuzzer = Fuzzer(random.Random(SEED), link)
            fuzz(link, fuzzer, FUZZ_SECONDS)
            after = counters(link, time.monotonic(), 10.0)
            kernel_drops = udp_drops(vehicle.port) - drops_before
            tally = fuzzer.tally
            print(f"sent {tally.summary()}; kernel drops {kernel_drops}")
            print("vehicle counted " + " ".join(f"{k}={v:g}" for k, v in counted(before, after).items()))
            check_counts(before, after, tally, kernel_drops)
            check_still_flying(link, vehicle)
        finally:
            link.close()
    assert vehicle.proc is not None and vehicle.proc.returncode == 0, f"exit code {vehicle.proc}; {context()}"
    assert "Traceback" not in vehicle.output, vehicle.output[-3000:]


def counted(before: dict[str, float], after: dict[str, float]) -> dict[str, float]:
    """Growth of the vehicle's drop counters and setpoint counter (NAMED_VALUE_INT names, COUNTER_NAMES)."""
    return {k: after[COUNTER_NAMES[k]] - before[COUNTER_NAMES[k]] for k in (*DROP_KINDS, "setpoints")}


def check_counts(before: dict[str, float], after: dict[str, float], tally: Tally, kernel_drops: int) -> None:
    """The vehicle's counters grew by exactly what was sent (or by at most that, when the kernel lost some)."""
    got = counted(before, after)
    expected = {k: tally.expected[k] for k in DROP_KINDS}
    where = f"vehicle {got} vs sent {dict(expected)}, {tally.setpoints} setpoints; {context()}"
    assert got["error"] == 0, f"a handler raised: {where}"
    assert sum(tally.datagrams.values()) > 100 and tally.expected["invalid"] > 0 and tally.expected["foreign"] > 0
    if kernel_drops == 0:
        assert {k: got[k] for k in DROP_KINDS} == expected, where
        assert got["setpoints"] == tally.setpoints, where
    else:  # the kernel dropped some datagrams: each could have carried a few counts
        slack = kernel_drops * tally.most_drops_per_datagram
        assert all(got[k] <= expected[k] for k in DROP_KINDS), where
        assert sum(got.values()) - got["setpoints"] >= sum(expected.values()) - slack, where


def check_still_flying(link: MavlinkLink, vehicle: VehicleProcess) -> None:
    """Alive, streaming, still GUIDED and armed (no fuzz frame changed its state), and obeying a setpoint."""
    assert vehicle.running(), f"vehicle exited; {context()}\n{vehicle.output[-3000:]}"
    seen = streams(link, 3.0)
    for name in ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "VFR_HUD", "HEARTBEAT"):
        assert seen[name] >= 1, f"no {name} in 3 s after the fuzz ({dict(seen)}); {context()}"
    hb = link.get("HEARTBEAT")
    assert hb.custom_mode == mavlink.PLANE_MODE_GUIDED, f"mode changed to {hb.custom_mode}; {context()}"
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, f"disarmed by the fuzz; {context()}"
    for _ in range(10):
        link.send_attitude_target(frames.euler_to_quaternion(-0.35, 0.05, 0.0), 0.6)
        link.poll(0.02)
    att = link.wait_message("ATTITUDE", 3.0, lambda m: abs(m.roll + 0.35) < 1e-3)
    assert att is not None, f"vehicle stopped obeying setpoints after the fuzz; {context()}"
