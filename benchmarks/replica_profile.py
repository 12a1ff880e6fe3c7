"""Per-process CPU of a replicated flight, from /proc: which process costs what, start-up apart.

    python benchmarks/replica_profile.py SCENARIO --domain 180 [--replicas 2] [--mode realtime] [--launch-args '...']

Runs ``formation launch SCENARIO --agents-per-process 7 --replicas N`` and samples
``/proc/PID/stat`` (user + system CPU) of every process whose command line names the scenario,
every 0.2 s. Each process is named as the launcher names it (``planner``, ``planner_b``,
``virtual_leader``, ``agents1-7``, ...; from its module and ``replica:=r``). Printed per process:
the CPU of its whole life, the CPU before the flight's first step (start-up: imports, DDS
discovery, the planner's contingency re-plans) and the CPU per flight second after it (the
steady cost; the flight starts when the agent host's state topic first shows in its CPU, i.e.
the first sample at which ``/tmp/...metrics`` ... see ``flight_start``). The ratios of one run
are robust to the machine's load: every process of the run sees the same load.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import formation_cmd, proc_cpu, processes_mentioning, ros_env


def process_name(argv: list[str]) -> str | None:
    """The launcher's name of a flight process from its command line, or None (not one of them)."""
    rank = next((int(a.split(":=")[1]) for a in argv if a.startswith("replica:=")), 0)
    suffix = "" if rank == 0 else f"_{chr(ord('a') + rank)}"
    if "rejoin:=true" in argv:
        suffix += "(rejoined)"
    if "affine_planner_node.node" in argv:
        return "planner" + suffix
    if "virtual_leader_node.node" in argv:
        return "virtual_leader" + suffix
    if "obstacle_server.node" in argv:
        return "obstacles"
    if "agent_node.host" in argv and "--agents" in argv[:-1]:
        return f"agents{argv[argv.index('--agents') + 1]}"
    if "agent_node.node" in argv:
        return next((f"uav{p.split('/uav')[1]}" for p in argv if p.startswith("__ns:=/uav")), "uav?")
    if "launch" in argv:
        return "launcher"
    return None


def flight_processes(marker: str) -> dict[int, str]:
    named = {pid: process_name(argv) for pid, argv in processes_mentioning(marker).items()}
    return {pid: name for pid, name in named.items() if name is not None}


def profile(scenario: Path, domain: int, replicas: int, mode: str, extra: list[str], out: Path) -> dict:
    """One flight; per process ``{samples: [(t, cpu_s)], ...}`` and the launcher's result."""
    out.mkdir(parents=True, exist_ok=True)
    cmd = [
        *formation_cmd(),
        *("launch", str(scenario), "--mode", mode, "--out", str(out / "run"), "--no-figures"),
        *("--domain", str(domain), "--agents-per-process", "7", "--replicas", str(replicas), *extra),
    ]
    log = (out / "launch.log").open("wb")
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, env=ros_env(domain), stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    series: dict[str, list[tuple[float, float]]] = {}
    names: dict[int, str] = {}
    while proc.poll() is None:
        for pid, name in flight_processes(str(scenario)).items():
            names[pid] = name  # a fork of the launcher is named again once it has exec'd
        for pid, name in list(names.items()):
            cpu = proc_cpu(pid)
            if cpu is not None:
                series.setdefault(f"{name}[{pid}]", []).append((time.monotonic() - t0, cpu))
        time.sleep(0.2)
    log.close()
    metrics_path = out / "run" / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.exists() else {}
    return {"series": series, "returncode": proc.returncode, "elapsed_s": time.monotonic() - t0, "metrics": metrics}


def flight_start(series: dict[str, list[tuple[float, float]]]) -> float:
    """When the flight started: the agent host's CPU rate first exceeds a third of its median rate
    (before: imports and waiting for the plan, idle)."""
    host = next((s for k, s in series.items() if k.startswith("agents") or k.startswith("uav")), None)
    if not host or len(host) < 3:
        return 0.0
    rates = [(b[1] - a[1]) / (b[0] - a[0]) for a, b in itertools.pairwise(host) if b[0] > a[0]]
    med = sorted(rates)[len(rates) // 2]
    for (t, _), r in zip(host[1:], rates, strict=True):
        if r > med / 3 and t > host[0][0] + 1.0:
            return t
    return host[0][0]


def summary(res: dict) -> list[dict]:
    t_start = flight_start(res["series"])
    rows = []
    for key, s in sorted(res["series"].items()):
        before = [c for t, c in s if t <= t_start]
        after = [(t, c) for t, c in s if t >= t_start]
        start_cpu = before[-1] if before else 0.0
        span = after[-1][0] - after[0][0] if len(after) > 1 else 0.0
        steady = (after[-1][1] - after[0][1]) / span if span > 0 else float("nan")
        rows.append({"process": key, "total_s": s[-1][1], "startup_s": start_cpu, "steady_cores": steady})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", type=Path)
    ap.add_argument("--domain", type=int, required=True)
    ap.add_argument("--replicas", type=int, default=2)
    ap.add_argument("--mode", default="realtime")
    ap.add_argument("--out", type=Path, default=Path("/tmp/replica_profile"))
    ap.add_argument("--launch-args", default="", help="more formation launch options, one string ('--timeout 400')")
    args = ap.parse_args(argv)
    extra = shlex.split(args.launch_args)
    res = profile(args.scenario.resolve(), args.domain, args.replicas, args.mode, extra, args.out)
    m = res["metrics"]
    print(
        f"exit {res['returncode']}, wall {res['elapsed_s']:.1f} s, accuracy {m.get('track_accuracy_pct')} %, "
        f"collisions {m.get('collisions')}, load {os.getloadavg()[0]:.2f}; flight from t = "
        f"{flight_start(res['series']):.1f} s of the launch"
    )
    print(f"{'process':<32} {'CPU total [s]':>14} {'start-up [s]':>13} {'flight [cores]':>15}")
    for row in summary(res):
        print(f"{row['process']:<32} {row['total_s']:>14.2f} {row['startup_s']:>13.2f} {row['steady_cores']:>15.3f}")
    (args.out / "profile.json").write_text(json.dumps(res, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
