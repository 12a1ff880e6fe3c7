"""MAVLink 2 over UDP with pymavlink: a robust datagram codec and the bridge's client link. ROS-free.

:class:`MavCodec` wraps one pymavlink ``MAVLink`` object (dialect ardupilotmega, MAVLink 2).
It parses one UDP datagram at a time and never raises: garbage bytes, truncated or corrupted
frames, unknown message ids, unsigned or wrongly signed frames (when signing is on) are
dropped, counted in :class:`DropStats` and reported through an optional log callback.  A
datagram is self-contained: a frame cut short at its end is dropped as ``truncated`` instead
of being glued to the next datagram (which would cost a good frame as well), and after a
corrupted frame the parser resynchronises at the next start marker of the same datagram.

Signing (MAVLink 2, a shared 32-byte secret key) follows pymavlink's ``mavfile.setup_signing``:
outgoing frames are signed, incoming unsigned frames and frames with a wrong signature are
rejected.  pymavlink records a stream's timestamp before it checks the signature, so a forged
frame with a future timestamp would lock the genuine sender out; the codec restores the
stream's timestamp when the check fails.

:class:`MavlinkLink` is the companion-computer side used by the bridge node and the tests:
``udpout:host:port`` (send to a vehicle listening there) or ``udpin:host:port`` (listen; reply
to the last sender, as pymavlink's udpin does), a 1 Hz HEARTBEAT, COMMAND_LONG helpers for
GUIDED (MAV_CMD_DO_SET_MODE, ArduPlane custom mode 15) and arming with COMMAND_ACK, and
SET_ATTITUDE_TARGET.  Messages from a system other than the vehicle's are dropped as ``foreign``.
"""

from __future__ import annotations

import contextlib
import math
import select
import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

LogFn = Callable[[str], None]
Message = Any  # pymavlink MAVLink_message subclasses (untyped)

#: Kinds of dropped input, in report order.
DROP_KINDS = (
    "garbage",  # bytes without a MAVLink start marker
    "bad_crc",  # a frame whose checksum does not match
    "truncated",  # a frame cut short at the end of a datagram
    "unsigned",  # signing on, frame not signed
    "bad_signature",  # signing on, signature (or timestamp) wrong
    "unknown",  # message id not in the dialect
    "foreign",  # from (or addressed to) a system this endpoint does not talk to
    "invalid",  # parsed, but the content is unusable (NaN, bad enum, undecodable payload)
    "error",  # anything unexpected while handling a datagram (bug guard)
)
#: Seconds between two log lines for the same drop kind.
DROP_LOG_PERIOD = 5.0

GUIDED = mavlink.PLANE_MODE_GUIDED  # ArduPilot Plane custom mode 15
#: SET_ATTITUDE_TARGET.type_mask: ignore body rates, use attitude + thrust.
ATTITUDE_THRUST_MASK = (
    mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
)
_MARKERS = (mavlink.PROTOCOL_MARKER_V1, mavlink.PROTOCOL_MARKER_V2)
#: Seconds since 1970 of the MAVLink signing epoch (1 Jan 2015).
_SIGNING_EPOCH = 1420070400


# --------------------------------------------------------------------------- signing key


def load_signing_key(path: str | Path) -> bytes:
    """Read a 32-byte MAVLink 2 signing key: a 32-byte binary file, or 64 hex digits (whitespace ignored).

    Raises:
        ValueError: unreadable file or anything else (the message names the file and what was found).
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"signing key {path}: cannot read ({exc.strerror or exc})") from None
    if len(raw) == 32:
        return raw
    try:
        text = raw.decode("ascii").strip()
        key = bytes.fromhex(text)
    except (UnicodeDecodeError, ValueError):
        key = b""
    if len(key) != 32:
        raise ValueError(
            f"signing key {path}: must hold 32 raw bytes or 64 hex digits, got {len(raw)} bytes of something else"
        )
    return key


def signing_timestamp(now: float | None = None) -> int:
    """MAVLink 2 signing timestamp: 10 us units since 1 Jan 2015 (as pymavlink's setup_signing)."""
    now = time.time() if now is None else now
    return int(max(now - _SIGNING_EPOCH, 0.0) * 100_000)


# --------------------------------------------------------------------------- drop counters


@dataclass
class DropStats:
    """Counters of accepted messages and of every kind of dropped input (:data:`DROP_KINDS`)."""

    accepted: int = 0
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DROP_KINDS, 0))

    def add(self, kind: str, n: int = 1) -> int:
        """Count ``n`` dropped inputs of ``kind``; returns that kind's new total."""
        self.counts[kind] = self.counts.get(kind, 0) + n
        return self.counts[kind]

    @property
    def dropped(self) -> int:
        """Every dropped input, all kinds together."""
        return sum(self.counts.values())

    def snapshot(self) -> dict[str, int]:
        """``accepted`` and each drop kind's count, as a new dict."""
        return {"accepted": self.accepted, **self.counts}

    def summary(self) -> str:
        """``accepted=N garbage=N ...`` (all kinds, fixed order: easy to grep in a log)."""
        return " ".join(f"{k}={v}" for k, v in self.snapshot().items())


class _Sink:
    """File-like object pymavlink writes packed frames to; the codec takes them out."""

    def __init__(self) -> None:
        self.buf = b""

    def write(self, data: bytes) -> None:
        """Keep the frame pymavlink just packed (the codec reads and clears ``buf``)."""
        self.buf = bytes(data)


# --------------------------------------------------------------------------- codec


class MavCodec:
    """One MAVLink 2 endpoint identity (system, component, signing) and its robust datagram parser."""

    def __init__(
        self,
        sysid: int,
        compid: int,
        *,
        key: bytes | None = None,
        link_id: int = 0,
        log: LogFn | None = None,
    ) -> None:
        self._sink = _Sink()
        self.mav = mavlink.MAVLink(self._sink, srcSystem=int(sysid), srcComponent=int(compid))
        self.mav.robust_parsing = True
        self.stats = DropStats()
        self.log = log
        self._last_log: dict[str, float] = {}
        self._lock = threading.Lock()
        if key is not None:
            self.setup_signing(key, link_id)

    @property
    def sysid(self) -> int:
        """MAVLink system id this codec sends as."""
        return int(self.mav.srcSystem)

    @property
    def compid(self) -> int:
        """MAVLink component id this codec sends as."""
        return int(self.mav.srcComponent)

    @property
    def signing(self) -> bool:
        """Whether outgoing frames are signed and unsigned incoming ones refused (a key is set)."""
        return self.mav.signing.secret_key is not None

    def setup_signing(self, key: bytes, link_id: int = 0) -> None:
        """Sign outgoing frames and accept only frames signed with ``key`` (pymavlink ``setup_signing``)."""
        if len(key) != 32:
            raise ValueError(f"signing key: must be 32 bytes, got {len(key)}")
        s = self.mav.signing
        s.secret_key = bytes(key)
        s.sign_outgoing = True
        s.allow_unsigned_callback = None  # unsigned frames are rejected
        s.link_id = int(link_id) & 0xFF
        s.timestamp = signing_timestamp()

    # ---------------------------------------------------------------- encoding
    def encode(self, msg: Message) -> bytes:
        """Pack ``msg`` (sequence number, signature) into one frame; thread-safe."""
        with self._lock:
            self.mav.send(msg)
            return self._sink.buf

    # ---------------------------------------------------------------- decoding
    def drop(self, kind: str, detail: str) -> None:
        """Count one dropped input and log it (first time, then at most every DROP_LOG_PERIOD s per kind)."""
        total = self.stats.add(kind)
        if self.log is None:
            return
        now = time.monotonic()
        last = self._last_log.get(kind)
        if last is None or now - last >= DROP_LOG_PERIOD:
            self._last_log[kind] = now
            self.log(f"dropped {kind} ({total} so far): {detail}")

    def decode_datagram(self, data: bytes) -> list[Message]:
        """All valid messages of one datagram; everything else is dropped and counted. Never raises."""
        out: list[Message] = []
        try:
            with self._lock:
                self._scan(bytes(data), out)
        except Exception as exc:  # a bug guard: the receive loop must survive anything
            self.drop("error", f"{type(exc).__name__}: {exc}")
        self.stats.accepted += len(out)
        return out

    @staticmethod
    def _next_marker(data: bytes, start: int) -> int:
        positions = [p for p in (data.find(bytes([m]), start) for m in _MARKERS) if p >= 0]
        return min(positions) if positions else len(data)

    @staticmethod
    def _frame_length(data: bytes, pos: int) -> int | None:
        """Length of the frame starting at ``pos`` from its header, or None if the header is incomplete."""
        rest = len(data) - pos
        if data[pos] == mavlink.PROTOCOL_MARKER_V2:
            if rest < 3:
                return None
            signed = data[pos + 2] & mavlink.MAVLINK_IFLAG_SIGNED
            return mavlink.HEADER_LEN_V2 + data[pos + 1] + 2 + (mavlink.MAVLINK_SIGNATURE_BLOCK_LEN if signed else 0)
        if rest < 2:
            return None
        return mavlink.HEADER_LEN_V1 + data[pos + 1] + 2

    def _scan(self, data: bytes, out: list[Message]) -> None:
        pos, end = 0, len(data)
        while pos < end:
            if data[pos] not in _MARKERS:
                nxt = self._next_marker(data, pos)
                self.drop("garbage", f"{nxt - pos} byte(s) without a MAVLink start marker")
                pos = nxt
                continue
            length = self._frame_length(data, pos)
            if length is None or pos + length > end:
                # Either the datagram was cut short or this marker byte is junk: look for a
                # complete good frame further on before giving the rest up as truncated.
                found = self._resync(data, pos + 1, out)
                if found is None:
                    have = end - pos
                    self.drop("truncated", f"frame of {length or '?'} bytes, datagram has {have}")
                    return
                self.drop("garbage", f"{found[0] - pos} byte(s) before a good frame")
                pos = found[1]
                continue
            _, advance = self._decode_frame(data[pos : pos + length], out)
            pos = pos + length if advance else self._next_marker(data, pos + 1)

    def _resync(self, data: bytes, start: int, out: list[Message]) -> tuple[int, int] | None:
        """Find the next start marker at which a whole valid frame decodes; append it to ``out``.

        Returns (start of that frame, position after it), or None.  The frame is decoded once
        only (a second decode of a signed frame would fail the replay check).
        """
        pos = self._next_marker(data, start)
        while pos < len(data):
            length = self._frame_length(data, pos)
            fits = length is not None and pos + length <= len(data)
            if fits and self._decode_frame(data[pos : pos + length], out, quiet=True)[0]:
                return pos, pos + length
            pos = self._next_marker(data, pos + 1)
        return None

    def _decode_frame(self, frame: bytes, out: list[Message], quiet: bool = False) -> tuple[bool, bool]:
        """Decode one frame. Returns (decoded, frame_was_well_formed)."""
        signed = frame[0] == mavlink.PROTOCOL_MARKER_V2 and bool(frame[2] & mavlink.MAVLINK_IFLAG_SIGNED)
        if frame[0] == mavlink.PROTOCOL_MARKER_V2 and frame[2] & ~mavlink.MAVLINK_IFLAG_SIGNED:
            if not quiet:
                self.drop("invalid", f"unknown incompat_flags 0x{frame[2]:02x}")
            return False, False
        stream_key, previous = None, None
        if signed and self.signing:
            stream_key = (frame[-13], frame[5], frame[6])
            previous = self.mav.signing.stream_timestamps.get(stream_key)
        try:
            msg = self.mav.decode(bytearray(frame))
        except mavlink.MAVError as exc:
            reason = str(getattr(exc, "message", exc))
            if "signature" in reason.lower():
                if stream_key is not None:  # undo pymavlink's early timestamp update
                    if previous is None:
                        self.mav.signing.stream_timestamps.pop(stream_key, None)
                    else:
                        self.mav.signing.stream_timestamps[stream_key] = previous
                if not quiet:
                    sysid, compid = self._source(frame)
                    kind = "bad_signature" if signed else "unsigned"
                    self.drop(kind, f"{self._msgname(frame)} from {sysid}/{compid}")
                return False, True
            if not quiet:
                self.drop("bad_crc" if "crc" in reason.lower() else "invalid", reason)
            return False, "crc" not in reason.lower()
        if isinstance(msg, mavlink.MAVLink_unknown):
            if not quiet:
                self.drop("unknown", f"message id {msg.get_msgId()}")
            return False, True
        if isinstance(msg, mavlink.MAVLink_bad_data):
            if not quiet:
                self.drop("invalid", str(msg.reason))
            return False, False
        out.append(msg)
        return True, True

    @staticmethod
    def _source(frame: bytes) -> tuple[int, int]:
        if frame[0] == mavlink.PROTOCOL_MARKER_V2:
            return frame[5], frame[6]
        return frame[3], frame[4]

    @staticmethod
    def _msgname(frame: bytes) -> str:
        v2 = frame[0] == mavlink.PROTOCOL_MARKER_V2
        msgid = (frame[7] | (frame[8] << 8) | (frame[9] << 16)) if v2 else frame[5]
        cls = mavlink.mavlink_map.get(msgid)
        return cls.msgname if cls is not None else f"message id {msgid}"


# --------------------------------------------------------------------------- addresses


def parse_url(url: str) -> tuple[str, str, int]:
    """``udpin:HOST:PORT`` / ``udp:HOST:PORT`` (listen) or ``udpout:HOST:PORT`` (send) -> (mode, host, port).

    Raises:
        ValueError: anything else (serial and TCP links are not supported).
    """
    parts = url.strip().split(":")
    if len(parts) != 3 or parts[0] not in ("udp", "udpin", "udpout"):
        raise ValueError(f"connection {url!r}: expected udpin:HOST:PORT, udp:HOST:PORT or udpout:HOST:PORT")
    mode = "udpout" if parts[0] == "udpout" else "udpin"
    try:
        port = int(parts[2])
    except ValueError:
        raise ValueError(f"connection {url!r}: port {parts[2]!r} is not a number") from None
    if not 0 <= port <= 65535 or (mode == "udpout" and port == 0):
        raise ValueError(f"connection {url!r}: port {port} out of range")
    return mode, parts[1] or "127.0.0.1", port


def target_of(msg: Message) -> int | None:
    """``target_system`` of a message addressed to one system, else None."""
    value = getattr(msg, "target_system", None)
    return int(value) if value is not None else None


def source_of(msg: Message) -> tuple[int, int]:
    """``(system id, component id)`` of the sender of ``msg``."""
    return int(msg.get_srcSystem()), int(msg.get_srcComponent())


# --------------------------------------------------------------------------- the client link


class MavlinkLink:
    """The companion computer's MAVLink 2 link to one vehicle (bridge side).

    Not a thread of its own: call :meth:`poll` regularly (it also sends the 1 Hz heartbeat).
    :meth:`send` may be called from another thread.

    Args:
        url: ``udpout:HOST:PORT`` (the vehicle listens there) or ``udpin:HOST:PORT``.
        sysid: this endpoint's system id (a companion shares the vehicle's).
        compid: MAV_COMP_ID_ONBOARD_COMPUTER by default.
        vehicle_sysid: accept messages only from this system; None locks onto the first
            system that sends an autopilot HEARTBEAT.
        key: 32-byte signing key, or None for no signing.
        link_id: signing link id of this endpoint.
        mav_type: HEARTBEAT type (MAV_TYPE_ONBOARD_CONTROLLER or MAV_TYPE_GCS).
        log: called with one line per event worth logging (drops, STATUSTEXT, ACKs).
    """

    HEARTBEAT_PERIOD = 1.0

    def __init__(
        self,
        url: str,
        *,
        sysid: int,
        compid: int = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER,
        vehicle_sysid: int | None = None,
        key: bytes | None = None,
        link_id: int = 1,
        mav_type: int = mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
        log: LogFn | None = None,
    ) -> None:
        self.url = url
        self.mode, host, port = parse_url(url)
        self.codec = MavCodec(sysid, compid, key=key, link_id=link_id, log=log)
        self.vehicle_sysid = vehicle_sysid
        self.mav_type = mav_type
        self.log = log
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        if self.mode == "udpin":
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.sock.bind((host, port))
            self.remote: tuple[str, int] | None = None
        else:
            self.sock.bind(("127.0.0.1" if host.startswith("127.") else "0.0.0.0", 0))
            self.remote = (host, port)
        self.latest: dict[str, tuple[Message, float]] = {}
        self.acks: dict[int, tuple[int, float]] = {}
        self.statustexts: deque[tuple[float, int, str]] = deque(maxlen=200)
        self.named_values: dict[str, tuple[float, float]] = {}
        self.last_rx = -math.inf
        self._last_heartbeat_tx = -math.inf
        self._t0 = time.monotonic()
        self._closed = False
        self._send_lock = threading.Lock()
        # wake(): another thread ends a poll() waiting in select at once
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)

    # ---------------------------------------------------------------- properties
    @property
    def stats(self) -> DropStats:
        """The codec's counters of accepted and dropped input (:class:`DropStats`)."""
        return self.codec.stats

    @property
    def local_port(self) -> int:
        """The UDP port this link's socket is bound to."""
        return int(self.sock.getsockname()[1])

    def connected(self, timeout: float = 3.0) -> bool:
        """A HEARTBEAT from the vehicle arrived within ``timeout`` s."""
        hb = self.latest.get("HEARTBEAT")
        return hb is not None and time.monotonic() - hb[1] <= timeout

    def get(self, msg_type: str) -> Message | None:
        """Latest accepted message of a type (e.g. ``"ATTITUDE"``), or None."""
        entry = self.latest.get(msg_type)
        return entry[0] if entry is not None else None

    def age(self, msg_type: str) -> float:
        """Seconds since the latest accepted message of ``msg_type`` (inf if none yet)."""
        entry = self.latest.get(msg_type)
        return math.inf if entry is None else time.monotonic() - entry[1]

    def time_boot_ms(self) -> int:
        """Milliseconds since the link was created, wrapped to 32 bits (the ``time_boot_ms`` field)."""
        return int((time.monotonic() - self._t0) * 1000.0) & 0xFFFFFFFF

    # ---------------------------------------------------------------- sending
    def send(self, msg: Message) -> bool:
        """Encode and send one message to the vehicle; False if no peer is known yet (udpin) or on a socket error."""
        if self._closed or self.remote is None:
            return False
        # One sender at a time: a bridge sends from its ROS thread (setpoints) and its MAVLink
        # thread (heartbeats); interleaved, two frames could leave in the opposite order of their
        # sequence numbers and signing timestamps, and the vehicle drops the older one as a replay.
        with self._send_lock:
            buf = self.codec.encode(msg)
            try:
                self.sock.sendto(buf, self.remote)
            except OSError as exc:
                if self.log is not None:
                    self.log(f"send to {self.remote}: {exc}")
                return False
        return True

    def send_raw(self, data: bytes) -> None:
        """Send bytes as they are (tests: garbage, truncated frames)."""
        if self.remote is not None:
            self.sock.sendto(data, self.remote)

    def send_heartbeat(self) -> bool:
        """Send this companion's HEARTBEAT (MAV_AUTOPILOT_INVALID, active); False if it could not be sent."""
        self._last_heartbeat_tx = time.monotonic()
        return self.send(
            self.codec.mav.heartbeat_encode(
                self.mav_type, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
            )
        )

    def target(self) -> tuple[int, int]:
        """(system, component) the commands go to: the vehicle's autopilot."""
        sysid = self.vehicle_sysid if self.vehicle_sysid is not None else 1
        return sysid, mavlink.MAV_COMP_ID_AUTOPILOT1

    def command_long(self, command: int, params: Sequence[float] = ()) -> bool:
        """Send COMMAND_LONG; the ACK lands in :attr:`acks` (see :meth:`take_ack`)."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        sysid, compid = self.target()
        self.acks.pop(command, None)
        return self.send(self.codec.mav.command_long_encode(sysid, compid, command, 0, *p[:7]))

    def request_mode(self, custom_mode: int = GUIDED) -> bool:
        """MAV_CMD_DO_SET_MODE with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and an ArduPlane custom mode."""
        return self.command_long(mavlink.MAV_CMD_DO_SET_MODE, (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode))

    def request_arm(self, arm: bool = True, force: bool = False) -> bool:
        """MAV_CMD_COMPONENT_ARM_DISARM (param2 = 21196 forces it, as in ArduPilot)."""
        return self.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0 if arm else 0.0, 21196.0 if force else 0.0))

    def take_ack(self, command: int) -> int | None:
        """MAV_RESULT of the last COMMAND_ACK for ``command`` since it was sent, or None."""
        entry = self.acks.pop(command, None)
        return entry[0] if entry is not None else None

    def send_attitude_target(self, q: Sequence[float], thrust: float, time_boot_ms: int | None = None) -> bool:
        """SET_ATTITUDE_TARGET: quaternion NED -> FRD (w, x, y, z) and thrust in [0, 1]; body rates
        ignored. ``time_boot_ms``: the stamp (default this endpoint's time since boot; in lockstep
        the simulation's)."""
        sysid, compid = self.target()
        return self.send(
            self.codec.mav.set_attitude_target_encode(
                self.time_boot_ms() if time_boot_ms is None else int(time_boot_ms) & 0xFFFFFFFF,
                sysid,
                compid,
                ATTITUDE_THRUST_MASK,
                [float(c) for c in q],
                0.0,
                0.0,
                0.0,
                float(thrust),
            )
        )

    def send_system_time(self, time_boot_ms: int) -> bool:
        """SYSTEM_TIME with this endpoint's clock ``time_boot_ms`` (no Unix time): a vehicle in
        lockstep (``formation vehicle --lockstep``) integrates up to it and answers with its telemetry."""
        return self.send(self.codec.mav.system_time_encode(0, int(time_boot_ms) & 0xFFFFFFFF))

    def wake(self) -> None:
        """End a :meth:`poll` waiting in another thread now (e.g. new work for the I/O thread)."""
        with contextlib.suppress(BlockingIOError, InterruptedError, OSError):
            self._wake_w.send(b"\0")

    # ---------------------------------------------------------------- receiving
    def poll(self, timeout: float = 0.0) -> list[Message]:
        """Receive what is waiting (up to ``timeout`` s for the first datagram), heartbeat when due.

        Returns the accepted messages; drops are counted in :attr:`stats`. Never raises on bad input.
        """
        if self._closed:
            return []
        if time.monotonic() - self._last_heartbeat_tx >= self.HEARTBEAT_PERIOD:
            self.send_heartbeat()
        accepted: list[Message] = []
        with contextlib.suppress(OSError, ValueError):
            ready, _, _ = select.select([self.sock, self._wake_r], [], [], max(0.0, timeout))
            if self._wake_r in ready:
                with contextlib.suppress(BlockingIOError, InterruptedError):
                    self._wake_r.recv(4096)
            if self.sock not in ready:
                return accepted
        for _ in range(1000):  # bounded: a flood cannot starve the caller
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # e.g. ICMP port unreachable on a connected peer
                if self.log is not None:
                    self.log(f"receive: {exc}")
                break
            if self.mode == "udpin":
                self.remote = addr
            accepted.extend(self._accept(self.codec.decode_datagram(data)))
        return accepted

    def _accept(self, msgs: Iterable[Message]) -> list[Message]:
        out = []
        now = time.monotonic()
        for msg in msgs:
            sysid = source_of(msg)[0]
            mtype = msg.get_type()
            if self.vehicle_sysid is None and mtype == "HEARTBEAT" and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID:
                self.vehicle_sysid = sysid
                if self.log is not None:
                    self.log(f"vehicle is system {sysid}")
            if sysid != self.vehicle_sysid:
                self.codec.stats.accepted -= 1
                self.codec.drop("foreign", f"{mtype} from system {sysid} (vehicle is {self.vehicle_sysid})")
                continue
            target = target_of(msg)
            if target not in (None, 0, self.codec.sysid):
                self.codec.stats.accepted -= 1
                self.codec.drop("foreign", f"{mtype} addressed to system {target}")
                continue
            self.last_rx = now
            self.latest[mtype] = (msg, now)
            if mtype == "COMMAND_ACK":
                self.acks[int(msg.command)] = (int(msg.result), now)
            elif mtype == "STATUSTEXT":
                text = msg.text.decode("utf-8", "replace") if isinstance(msg.text, bytes) else str(msg.text)
                self.statustexts.append((now, int(msg.severity), text))
                if self.log is not None:
                    self.log(f"vehicle: {text}")
            elif mtype == "NAMED_VALUE_INT":
                name = msg.name.decode("ascii", "replace") if isinstance(msg.name, bytes) else str(msg.name)
                self.named_values[name.rstrip("\x00")] = (float(msg.value), now)
            out.append(msg)
        return out

    # ---------------------------------------------------------------- blocking helpers (tests, tools)
    def wait_message(
        self, msg_type: str, timeout: float, predicate: Callable[[Message], bool] | None = None
    ) -> Message | None:
        """Poll until a ``msg_type`` message (satisfying ``predicate``) arrives; None on timeout."""
        deadline = time.monotonic() + timeout
        while True:
            for msg in self.poll(min(0.05, max(0.0, deadline - time.monotonic()))):
                if msg.get_type() == msg_type and (predicate is None or predicate(msg)):
                    return msg
            if time.monotonic() >= deadline:
                return None

    def wait_heartbeat(self, timeout: float = 5.0) -> Message | None:
        """The vehicle's next HEARTBEAT, waiting up to ``timeout`` s; None on timeout."""
        return self.wait_message("HEARTBEAT", timeout)

    def command_and_wait(self, send: Callable[[], bool], command: int, timeout: float) -> int | None:
        """Send a command (re-sent every second until acknowledged); MAV_RESULT or None on timeout."""
        deadline = time.monotonic() + timeout
        next_send = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_send:
                send()
                next_send = time.monotonic() + 1.0
            self.poll(0.05)
            result = self.take_ack(command)
            if result is not None:
                return result
        return None

    def set_mode_guided(self, timeout: float = 3.0) -> int | None:
        """Request GUIDED and wait for the COMMAND_ACK; MAV_RESULT or None."""
        return self.command_and_wait(lambda: self.request_mode(GUIDED), mavlink.MAV_CMD_DO_SET_MODE, timeout)

    def arm(self, timeout: float = 3.0, arm: bool = True) -> int | None:
        """Arm (or disarm) and wait for the COMMAND_ACK; MAV_RESULT or None."""
        return self.command_and_wait(lambda: self.request_arm(arm), mavlink.MAV_CMD_COMPONENT_ARM_DISARM, timeout)

    def close(self) -> None:
        """Close the socket and the wake-up pipe; later sends return False."""
        self._closed = True
        for sock in (self.sock, self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                sock.close()
