"""Several hosts: the swarm flown over DDS across network namespaces joined by veth
pairs and an emulated switch, with faults on the links and by signals.

Topology: ``ground`` (planner, virtual leader, obstacle server and the launcher's monitor, which
writes metrics.json) and one namespace per aircraft; every agent's traffic to anyone crosses
its own link. Two real-time flights of scenarios/contrast.yaml (40 s each, about a minute of
wall time with start-up):

* 30 % loss on every aircraft link, multicast discovery (``SUBNET``) — the issue's acceptance
  test: the flight completes with no collision;
* 10 % loss and 50 ms +- 20 ms delay on every aircraft link, unicast discovery (``LOCALHOST`` +
  ``ROS_STATIC_PEERS``), uav6 cut off for 5 s mid-flight and uav7 killed (SIGKILL) later: no
  collision, the virtual leader ages uav6 out and takes it back when the link heals.

docs/reliability.md ("Several hosts and link faults") has the numbers; measure_netns.py
reproduces them.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from netns_flight import Fault, agent_hosts, first_listing, fly, impair_agents, track_recovery
from netns_topology import netns_available

ROOT = Path(__file__).resolve().parents[2]
CONTRAST = ROOT / "scenarios" / "contrast.yaml"
HOSTS = ["ground", *agent_hosts(7)]
PARTITION = (22.0, 27.0)  # [s] scenario time uav6 is cut off (after the sudden obstacle, 13-19 s)
KILL = "uav7@33"  # wall seconds after the flight starts (about scenario time 33 s)

pytestmark = [
    pytest.mark.ros,
    pytest.mark.slow,
    pytest.mark.realtime,
    pytest.mark.skipif(netns_available() is not None, reason=f"several hosts: {netns_available()}"),
]


def _check_links(flight, loss: float) -> None:
    """Every aircraft's traffic went through its own emulated link, with the loss asked for."""
    for host in HOSTS[1:]:
        port = flight.switch["ports"][host]
        assert port["rx"] > 2000, f"{host}: only {port['rx']} frames crossed its link"
        assert abs(port["lost_in"] / port["rx"] - loss) < 0.03, (host, port)
        began = flight.drops_began(host)  # (wall s, scenario t) of the first second with drops
        assert port["kernel_drops"] == 0 and port["send_errors"] == 0, (host, port, "drops from", began)


def test_contrast_across_namespaces_with_30pct_loss_has_no_collision(topology_factory, tmp_path: Path) -> None:
    topo = topology_factory(HOSTS, seed=30)
    impair_agents(topo, loss=0.3)
    flight = fly(topo, CONTRAST, tmp_path / "loss30", discovery="subnet")
    assert flight.returncode == 0, flight.log[-4000:]
    metrics = flight.metrics
    print(f"30 % loss: {metrics['collisions']} collision(s), track accuracy {metrics['track_accuracy_pct']:.1f} %")
    assert metrics["mode"] == "realtime" and metrics["sim_time_s"] >= 39.0
    assert metrics["collisions"] == 0, metrics
    _check_links(flight, 0.3)
    assert flight.switch["ports"]["ground"]["multicast_in"] > 0  # SUBNET: discovery by multicast


def test_delay_loss_partition_and_kill_across_namespaces(topology_factory, tmp_path: Path) -> None:
    topo = topology_factory(HOSTS, seed=10)
    impair_agents(topo, loss=0.1, delay=0.05, jitter=0.02)
    cut, heal = PARTITION
    faults = [Fault(cut, "uav6", {"partition": True}), Fault(heal, "uav6", {"partition": False})]
    flight = fly(
        topo,
        CONTRAST,
        tmp_path / "faults",
        faults=faults,
        discovery="peers",
        watch=[6],
        extra=["--kill", KILL],
    )
    assert flight.returncode == 0, flight.log[-4000:]
    metrics = flight.metrics
    print(f"faults: {metrics['collisions']} collision(s), track accuracy {metrics['track_accuracy_pct']:.1f} %")
    assert metrics["sim_time_s"] >= 39.0 and metrics["collisions"] == 0, metrics
    _check_links(flight, 0.1)
    assert all(p["multicast_in"] == 0 for p in flight.switch["ports"].values())  # peers: unicast only
    assert [f.at for _, _, f in flight.applied] == [cut, heal], flight.applied
    assert all(abs(t - f.at) < 1.0 for _, t, f in flight.applied), flight.applied  # on schedule
    # The windows below start when the switch had each change (the harness's own delay is not
    # the swarm's: on a loaded machine it can be a few tenths of a second).
    cut, heal = (t for _, t, _ in flight.applied)

    # Aged out: the virtual leader stops counting uav6 within its 1 s neighbour timeout (+ a tick
    # and the link's delay), and counts it again soon after the link heals.
    assert first_listing(flight, 6, True, cut - 3.0)["t"] < cut  # heard before the cut
    gone = first_listing(flight, 6, False, cut)
    assert gone is not None and gone["t"] - cut < 2.0, gone
    assert all(6 not in e["agents"] for e in flight.vl() if cut + 2.0 <= e["t"] <= heal)
    back = first_listing(flight, 6, True, heal)
    assert back is not None and back["t"] - heal < 3.0, back
    # Cut off, uav6 itself knew it: its states of the partition (delivered after the heal by the
    # reliable history) say DEGRADED.
    during = [e for e in flight.observed if e["topic"] == "state" and e["id"] == 6 and cut + 1.5 < e["t"] < heal]
    assert during and all(e["status"] == 1 for e in during), during[:5]
    recovered = track_recovery(flight, 6, heal)
    print(
        f"uav6: aged out {gone['t'] - cut:.1f} s after the cut, listed {back['t'] - heal:.1f} s after the heal, "
        f"back within tolerance {recovered} s after it"
    )

    # uav7 killed: the flight goes on without it.
    assert "uav7 exited with status -9" in flight.log
    late = [e for e in flight.vl() if e["t"] > 36.0]
    assert late and all(7 not in e["agents"] for e in late)
