"""Userspace link emulator: an Ethernet switch over AF_PACKET raw sockets with per-port faults.

    python -m formation_bringup.netemu serve --port NAME=IFACE ... [--control SOCK] [--seed N]
        [--loss P] [--delay S] [--jitter S] [--distribution uniform|normal] [--direction both|in|out]
    python -m formation_bringup.netemu set --control SOCK PORT|all [--loss P] [--delay S]
        [--jitter S] [--distribution uniform|normal] [--direction ...] [--partition | --heal]
    python -m formation_bringup.netemu stats --control SOCK

Why it exists: the usual way to impair a link on Linux is ``tc qdisc add dev <veth> root netem
loss 30% delay 50ms 20ms``, but some kernels (the development machine of this project among
them) are built without ``sch_netem`` ("Specified qdisc kind is unknown"). This module does the same job
in user space: it runs in a "hub" network namespace holding one end of every veth pair, receives
every frame from every port through a raw packet socket, and forwards it like a learning switch
(known unicast MACs to their port, broadcast, multicast and unknown unicast to every other port,
so DDS multicast discovery works across it).

Each port has an :class:`Impairment`, by default applied in both directions of its link: a
frame from port A to port B crosses A's link (ingress) and then B's link (egress), so it is
dropped with A's loss, then with B's, and delayed by A's delay plus B's (each ``delay +-
jitter``, uniform like netem's default or normal); ``direction`` "in" limits loss and delay to
what the host sends (netem on the host's end of the veth), "out" to what it receives. A
partitioned port drops everything to and from it, including frames
already queued for it. The impairment can be changed while the switch runs, through a unix
socket (one JSON request per connection, see :func:`request`), so a test can partition an
aircraft mid-flight and heal it. Delayed frames wait in a heap ordered by their due time, so
jitter reorders frames as netem does.

Frames whose UDP/TCP checksum the sender left to (veth) checksum offload are completed before
they are forwarded (:func:`complete_checksum`; the receiver would drop them otherwise). The
switch never touches its own namespace's IP stack (the hub ports carry no address), needs
CAP_NET_RAW (root) and takes about 3-5 % of one core for a seven-aircraft swarm.
"""

from __future__ import annotations

import argparse
import array
import contextlib
import heapq
import itertools
import json
import math
import os
import random
import selectors
import signal
import socket
import struct
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

from formation_core import priority

ETH_P_ALL = 0x0003
SOL_PACKET = 263
PACKET_ADD_MEMBERSHIP = 1
PACKET_MR_PROMISC = 1
PACKET_STATISTICS = 6
PACKET_AUXDATA = 8
PACKET_OUTGOING = 4  # sll_pkttype of a frame this host sent: the switch's own transmissions
SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)
PACKET_IGNORE_OUTGOING = 23  # Linux >= 4.20: the kernel queues no copy of what the socket's host sends
TP_STATUS_CSUMNOTREADY = 1 << 3  # the sender left the L4 checksum to the (virtual) NIC
AUX_SPACE = socket.CMSG_SPACE(struct.calcsize("IIIHHHH"))
MAX_FRAME = 65536
BATCH = 256  # frames read from one port per wake-up before the others get a turn
#: [bytes] receive buffer of a port. A host whose link heals after a partition retransmits its
#: writers' whole unacknowledged histories at once: thousands of frames in a second (measured:
#: about 4000 after a 5 s cut of one aircraft), which a starved switch must buffer, as a
#: hardware switch's port buffers do, instead of dropping them in the kernel.
RECEIVE_BUFFER = 64 << 20
#: Scheduling priority (nice) the switch asks for: it stands for hardware with a CPU of its own,
#: so the hosts it emulates must not starve it (without the privilege it keeps its own).
SWITCH_NICE = -10
DISTRIBUTIONS = ("uniform", "normal")
DIRECTIONS = ("both", "in", "out")


@dataclass
class Impairment:
    """What one link does to every frame crossing it, in each direction.

    Attributes:
        loss: probability that a frame is dropped (Bernoulli, independent per frame), 0..1.
        delay: mean one-way delay [s].
        jitter: uniform: delay is drawn from [delay - jitter, delay + jitter]; normal: standard
            deviation [s]. Negative draws are clipped to zero.
        distribution: "uniform" (netem's default) or "normal".
        direction: which way loss and delay apply: "both", "in" (frames the host sends, as
            netem on the host's end of the veth) or "out" (frames to the host).
        partition: drop every frame to and from the port (a cut link), whatever ``direction``.
    """

    loss: float = 0.0
    delay: float = 0.0
    jitter: float = 0.0
    distribution: str = "uniform"
    direction: str = "both"
    partition: bool = False

    def update(self, **changes: object) -> None:
        """Change some fields, validated (ValueError names the bad one)."""
        for key, value in changes.items():
            if key not in ("loss", "delay", "jitter", "distribution", "direction", "partition"):
                raise ValueError(f"impairment: unknown field {key!r}")
            if key in ("distribution", "direction"):
                allowed = DISTRIBUTIONS if key == "distribution" else DIRECTIONS
                if value not in allowed:
                    raise ValueError(f"{key}: expected one of {allowed}, got {value!r}")
            elif key == "partition":
                value = bool(value)
            else:
                value = float(value)  # type: ignore[arg-type]
                if not math.isfinite(value) or value < 0.0 or (key == "loss" and value > 1.0):
                    raise ValueError(f"{key}: expected {'0..1' if key == 'loss' else 'a delay >= 0 [s]'}, got {value}")
            setattr(self, key, value)

    def applies(self, way: str) -> bool:
        """True when loss and delay act on frames going ``way`` ("in" or "out")."""
        return self.direction in ("both", way)

    def drops(self, rng: random.Random, way: str) -> bool:
        """True when this frame, going ``way``, is lost on the link."""
        return self.partition or (self.loss > 0.0 and self.applies(way) and rng.random() < self.loss)

    def latency(self, rng: random.Random, way: str) -> float:
        """One-way delay of one frame going ``way`` [s]."""
        if not self.applies(way):
            return 0.0
        if self.jitter <= 0.0:
            return self.delay
        if self.distribution == "normal":
            return max(0.0, rng.gauss(self.delay, self.jitter))
        return max(0.0, self.delay + rng.uniform(-self.jitter, self.jitter))


@dataclass
class PortStats:
    """Frame counters of one port (``rx``: frames the host sent into the switch)."""

    rx: int = 0
    tx: int = 0
    multicast_in: int = 0  # IPv4 multicast frames from the host (DDS SPDP discovery uses 239.255.0.1)
    lost_in: int = 0
    lost_out: int = 0
    partitioned: int = 0
    send_errors: int = 0
    kernel_drops: int = 0


@dataclass
class Port:
    """One switch port: the hub-side end of a veth pair."""

    name: str
    ifname: str
    sock: socket.socket
    impairment: Impairment = field(default_factory=Impairment)
    stats: PortStats = field(default_factory=PortStats)


def open_port(ifname: str) -> socket.socket:
    """A non-blocking raw socket bound to ``ifname``, receiving every frame (promiscuous)."""
    sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
    try:
        _set_receive_buffer(sock, RECEIVE_BUFFER)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
        sock.bind((ifname, ETH_P_ALL))
        mreq = struct.pack("iHH8s", socket.if_nametoindex(ifname), PACKET_MR_PROMISC, 0, b"")
        sock.setsockopt(SOL_PACKET, PACKET_ADD_MEMBERSHIP, mreq)
        sock.setsockopt(SOL_PACKET, PACKET_AUXDATA, 1)
        # A packet socket also receives a copy of every frame sent out of its interface. A burst
        # the switch forwards to one host (a healed partition's retransmissions) would fill the
        # port's receive buffer with those copies and push out what the host itself sent (counted
        # as kernel drops); the kernel can leave them out. (Older kernels: skipped in _drain.)
        with contextlib.suppress(OSError):
            sock.setsockopt(SOL_PACKET, PACKET_IGNORE_OUTGOING, 1)
        sock.setblocking(False)
    except OSError:
        sock.close()
        raise
    return sock


class Switch:
    """A learning Ethernet switch with an :class:`Impairment` per port.

    Args:
        ports: port name -> interface name (in the switch's network namespace).
        control: path of the unix control socket (None: no runtime control).
        seed: seed of the loss and jitter draws (None: from the OS).
        default: impairment every port starts with.
    """

    def __init__(
        self,
        ports: Mapping[str, str],
        control: str | None = None,
        seed: int | None = None,
        default: Impairment | None = None,
    ) -> None:
        if not ports:
            raise ValueError("ports: a switch needs at least one port")
        self.rng = random.Random(seed)
        self.ports: dict[str, Port] = {}
        self.by_fd: dict[int, Port] = {}
        self.macs: dict[bytes, Port] = {}
        self.queue: list[tuple[float, int, Port, bytes]] = []
        self._seq = itertools.count()
        self.selector = selectors.DefaultSelector()
        self.started = time.monotonic()
        self.running = False
        try:
            for name, ifname in ports.items():
                sock = open_port(ifname)
                port = Port(name, ifname, sock, Impairment(**asdict(default)) if default else Impairment())
                self.ports[name] = port
                self.by_fd[sock.fileno()] = port
                self.selector.register(sock, selectors.EVENT_READ, port)
            self.control_path = control
            self.control: socket.socket | None = None
            if control:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(control)
                self.control = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
                self.control.bind(control)
                self.control.listen(8)
                self.control.setblocking(False)
                self.selector.register(self.control, selectors.EVENT_READ, None)
        except OSError:
            self.close()
            raise

    # ------------------------------------------------------------------ forwarding
    def receive(self, port: Port, frame: bytes, now: float) -> None:
        """One frame the host behind ``port`` sent: learn its source, forward it impaired."""
        if len(frame) < 14:
            return
        src, dst = frame[6:12], frame[0:6]
        port.stats.rx += 1
        if dst[:3] == b"\x01\x00\x5e":
            port.stats.multicast_in += 1
        if port.impairment.partition:
            port.stats.partitioned += 1
            return
        if port.impairment.drops(self.rng, "in"):
            port.stats.lost_in += 1
            return
        if not src[0] & 1:
            self.macs[src] = port
        known = None if dst[0] & 1 else self.macs.get(dst)
        targets = [known] if known is not None else [p for p in self.ports.values() if p is not port]
        ingress = port.impairment.latency(self.rng, "in")
        for out in targets:
            if out is port:
                continue
            if out.impairment.partition:
                out.stats.partitioned += 1
                continue
            if out.impairment.drops(self.rng, "out"):
                out.stats.lost_out += 1
                continue
            delay = ingress + out.impairment.latency(self.rng, "out")
            if delay <= 0.0:
                self._send(out, frame)
            else:
                heapq.heappush(self.queue, (now + delay, next(self._seq), out, frame))

    def _send(self, port: Port, frame: bytes) -> None:
        if port.impairment.partition:  # cut while the frame waited in the delay queue
            port.stats.partitioned += 1
            return
        try:
            port.sock.send(frame)
            port.stats.tx += 1
        except OSError:
            port.stats.send_errors += 1

    def flush(self, now: float) -> None:
        """Send every queued frame that is due."""
        while self.queue and self.queue[0][0] <= now:
            _, _, port, frame = heapq.heappop(self.queue)
            self._send(port, frame)

    def _drain(self, port: Port) -> None:
        for _ in range(BATCH):
            try:
                frame, anc, _, addr = port.sock.recvmsg(MAX_FRAME, AUX_SPACE)
            except (BlockingIOError, InterruptedError):
                return
            if addr[2] == PACKET_OUTGOING:
                continue  # what this switch itself sent out of the port
            if _checksum_pending(anc):
                frame = complete_checksum(frame)
            self.receive(port, frame, time.monotonic())

    # ------------------------------------------------------------------ control
    def set(self, port: str, **changes: object) -> dict:
        """Change the impairment of one port (or every port with ``"all"``); returns the new state."""
        names = list(self.ports) if port == "all" else [port]
        for name in names:
            if name not in self.ports:
                raise ValueError(f"port: unknown port {name!r} (ports: {', '.join(self.ports)})")
        for name in names:
            self.ports[name].impairment.update(**changes)
        return self.snapshot()

    def snapshot(self) -> dict:
        """Impairment and counters of every port, JSON-ready."""
        for port in self.ports.values():
            port.stats.kernel_drops += kernel_drops(port.sock)
        return {
            "uptime_s": time.monotonic() - self.started,
            "queued": len(self.queue),
            "ports": {
                name: {"ifname": p.ifname, **asdict(p.impairment), **asdict(p.stats)} for name, p in self.ports.items()
            },
        }

    def handle_request(self, req: dict) -> dict:
        """Answer one control request: {"cmd": "set", "port": NAME|"all", <impairment fields>},
        {"cmd": "stats"} or {"cmd": "stop"}."""
        cmd = req.get("cmd")
        if cmd == "set":
            changes = {k: v for k, v in req.items() if k not in ("cmd", "port")}
            return {"ok": True, **self.set(str(req.get("port", "all")), **changes)}
        if cmd == "stats":
            return {"ok": True, **self.snapshot()}
        if cmd == "stop":
            self.running = False
            return {"ok": True}
        raise ValueError(f"cmd: expected set, stats or stop, got {cmd!r}")

    def _serve_control(self) -> None:
        assert self.control is not None
        try:
            conn, _ = self.control.accept()
        except BlockingIOError:
            return
        with conn:
            conn.settimeout(2.0)
            try:
                data = b""
                while not data.endswith(b"\n"):
                    chunk = conn.recv(65536)
                    if not chunk:
                        break
                    data += chunk
                try:
                    reply = self.handle_request(json.loads(data or b"{}"))
                except (ValueError, TypeError) as exc:
                    reply = {"ok": False, "error": str(exc)}
                conn.sendall(json.dumps(reply).encode() + b"\n")
            except OSError:
                pass  # the client went away; the switch goes on

    # ------------------------------------------------------------------ loop
    def serve_forever(self) -> None:
        """Forward frames until :meth:`handle_request` gets "stop" or ``running`` is cleared."""
        self.running = True
        while self.running:
            now = time.monotonic()
            timeout = min(0.5, max(0.0, self.queue[0][0] - now)) if self.queue else 0.5
            for key, _ in self.selector.select(timeout):
                if key.data is None:
                    self._serve_control()
                else:
                    self._drain(key.data)
            self.flush(time.monotonic())

    def close(self) -> None:
        self.selector.close()
        for port in self.ports.values():
            port.sock.close()
        if getattr(self, "control", None) is not None:
            self.control.close()
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.control_path)


def _checksum_pending(ancillary: list[tuple[int, int, bytes]]) -> bool:
    """True when the frame's PACKET_AUXDATA says its L4 checksum was left to offload."""
    for level, kind, data in ancillary:
        if level == SOL_PACKET and kind == PACKET_AUXDATA:
            return bool(struct.unpack_from("I", data)[0] & TP_STATUS_CSUMNOTREADY)
    return False


def _ones_sum(data: bytes) -> int:
    """Ones'-complement sum of 16-bit words in native byte order (RFC 1071: order-independent)."""
    if len(data) % 2:
        data += b"\0"
    total = sum(array.array("H", data))
    while total >> 16:
        total = (total & 0xFFFF) + (total >> 16)
    return total


def complete_checksum(frame: bytes) -> bytes:
    """Fill in the UDP or TCP checksum of an IPv4 frame its sender left to checksum offload.

    A veth passes such frames on with only the pseudo-header sum in the checksum field; a raw
    socket sees them that way, and forwarding them as they are makes the receiver drop them
    (InCsumErrors). Other frames are returned unchanged."""
    if len(frame) < 34 or frame[12:14] != b"\x08\x00":
        return frame
    ihl = 4 * (frame[14] & 0x0F)
    proto, l4 = frame[23], 14 + ihl
    total = struct.unpack_from("!H", frame, 16)[0]
    offset = {17: 6, 6: 16}.get(proto)
    if offset is None or struct.unpack_from("!H", frame, 20)[0] & 0x3FFF or l4 + offset + 2 > len(frame):
        return frame  # not UDP/TCP, or a fragment (fragments are checksummed in software anyway)
    end = 14 + total
    segment = bytearray(frame[l4:end])
    segment[offset : offset + 2] = b"\0\0"
    pseudo = frame[26:34] + bytes((0, proto)) + struct.pack("!H", len(segment))
    csum = ~_ones_sum(pseudo + bytes(segment)) & 0xFFFF
    if proto == 17 and csum == 0:
        csum = 0xFFFF  # 0 means "no checksum" in UDP over IPv4
    segment[offset : offset + 2] = struct.pack("=H", csum)
    return frame[:l4] + bytes(segment) + frame[end:]


def _set_receive_buffer(sock: socket.socket, size: int) -> None:
    """``size`` bytes of receive buffer: past ``net.core.rmem_max`` where the process may
    (SO_RCVBUFFORCE, CAP_NET_ADMIN), else as much as the limit allows."""
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, size)
    except OSError:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size)


def kernel_drops(sock: socket.socket) -> int:
    """Frames the kernel dropped on this socket since the last call (its receive buffer was full)."""
    try:
        _, drops = struct.unpack("II", sock.getsockopt(SOL_PACKET, PACKET_STATISTICS, 8))
    except OSError:
        return 0
    return drops


def request(control: str, req: dict, timeout: float = 5.0) -> dict:
    """Send one control request to a running switch; raises RuntimeError when it refuses."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout)
        sock.connect(control)
        sock.sendall(json.dumps(req).encode() + b"\n")
        data = b""
        while not data.endswith(b"\n"):
            chunk = sock.recv(65536)
            if not chunk:
                break
            data += chunk
    reply = json.loads(data)
    if not reply.get("ok"):
        raise RuntimeError(f"netemu: {reply.get('error', reply)}")
    return reply


def netem_command(dev: str, imp: Impairment) -> list[str]:
    """The ``tc`` command that gives a veth end the same impairment on a kernel with sch_netem.

    netem shapes what a device *sends*: for both directions of a link apply it to both ends."""
    if imp.partition:
        return ["tc", "qdisc", "replace", "dev", dev, "root", "netem", "loss", "100%"]
    cmd = ["tc", "qdisc", "replace", "dev", dev, "root", "netem", "loss", f"{100.0 * imp.loss:g}%"]
    if imp.delay > 0.0 or imp.jitter > 0.0:
        cmd += ["delay", f"{1000.0 * imp.delay:g}ms", f"{1000.0 * imp.jitter:g}ms"]
        if imp.jitter > 0.0 and imp.distribution == "normal":
            cmd += ["distribution", "normal"]
    return cmd


# ---------------------------------------------------------------------- command line
def _impairment_args(p: argparse.ArgumentParser, defaults: bool) -> None:
    d = Impairment() if defaults else None
    p.add_argument("--loss", type=float, default=d and d.loss, help="drop probability per frame and direction, 0..1")
    p.add_argument("--delay", type=float, default=d and d.delay, help="one-way delay per direction [s]")
    p.add_argument("--jitter", type=float, default=d and d.jitter, help="delay jitter [s] (uniform +-, or normal sd)")
    p.add_argument("--distribution", choices=DISTRIBUTIONS, default=d and d.distribution, help="jitter distribution")
    p.add_argument(
        "--direction", choices=DIRECTIONS, default=d and d.direction, help="both, in (from the host) or out (to it)"
    )


def _changes(args: argparse.Namespace) -> dict:
    keys = ("loss", "delay", "jitter", "distribution", "direction")
    out = {k: getattr(args, k) for k in keys if getattr(args, k) is not None}
    if getattr(args, "partition", False):
        out["partition"] = True
    if getattr(args, "heal", False):
        out["partition"] = False
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m formation_bringup.netemu", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    serve = sub.add_parser("serve", help="run the switch (inside the hub network namespace, as root)")
    serve.add_argument("--port", action="append", required=True, metavar="NAME=IFACE", help="one switch port")
    serve.add_argument("--control", default=None, help="unix socket for runtime changes (set, stats)")
    serve.add_argument("--seed", type=int, default=None, help="seed of the loss and jitter draws")
    _impairment_args(serve, defaults=True)
    change = sub.add_parser("set", help="change the impairment of a port of a running switch")
    change.add_argument("--control", required=True)
    change.add_argument("port", help="port name, or all")
    _impairment_args(change, defaults=False)
    cut = change.add_mutually_exclusive_group()
    cut.add_argument("--partition", action="store_true", help="cut the link (drop everything)")
    cut.add_argument("--heal", action="store_true", help="restore a cut link")
    stats = sub.add_parser("stats", help="impairment and frame counters of every port")
    stats.add_argument("--control", required=True)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.cmd != "serve":
        req = {"cmd": "stats"} if args.cmd == "stats" else {"cmd": "set", "port": args.port, **_changes(args)}
        try:
            print(json.dumps(request(args.control, req), indent=2))
        except (OSError, RuntimeError) as exc:
            print(f"netemu: {exc}", file=sys.stderr)
            return 1
        return 0
    ports = {}
    for item in args.port:
        name, sep, ifname = item.partition("=")
        if not sep or not name or not ifname:
            print(f"netemu: --port: expected NAME=IFACE, got {item!r}", file=sys.stderr)
            return 2
        ports[name] = ifname
    default = Impairment()
    try:
        default.update(**_changes(args))
        switch = Switch(ports, args.control, args.seed, default)
    except (OSError, ValueError) as exc:
        print(f"netemu: {exc}", file=sys.stderr)
        return 2

    def stop(signum: int, frame: object) -> None:
        switch.running = False

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    print(f"netemu: switching {', '.join(f'{n}={i}' for n, i in ports.items())}", flush=True)
    why = priority.claim_priority(SWITCH_NICE, "netemu")  # the session's autogroup too (formation_core.priority)
    if why is not None:
        print(f"{why}; the switch competes with the hosts", flush=True)
    try:
        switch.serve_forever()
    finally:
        switch.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
