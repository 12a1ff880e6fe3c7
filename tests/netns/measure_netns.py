"""Measure the several-hosts fault table of docs/reliability.md (root, a few minutes per case).

    sudo -E python tests/netns/measure_netns.py [--cases baseline loss30 ...] [--repeat N] [--out DIR]

Each case is one real-time flight of scenarios/contrast.yaml across network namespaces (one per
aircraft, one for the ground processes) joined by the userspace link emulator; it prints one
markdown row per flight: collisions, track accuracy, closest approach and the recovery times
that apply (partition: how long until the virtual leader stops counting the cut-off aircraft,
counts it again after the heal, and until that aircraft is back within the tracking tolerance;
kill: how long until the killed aircraft is no longer counted).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from netns_flight import (  # noqa: E402
    Fault,
    agent_error,
    agent_hosts,
    first_listing,
    fly,
    impair_agents,
    track_recovery,
)
from netns_topology import Topology, netns_available  # noqa: E402

CONTRAST = HERE.parents[1] / "scenarios" / "contrast.yaml"
CUT, HEAL = 22.0, 27.0
KILL_AT = 33.0
TOLERANCE = 10.0  # [m] contrast.yaml's tracking_tolerance


@dataclass
class Case:
    name: str
    fault: str
    parameters: str
    links: dict = field(default_factory=dict)  # impairment of every aircraft link
    faults: list[Fault] = field(default_factory=list)
    extra: list[str] = field(default_factory=list)
    discovery: str = "subnet"
    separate: bool = False  # agents started by hand, launcher with --external (real machines)


LOSS30_IN = {"loss": 0.3, "direction": "in"}
DELAY = {"delay": 0.05, "jitter": 0.02}
KILL = ["--kill", f"uav7@{KILL_AT:g}"]
CASES = {
    "baseline": Case("baseline", "none", "clean links"),
    "loss10": Case("loss10", "packet loss", "10 % per link and direction", {"loss": 0.1}),
    "loss30": Case("loss30", "packet loss", "30 % per link and direction", {"loss": 0.3}),
    "loss30in": Case("loss30in", "packet loss", "30 % of what each aircraft sends (netem on its veth)", LOSS30_IN),
    "delay": Case("delay", "delay + jitter", "50 ms +- 20 ms (uniform) per link and direction", DELAY),
    "partition": Case(
        "partition",
        "partition",
        f"uav6 cut off t = {CUT:g}-{HEAL:g} s",
        faults=[Fault(CUT, "uav6", {"partition": True}), Fault(HEAL, "uav6", {"partition": False})],
    ),
    "kill": Case("kill", "killed agent", f"SIGKILL uav7 {KILL_AT:g} s into the flight", extra=KILL),
    "remote": Case(
        "remote",
        "none",
        "clean links; each agent started by hand on its host, `formation launch --external` on the ground",
        separate=True,
    ),
    "server": Case("server", "none", "clean links, Fast DDS discovery server on the ground host", discovery="server"),
    "combined": Case(
        "combined",
        "all of them",
        "10 % loss + 50 +- 20 ms on every link, uav6 cut 22-27 s, uav7 killed at 33 s, static peers",
        {"loss": 0.1, **DELAY},
        [Fault(CUT, "uav6", {"partition": True}), Fault(HEAL, "uav6", {"partition": False})],
        KILL,
        "peers",
    ),
}


def recovery(case: Case, flight) -> str:
    """The recovery times that apply to this case, as text."""
    parts = []
    if any(f.changes.get("partition") for f in case.faults):
        cut, heal = (t for _, t, _ in flight.applied)  # when the switch had them (netns_flight.ScenarioClock)
        gone = first_listing(flight, 6, False, cut)
        back = first_listing(flight, 6, True, heal)
        track = track_recovery(flight, 6, heal)
        parts.append(f"uav6 aged out {gone['t'] - cut:.1f} s after the cut" if gone else "uav6 never aged out")
        parts.append(f"counted again {back['t'] - heal:.1f} s after the heal" if back else "never counted again")
        t, err = agent_error(flight, 6)
        worst = float(err[t >= cut].max())
        back_in = t[(t >= heal) & (err <= TOLERANCE)]
        if track is None and back_in.size:
            parts.append(f"worst error {worst:.0f} m, within tolerance {back_in[0] - heal:.1f} s after the heal")
        elif track is None:
            parts.append(f"worst error {worst:.0f} m, still {err[-1]:.1f} m off at the end")
        else:
            parts.append(f"worst error {worst:.0f} m, within tolerance {track:.1f} s after the heal")
    if any(a.startswith("uav7@") for a in case.extra):
        last = max((e["t"] for e in flight.observed if e["topic"] == "state" and e["id"] == 7), default=None)
        gone = first_listing(flight, 7, False, last) if last is not None else None
        parts.append(f"uav7 aged out {gone['t'] - last:.1f} s after its last state" if gone else "uav7 never aged out")
    return "; ".join(parts) or "-"


def run_case(case: Case, out: Path, seed: int) -> dict:
    with Topology.create(["ground", *agent_hosts(7)], seed=seed) as topo:
        if case.links:
            impair_agents(topo, **case.links)
        flight = fly(
            topo,
            CONTRAST,
            out,
            faults=case.faults,
            discovery=case.discovery,
            watch=[6, 7],
            extra=case.extra,
            separate=case.separate,
        )
    m = flight.metrics
    row = {
        "case": case.name,
        "fault": case.fault,
        "parameters": case.parameters,
        "returncode": flight.returncode,
        "collisions": m.get("collisions"),
        "track_accuracy_pct": m.get("track_accuracy_pct"),
        "min_interagent_distance_m": m.get("min_interagent_distance_m"),
        "recovery": recovery(case, flight) if m else "no report",
        "wall_s": flight.wall_s,
        "out": str(out),
    }
    return row


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", nargs="*", default=list(CASES), choices=list(CASES))
    p.add_argument("--repeat", type=int, default=1, help="flights per case")
    p.add_argument("--out", default=None, help="keep every flight's outputs here (default: a temporary directory)")
    args = p.parse_args()
    why = netns_available()
    if why:
        print(f"measure_netns: {why}", file=sys.stderr)
        return 2
    out = Path(args.out or tempfile.mkdtemp(prefix="fns-measure-"))
    print("| fault | parameters | collisions | track accuracy | closest approach | time to recover |")
    print("|---|---|---|---|---|---|")
    rows = []
    for name in args.cases:
        for k in range(args.repeat):
            row = run_case(CASES[name], out / f"{name}-{k}", seed=100 + len(rows))
            rows.append(row)
            acc = row["track_accuracy_pct"]
            dist = row["min_interagent_distance_m"]
            print(
                f"| {row['fault']} | {row['parameters']} | {row['collisions']} | "
                f"{'-' if acc is None else f'{acc:.1f} %'} | {'-' if dist is None else f'{dist:.1f} m'} | "
                f"{row['recovery']} |",
                flush=True,
            )
    (out / "table.json").write_text(json.dumps(rows, indent=2))
    print(f"measure_netns: flights in {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
