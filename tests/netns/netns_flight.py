"""Fly a scenario with ``formation launch`` across a :class:`netns_topology.Topology`.

The launcher (and with it the monitor that writes metrics.json), the planner, the virtual leader
and the obstacle server run in the ``ground`` namespace; each agent in its own (``--netns
uavI=NS``). Discovery goes over the emulated links, either by multicast (``SUBNET``) or by
unicast to the listed addresses of every host (``LOCALHOST`` + ``ROS_STATIC_PEERS``), or through
a Fast DDS discovery server in the ground namespace (``ROS_DISCOVERY_SERVER``). A ground
observer (netns_observer.py) logs the virtual leader's samples, which gives the scenario time:
link faults are scheduled in scenario time and applied through the switch's control socket
while the swarm flies.

Scenario time is read from the wall clock (:class:`ScenarioClock`), not from the newest sample
the observer wrote: on a loaded machine the observer can fall a second or more behind the
swarm, and a fault scheduled by its newest sample would land that much late in the flight.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from netns_topology import Topology

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
OBSERVER = HERE / "netns_observer.py"
DISCOVERY_SERVER_PORT = 11811


@dataclass
class Fault:
    """Set ``changes`` (netemu impairment fields) on the link of ``host`` at scenario time ``at``."""

    at: float
    host: str
    changes: dict


@dataclass
class Flight:
    """What one flight left behind."""

    returncode: int
    out: Path
    log: str
    metrics: dict
    observed: list[dict]
    #: (wall, scenario t, fault): when the switch had it, by the wall clock (ScenarioClock)
    applied: list[tuple[float, float, Fault]] = field(default_factory=list)
    wall_s: float = 0.0
    switch: dict = field(default_factory=dict)
    switch_trace: list[dict] = field(default_factory=list)  # (wall s, scenario t, per-port counters) each second

    def drops_began(self, host: str) -> tuple[float, float] | None:
        """(wall s, scenario t) of the first counter sample with kernel drops on ``host``'s port."""
        for sample in self.switch_trace:
            if sample["ports"].get(host, {}).get("kernel_drops", 0):
                return sample["wall_s"], sample["t"]
        return None

    def vl(self) -> list[dict]:
        return [e for e in self.observed if e["topic"] == "vl"]


def flight_env(topo: Topology, domain: int, discovery: str) -> dict[str, str]:
    """Environment of every process of the flight: the run's domain, UDP only, and discovery
    over the links: ``subnet`` (multicast), ``peers`` (unicast to every host's address) or
    ``server`` (every participant a client of the discovery server on the ground host)."""
    env = dict(os.environ)
    env.update({"ROS_DOMAIN_ID": str(domain), "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4", "PYTHONUNBUFFERED": "1"})
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env.pop("ROS_STATIC_PEERS", None)
    env.pop("ROS_DISCOVERY_SERVER", None)
    # the test session's loopback-only Fast DDS profile (formation_bringup.isolation): not across hosts
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    if discovery == "subnet":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    elif discovery == "peers":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env["ROS_STATIC_PEERS"] = ";".join(topo.ip(h) for h in topo.hosts)
    elif discovery == "server":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"  # leave Fast DDS's client set-up alone
        env["ROS_DISCOVERY_SERVER"] = f"{topo.ip('ground')}:{DISCOVERY_SERVER_PORT}"
    else:
        raise ValueError(f"discovery: expected subnet, peers or server, got {discovery!r}")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(HERE), env.get("PYTHONPATH", "")) if p)
    return env


def _stop(proc: subprocess.Popen, grace: float = 15.0) -> None:
    if proc.poll() is not None:
        return
    for sig, wait in ((signal.SIGINT, grace), (signal.SIGKILL, 5.0)):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        try:
            proc.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


class ScenarioClock:
    """The virtual leader's scenario time read from the wall clock (one monotonic clock for all
    namespaces of a machine), from the observer's virtual-leader lines: the launcher monitor's
    estimate (:class:`formation_bringup.monitor.WallToScenario`, the smallest ``wall - t`` seen:
    a sample the observer handled late only has a larger one)."""

    def __init__(self) -> None:
        from formation_bringup.monitor import WallToScenario

        self._clock = WallToScenario()
        self._seen = 0

    def note(self, observed: list[dict]) -> None:
        """Take the virtual-leader samples appended to ``observed`` since the last call."""
        for e in observed[self._seen :]:
            if e["topic"] == "vl":
                self._clock.observe(e["wall"], e["t"])
        self._seen = len(observed)

    def at(self, wall: float) -> float:
        """Scenario time at monotonic time ``wall`` (-1 before the first sample)."""
        t = self._clock.scenario_time(wall)
        return -1.0 if t is None else t


def _read_new(path: Path, pos: int, into: list[dict]) -> int:
    """Append the complete JSON lines written to ``path`` since byte ``pos``; the new position."""
    try:
        with open(path, "rb") as f:
            f.seek(pos)
            data = f.read()
    except FileNotFoundError:
        return pos
    end = data.rfind(b"\n") + 1
    for line in data[:end].splitlines():
        with contextlib.suppress(ValueError):
            into.append(json.loads(line))
    return pos + end


def _remote_agents(topo: Topology, scenario: Path, agents: list[str]) -> list[list[str]]:
    """argvs of agents started by hand on their own hosts (the docs' real-machines recipe): the
    very command lines ``formation launch`` would use, under ``ip netns exec``."""
    from formation_bringup.commands.launch import node_specs
    from formation_core.scenario import load_scenario

    sc = load_scenario(scenario)
    specs = node_specs(str(scenario), sc.num_agents, sc.method_default, "realtime")
    return [[*topo.exec_prefix(s.name), *s.argv] for s in specs if s.name in agents]


def fly(
    topo: Topology,
    scenario: Path,
    out: Path,
    domain: int | None = None,
    *,
    faults: list[Fault] = (),
    discovery: str = "subnet",
    watch: list[int] = (),
    extra: list[str] = (),
    separate: bool = False,
    timeout: float = 240.0,
) -> Flight:
    """``formation launch SCENARIO --mode realtime`` across the namespaces, faults on schedule.

    Args:
        faults: link changes in scenario time (applied when the wall clock reaches that time, ScenarioClock).
        watch: agent ids whose states the observer logs too.
        extra: more ``formation launch`` arguments (e.g. ``--kill uav7@30``).
        separate: start the agents here, each on its host, and the launcher with ``--external``
            (as on real machines) instead of letting the launcher start them with ``--netns``.
        domain: the run's ROS_DOMAIN_ID; by default a free one, leased for the flight
            (formation_bringup.domains), so that no other run on this machine takes it.
    """
    with _flight_lease(domain) as held:
        return _fly(topo, scenario, out, held, faults, discovery, watch, extra, separate, timeout)


@contextlib.contextmanager
def _flight_lease(domain: int | None):
    """The flight's domain, leased by this process for the flight (``domain`` itself, or the first
    free one of the test session's range)."""
    from formation_bringup.domains import lease, lease_free

    lo, _, hi = (os.environ.get("FORMATION_TEST_DOMAINS") or "1-100").partition("-")
    candidates = range(int(lo), int(hi) + 1)
    start = os.getpid() % len(candidates)
    held = (
        lease(domain)
        if domain is not None
        else lease_free(candidates[(start + i) % len(candidates)] for i in range(len(candidates)))
    )
    with held:
        yield held.domain


def _fly(
    topo: Topology,
    scenario: Path,
    out: Path,
    domain: int,
    faults: list[Fault],
    discovery: str,
    watch: list[int],
    extra: list[str],
    separate: bool,
    timeout: float,
) -> Flight:
    from formation_bringup.domains import HELD_ENV

    out.mkdir(parents=True, exist_ok=True)
    env = flight_env(topo, domain, discovery)
    env[HELD_ENV] = str(domain)  # _flight_lease holds it
    ground = topo.exec_prefix("ground")
    agents = [h for h in topo.hosts if h != "ground"]
    argv = [*ground, sys.executable, "-m", "formation_bringup.cli", "launch", str(scenario), "--mode", "realtime"]
    argv += ["--domain", str(domain), "--out", str(out / "run"), "--no-figures", *extra]
    argv += [f"--external={','.join(agents)}"] if separate else [f"--netns={h}={topo.netns(h)}" for h in agents]
    side = []  # started before the launcher, stopped after it, in reverse order
    if discovery == "server":
        side.append([*ground, "fastdds", "discovery", "-i", "0", "-l", topo.ip("ground")])
        side[-1] += ["-p", str(DISCOVERY_SERVER_PORT)]
    observed_path = out / "observer.jsonl"
    side.append([*ground, sys.executable, str(OBSERVER), "--out", str(observed_path)])
    side[-1] += ["--states", *map(str, watch)] if watch else []
    side += _remote_agents(topo, scenario, agents) if separate else []
    log_path = out / "launch.log"
    pending = sorted(faults, key=lambda f: f.at)
    observed: list[dict] = []
    applied: list[tuple[float, float, Fault]] = []
    clock = ScenarioClock()
    pos = 0
    started = time.monotonic()
    trace: list[dict] = []  # the switch's counters once a second: when did a link misbehave?
    next_sample = started
    with open(log_path, "wb") as log:
        popen = {"env": env, "cwd": ROOT, "stdout": log, "stderr": subprocess.STDOUT, "start_new_session": True}
        helpers = [subprocess.Popen(a, **popen) for a in side]
        launcher = subprocess.Popen(argv, **popen)
        try:
            while launcher.poll() is None:
                if time.monotonic() - started > timeout:
                    raise TimeoutError(f"flight did not end within {timeout:.0f} s (log: {log_path})")
                pos = _read_new(observed_path, pos, observed)
                clock.note(observed)
                t_now = clock.at(time.monotonic())
                while pending and t_now >= pending[0].at:
                    fault = pending.pop(0)
                    topo.impair(fault.host, **fault.changes)
                    done = time.monotonic()  # the switch has it: the scenario time it took effect
                    applied.append((done, clock.at(done), fault))
                if time.monotonic() >= next_sample:
                    next_sample += 1.0
                    _sample_switch(topo, trace, time.monotonic() - started, t_now)
                time.sleep(0.05)
        finally:
            _stop(launcher)
            time.sleep(0.5)  # the observer still gets what the launcher's last spin got
            for proc in reversed(helpers):
                _stop(proc, grace=5.0)
    _read_new(observed_path, pos, observed)
    switch = topo.stats()
    trace.append({"wall_s": time.monotonic() - started, "t": None, "ports": _counters(switch)})
    (out / "switch.jsonl").write_text("".join(json.dumps(x) + "\n" for x in trace))
    metrics_path = out / "run" / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.exists() else {}
    return Flight(
        returncode=launcher.returncode,
        out=out,
        log=log_path.read_text(errors="replace"),
        metrics=metrics,
        observed=observed,
        applied=applied,
        wall_s=time.monotonic() - started,
        switch=switch,
        switch_trace=trace,
    )


def _counters(stats: dict) -> dict:
    """The cumulative counters of each port of a switch snapshot (no impairment fields)."""
    keys = ("rx", "tx", "lost_in", "lost_out", "partitioned", "send_errors", "kernel_drops")
    return {name: {k: port[k] for k in keys} for name, port in stats.get("ports", {}).items()}


def _sample_switch(topo: Topology, trace: list[dict], wall_s: float, t: float) -> None:
    with contextlib.suppress(OSError, RuntimeError, ValueError):  # a busy switch: the next second tells
        trace.append({"wall_s": wall_s, "t": t, "ports": _counters(topo.stats())})


# ---------------------------------------------------------------------- reading a flight
def agent_hosts(n: int) -> list[str]:
    return [f"uav{i}" for i in range(1, n + 1)]


def impair_agents(topo: Topology, **changes: object) -> None:
    """The same impairment on every aircraft's link (the ground link stays clean)."""
    for host in topo.hosts:
        if host != "ground":
            topo.impair(host, **changes)


def first_listing(flight: Flight, agent: int, listed: bool, after: float) -> dict | None:
    """The first virtual-leader sample at scenario time >= ``after`` that lists ``agent``
    (``listed``) or leaves it out (not ``listed``); None if there is none."""
    for e in sorted(flight.vl(), key=lambda e: e["t"]):
        if e["t"] >= after and (agent in e["agents"]) == listed:
            return e
    return None


def agent_error(flight: Flight, agent: int):
    """(t, |p - p*|) of ``agent`` over the flight, from its trajectory.npz."""
    import numpy as np
    from formation_core.record_io import load_trajectory

    record = load_trajectory(flight.out / "run" / "trajectory.npz")
    return record.t, np.linalg.norm(record.p[:, agent - 1] - record.p_star[:, agent - 1], axis=1)


def track_recovery(flight: Flight, agent: int, after: float, hold: float = 1.0) -> float | None:
    """Scenario time from ``after`` until ``agent`` is back within the tracking tolerance (and
    stays there for ``hold`` s), from the flight's trajectory.npz; None if it never is."""
    import numpy as np
    from formation_core.record_io import load_trajectory

    record = load_trajectory(flight.out / "run" / "trajectory.npz")
    err = np.linalg.norm(record.p[:, agent - 1] - record.p_star[:, agent - 1], axis=1)
    ok = err <= record.tracking_tolerance
    dt = float(record.t[1] - record.t[0])
    span = max(1, round(hold / dt))
    for k in np.flatnonzero(record.t >= after):
        if ok[k : k + span].all() and k + span <= len(ok):
            return float(record.t[k] - after)
    return None
