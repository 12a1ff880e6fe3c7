"""The userspace link emulator (formation_bringup.netemu): impairment maths without root, then
the switch itself between three network namespaces (root): forwarding, multicast, loss, delay
with jitter, one-way loss, partition and heal, and the control socket's refusals."""

from __future__ import annotations

import json
import random
import socket
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from netns_topology import netns_available

from formation_bringup import netemu

HERE = Path(__file__).resolve().parent
UDP_TOOL = HERE / "netns_udp.py"
ECHO_PORT = 5555
GROUP = "239.255.0.77"


# ---------------------------------------------------------------------- no root needed
def _reference_checksum(src: bytes, dst: bytes, udp: bytes) -> int:
    """RFC 768 the slow, obvious way (big-endian words)."""
    data = src + dst + bytes((0, 17)) + struct.pack("!H", len(udp)) + udp
    data += b"\0" * (len(data) % 2)
    total = sum(struct.unpack(f"!{len(data) // 2}H", data))
    while total >> 16:
        total = (total & 0xFFFF) + (total >> 16)
    return ~total & 0xFFFF or 0xFFFF


def _udp_frame(payload: bytes, checksum: int, flags_frag: int = 0) -> bytes:
    src, dst = socket.inet_aton("10.77.0.2"), socket.inet_aton("10.77.0.1")
    udp = struct.pack("!HHHH", 40000, 7400, 8 + len(payload), checksum) + payload
    ip = struct.pack("!BBHHHBBH4s4s", 0x45, 0, 20 + len(udp), 1, flags_frag, 64, 17, 0, src, dst)
    eth = bytes.fromhex("02000000000102000000000208 00".replace(" ", ""))
    return eth + ip + udp


def test_complete_checksum_fills_in_what_offload_left_out() -> None:
    payload = b"RTPS\x02\x03" + bytes(range(57))  # odd length on purpose
    good = _udp_frame(payload, 0)
    udp = good[34:]
    expected = _reference_checksum(good[26:30], good[30:34], udp)
    partial = _udp_frame(payload, 0x1234)  # whatever the sender left in the field
    fixed = netemu.complete_checksum(partial)
    assert struct.unpack_from("!H", fixed, 40)[0] == expected
    assert fixed[:40] == partial[:40] and fixed[42:] == partial[42:]
    fragment = _udp_frame(payload, 0x1234, flags_frag=0x2000)  # more-fragments: left alone
    assert netemu.complete_checksum(fragment) == fragment
    arp = bytes(12) + b"\x08\x06" + bytes(28)
    assert netemu.complete_checksum(arp) == arp


def test_impairment_draws_and_validation() -> None:
    rng = random.Random(1)
    imp = netemu.Impairment()
    imp.update(loss=0.3, delay=0.05, jitter=0.02)
    lost = sum(imp.drops(rng, "in") for _ in range(20000)) / 20000
    assert 0.28 < lost < 0.32
    delays = [imp.latency(rng, "out") for _ in range(20000)]
    assert min(delays) >= 0.03 and max(delays) <= 0.07 and abs(sum(delays) / len(delays) - 0.05) < 1e-3
    imp.update(distribution="normal")
    normal = [imp.latency(rng, "in") for _ in range(20000)]
    assert min(normal) >= 0.0 and abs(sum(normal) / len(normal) - 0.05) < 1e-3 and max(normal) > 0.09
    imp.update(direction="in")
    assert imp.latency(rng, "out") == 0.0 and not any(imp.drops(rng, "out") for _ in range(1000))
    imp.update(partition=True)
    assert imp.drops(rng, "out") and imp.drops(rng, "in")
    for bad in ({"loss": 1.5}, {"delay": -0.1}, {"jitter": float("nan")}, {"distribution": "pareto"}, {"rate": 1}):
        with pytest.raises(ValueError):
            netemu.Impairment().update(**bad)


def test_netem_command_is_the_kernel_equivalent() -> None:
    imp = netemu.Impairment(loss=0.3, delay=0.05, jitter=0.02)
    assert netemu.netem_command("veth0", imp) == [
        *("tc", "qdisc", "replace", "dev", "veth0", "root", "netem"),
        *("loss", "30%", "delay", "50ms", "20ms"),
    ]
    assert netemu.netem_command("veth0", netemu.Impairment(partition=True))[-2:] == ["loss", "100%"]


# ---------------------------------------------------------------------- the switch (root)
needs_netns = pytest.mark.skipif(netns_available() is not None, reason=f"several hosts: {netns_available()}")


def _probe(topo, host: str, target: str, count: int, interval: float = 0.002) -> dict:
    argv = [*topo.exec_prefix(host), sys.executable, str(UDP_TOOL), "probe", target, str(ECHO_PORT)]
    out = subprocess.run(
        [*argv, "--count", str(count), "--interval", str(interval), "--wait", "0.5"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@needs_netns
def test_switch_forwards_and_impairs_between_namespaces(topology_factory) -> None:
    topo = topology_factory(["ground", "uav1", "uav2"], seed=3)
    echo = subprocess.Popen(
        [*topo.exec_prefix("ground"), sys.executable, str(UDP_TOOL), "echo", str(ECHO_PORT), "--group", GROUP],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert echo.stdout.readline().strip() == "ready"
        ground = topo.ip("ground")
        clean = _probe(topo, "uav1", ground, 200)
        assert clean["received"] == 200  # nothing lost on a clean link
        assert _probe(topo, "uav2", GROUP, 100)["received"] == 100  # multicast crosses (DDS SPDP)

        topo.impair("uav1", loss=0.3)  # both directions: a round trip survives with 0.7^2 = 0.49
        lossy = _probe(topo, "uav1", ground, 1000, interval=0.001)
        assert 0.41 < lossy["received"] / 1000 < 0.57, lossy["received"]  # 0.49 +- 5 sigma (0.016)
        port = topo.stats()["ports"]["uav1"]
        # p = 0.3 over ~1000 frames: sigma = 0.0145; +-5 sigma (0.249 was seen once at 3.5 sigma)
        assert 0.227 < port["lost_in"] / port["rx"] < 0.373
        topo.impair("uav1", direction="in")  # like netem on the host's veth: requests only
        one_way = _probe(topo, "uav1", ground, 1000, interval=0.001)
        assert 0.63 < one_way["received"] / 1000 < 0.77, one_way["received"]

        topo.impair("uav1", loss=0.0, direction="both", delay=0.05, jitter=0.02)
        delayed = _probe(topo, "uav1", ground, 100, interval=0.01)
        rtt = delayed["rtt_ms"]
        assert delayed["received"] == 100
        assert rtt[0] >= 60.0 and rtt[-1] <= 160.0, (rtt[0], rtt[-1])  # two crossings of 50 +- 20 ms
        assert rtt[-1] - rtt[0] > 30.0  # jitter, not a constant delay
        assert _probe(topo, "uav2", ground, 50)["received"] == 50  # the other link is not delayed

        topo.impair("uav1", delay=0.0, jitter=0.0, partition=True)
        assert _probe(topo, "uav1", ground, 100)["received"] == 0
        assert _probe(topo, "uav2", ground, 50)["received"] == 50
        topo.impair("uav1", partition=False)
        assert _probe(topo, "uav1", ground, 100)["received"] == 100  # healed

        with pytest.raises(RuntimeError, match="unknown port"):
            topo.impair("uav9", loss=0.1)
        with pytest.raises(RuntimeError, match="loss"):
            topo.impair("uav1", loss=2.0)
        stats = topo.stats()["ports"]
        assert all(p["send_errors"] == 0 and p["kernel_drops"] == 0 for p in stats.values()), stats
    finally:
        echo.kill()
        echo.wait()
