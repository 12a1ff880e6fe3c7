"""Network namespaces for a swarm spread over several hosts, joined through an emulated switch.

One namespace per host (``ground`` for the planner, virtual leader, obstacle server and the
launcher's monitor; ``uav1`` ... ``uavN`` for the aircraft) and one ``hub`` namespace holding
the other end of every host's veth pair. In the hub, ``python -m formation_bringup.netemu``
switches frames between the ports with per-link loss, delay and partition (the kernel of this
project's CI has no ``sch_netem``; see that module). Every name starts with a per-run prefix
(``fns<pid>``) so parallel runs never meet, and :meth:`Topology.destroy` removes everything it
made, including processes still running inside its namespaces.

    with Topology.create(["ground", "uav1", "uav2"]) as topo:
        subprocess.run([*topo.exec_prefix("uav1"), "ping", "-c1", topo.ip("ground")])
        topo.impair("uav1", loss=0.3)
"""

from __future__ import annotations

import contextlib
import functools
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from formation_bringup import netemu

SUBNET = "10.77.0"  # /24 of the emulated LAN; isolated inside this run's namespaces
HOST_IFNAME = "eth0"  # the host end of its veth pair, inside the host's namespace


@functools.cache
def netns_available() -> str | None:
    """None when namespaces can be made here, else why not (for pytest.skip)."""
    if sys.platform != "linux":
        return "network namespaces need Linux"
    if os.geteuid() != 0:
        return "creating network namespaces and raw sockets needs root"
    if shutil.which("ip") is None:
        return "iproute2 (`ip`) is not installed"
    name = f"fns{os.getpid()}-probe"
    made = subprocess.run(["ip", "netns", "add", name], capture_output=True, text=True)
    if made.returncode != 0:
        return f"`ip netns add` failed: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", name], capture_output=True)
    return None


def _ip(*args: str) -> None:
    out = subprocess.run(["ip", *args], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {out.stderr.strip()}")


@dataclass
class Topology:
    """Host namespaces on one emulated switch; build it with :meth:`create`."""

    prefix: str
    hosts: list[str]
    workdir: Path
    made: list[str] = field(default_factory=list)  # namespaces created, for destroy()
    switch: subprocess.Popen | None = None

    # ------------------------------------------------------------------ names
    @property
    def hub(self) -> str:
        return f"{self.prefix}-hub"

    @property
    def control(self) -> str:
        """Unix socket of the switch (see :func:`formation_bringup.netemu.request`)."""
        return str(self.workdir / "netemu.sock")

    def netns(self, host: str) -> str:
        return f"{self.prefix}-{host}"

    def ip(self, host: str) -> str:
        return f"{SUBNET}.{self.hosts.index(host) + 1}"

    def exec_prefix(self, host: str) -> list[str]:
        """argv prefix that runs a command in the namespace of ``host``."""
        return ["ip", "netns", "exec", self.netns(host)]

    # ------------------------------------------------------------------ life cycle
    @classmethod
    def create(cls, hosts: Sequence[str], prefix: str | None = None, seed: int | None = None) -> Topology:
        """Namespaces, veth pairs, addresses and the running switch; undone if any step fails."""
        topo = cls(prefix or f"fns{os.getpid()}", list(hosts), Path(tempfile.mkdtemp(prefix="fns-")))
        try:
            topo._build(seed)
        except BaseException:
            topo.destroy()
            raise
        return topo

    def _build(self, seed: int | None) -> None:
        _ip("netns", "add", self.hub)
        self.made.append(self.hub)
        subprocess.run(
            [*self._in(self.hub), "sysctl", "-qw", "net.ipv6.conf.all.disable_ipv6=1"], capture_output=True, check=False
        )
        ports = []
        for k, host in enumerate(self.hosts, start=1):
            ns = self.netns(host)
            _ip("netns", "add", ns)
            self.made.append(ns)
            hub_if = f"p{k}"
            _ip("link", "add", HOST_IFNAME, "netns", ns, "type", "veth", "peer", "name", hub_if, "netns", self.hub)
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "addr", "add", f"{self.ip(host)}/24", "dev", HOST_IFNAME)
            _ip("-n", ns, "link", "set", HOST_IFNAME, "up")
            # DDS discovery multicasts (239.255.0.1): without a route the kernel refuses to send them.
            _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", HOST_IFNAME)
            _ip("-n", self.hub, "link", "set", hub_if, "up")
            ports += ["--port", f"{host}={hub_if}"]
        argv = [*self._in(self.hub), sys.executable, "-m", "formation_bringup.netemu", "serve", *ports]
        argv += ["--control", self.control] + (["--seed", str(seed)] if seed is not None else [])
        log = open(self.workdir / "netemu.log", "wb")  # noqa: SIM115 - lives as long as the switch
        self.switch = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        log.close()
        deadline = time.monotonic() + 20.0
        while True:
            with contextlib.suppress(OSError):
                netemu.request(self.control, {"cmd": "stats"}, timeout=1.0)
                return
            if self.switch.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"netemu did not start: {(self.workdir / 'netemu.log').read_text()[-2000:]}")
            time.sleep(0.1)

    def _in(self, ns: str) -> list[str]:
        return ["ip", "netns", "exec", ns]

    def destroy(self) -> None:
        """Stop the switch and every process left in the namespaces, delete the namespaces."""
        if self.switch is not None and self.switch.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.switch.pid, signal.SIGTERM)
            try:
                self.switch.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.switch.pid, signal.SIGKILL)
                self.switch.wait()
        for ns in reversed(self.made):
            for sig in (signal.SIGTERM, signal.SIGKILL):
                pids = self.pids(ns)
                for pid in pids:  # only processes inside this run's own namespaces
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(pid, sig)
                deadline = time.monotonic() + 3.0
                while pids and self.pids(ns) and time.monotonic() < deadline:
                    time.sleep(0.05)
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        self.made.clear()
        shutil.rmtree(self.workdir, ignore_errors=True)

    @staticmethod
    def pids(ns: str) -> list[int]:
        out = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True)
        return [int(p) for p in out.stdout.split()] if out.returncode == 0 else []

    def __enter__(self) -> Topology:
        return self

    def __exit__(self, *exc: object) -> None:
        self.destroy()

    # ------------------------------------------------------------------ faults
    def impair(self, host: str, **changes: object) -> dict:
        """Set loss / delay / jitter / distribution / partition of ``host``'s link (or "all")."""
        return netemu.request(self.control, {"cmd": "set", "port": host, **changes})

    def stats(self) -> dict:
        return netemu.request(self.control, {"cmd": "stats"})
