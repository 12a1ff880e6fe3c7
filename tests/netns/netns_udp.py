"""UDP probes across the emulated links (the namespaces have no ping): an echo server and a client.

    python netns_udp.py echo PORT [--group 239.255.0.77]
    python netns_udp.py probe HOST PORT --count N --interval S   -> JSON {"sent", "received", "rtt_ms"}

``--group`` makes the echo server also join a multicast group, so a probe sent to the group
checks that multicast crosses the switch (what DDS SPDP discovery needs).
"""

from __future__ import annotations

import argparse
import json
import socket
import struct
import sys
import time


def echo(port: int, group: str | None) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("", port))
    if group:
        mreq = struct.pack("4s4s", socket.inet_aton(group), socket.inet_aton("0.0.0.0"))
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)
    print("ready", flush=True)
    while True:
        data, addr = sock.recvfrom(2048)
        sock.sendto(data, addr)


def probe(host: str, port: int, count: int, interval: float, wait: float) -> dict:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
    sock.setblocking(False)
    sent: dict[int, float] = {}
    rtts: dict[int, float] = {}
    deadline = None
    k = 0
    while True:
        now = time.monotonic()
        if k < count:
            sent[k] = now
            sock.sendto(struct.pack("!I", k), (host, port))
            k += 1
            if k == count:
                deadline = now + wait
        try:
            while True:
                data, _ = sock.recvfrom(2048)
                seq = struct.unpack("!I", data[:4])[0]
                rtts.setdefault(seq, time.monotonic() - sent[seq])
        except BlockingIOError:
            pass
        if deadline is not None and time.monotonic() > deadline:
            break
        time.sleep(interval)
    values = sorted(rtts.values())
    return {"sent": count, "received": len(rtts), "rtt_ms": [1000.0 * v for v in values]}


def main() -> int:
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("echo")
    e.add_argument("port", type=int)
    e.add_argument("--group", default=None)
    q = sub.add_parser("probe")
    q.add_argument("host")
    q.add_argument("port", type=int)
    q.add_argument("--count", type=int, default=100)
    q.add_argument("--interval", type=float, default=0.005)
    q.add_argument("--wait", type=float, default=1.0)
    args = p.parse_args()
    if args.cmd == "echo":
        echo(args.port, args.group)
        return 0
    print(json.dumps(probe(args.host, args.port, args.count, args.interval, args.wait)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
