"""CPU of each process of a flight, in CPU seconds per wall second (docs/mavlink.md, "CPU of a real-time flight").

    python benchmarks/flight_cpu.py scenarios/phase3.yaml [--json F] [--log F] -- --plant mavlink --mode realtime

Starts ``formation launch SCENARIO --no-figures ARGS...`` (niced), reads ``/proc/PID/stat``
(utime + stime) of the launcher and of every process it starts about twice a second, and once
the flight's processes have exited prints, per process, the CPU it used over the flight's last
``--window`` seconds divided by that wall time (a whole core = 1.0), and their sum. The
launcher is stopped after its flight (its report, the ideal plant's batch runs, is not
measured). ``--json FILE`` keeps every sample.

CPU seconds per flight second measure the work the processes do, unlike wall-time figures,
*as long as the processes get the CPU they ask for*: on a machine loaded beyond its cores
(``uptime``'s load far above 2) a niced flight is starved, its processes do what their share
allows, and the figures cap at that share (every process near the same small value is the
sign). Compare runs only at like loads; the 1-minute load before and after is printed.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TICKS = os.sysconf("SC_CLK_TCK")


def read_stat(pid: int) -> tuple[int, int] | None:
    """(parent pid, utime + stime in clock ticks) of ``pid``, or None if it is gone (or a zombie)."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rfind(")") + 2 :].split()
    if fields[0] == "Z":
        return None
    return int(fields[1]), int(fields[11]) + int(fields[12])


def process_table() -> dict[int, tuple[int, int]]:
    """pid -> (parent, CPU ticks) of every process readable now."""
    out = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            stat = read_stat(int(entry))
            if stat is not None:
                out[int(entry)] = stat
    return out


def descendants(root: int, table: dict[int, tuple[int, int]]) -> set[int]:
    """``root`` and every process below it in ``table`` (pid -> (parent pid, CPU ticks))."""
    tree, grown = {root}, True
    while grown:
        grown = False
        for pid, (parent, _) in table.items():
            if parent in tree and pid not in tree:
                tree.add(pid)
                grown = True
    return tree


def label(pid: int) -> str:
    """``module [uavN]`` of a process's command line (``-m module`` and its ``__ns``)."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
    except OSError:
        return "?"
    text = " ".join(argv)
    module = re.search(r"-m (\S+)", text)
    ns = re.search(r"__ns:=/(uav\d+)", text)
    name = module.group(1) if module else Path(argv[0]).name
    if "formation_bringup.cli" in text:
        name = "formation launch (launcher)"
    return name + (f" {ns.group(1)}" if ns else "")


def sample(root: int, period: float) -> dict[int, dict]:
    """Samples of ``root`` and its descendants until the flight's processes (its children) exit."""
    procs: dict[int, dict] = {}
    peak = 0
    while read_stat(root) is not None:
        now = time.monotonic()
        table = process_table()
        tree = descendants(root, table)
        for pid in tree:
            if pid in table:
                entry = procs.setdefault(pid, {"name": label(pid), "samples": []})
                entry["samples"].append((now, table[pid][1]))
        children = sum(1 for pid in tree if pid in table and table[pid][0] == root)
        peak = max(peak, children)
        if peak >= 3 and children == 0:
            break
        time.sleep(period)
    return procs


def rates(procs: dict[int, dict], window: float) -> list[tuple[str, float]]:
    """CPU s per wall s of each process over ``window`` s before the first flight process exited."""
    ends = sorted(p["samples"][-1][0] for p in procs.values() if p["samples"][-1][0] - p["samples"][0][0] > window)
    if not ends:
        return []
    end = ends[0] - 1.0
    out = []
    for p in procs.values():
        inside = [s for s in p["samples"] if end - window <= s[0] <= end]
        if len(inside) >= 2 and inside[-1][0] > inside[0][0]:
            out.append((p["name"], (inside[-1][1] - inside[0][1]) / TICKS / (inside[-1][0] - inside[0][0])))
    return sorted(out, key=lambda r: -r[1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario")
    ap.add_argument(
        "--window", type=float, default=30.0, help="seconds of flight measured, before its end (default 30)"
    )
    ap.add_argument("--period", type=float, default=0.5, help="seconds between samples (default 0.5)")
    ap.add_argument("--json", type=Path, help="write every sample here")
    ap.add_argument("--log", type=Path, help="the launcher's output goes here (default: discarded)")
    argv = list(sys.argv[1:] if argv is None else argv)
    cut = argv.index("--") if "--" in argv else len(argv)
    args = ap.parse_args(argv[:cut])
    extra = argv[cut + 1 :]  # formation launch's own arguments
    if args.window <= 0 or args.period <= 0:
        print("flight_cpu: error: --window and --period must be > 0", file=sys.stderr)
        return 2
    cmd = [
        "nice",
        "-n",
        "19",
        sys.executable,
        "-m",
        "formation_bringup.cli",
        "launch",
        args.scenario,
        "--no-figures",
        *extra,
    ]
    load_before = os.getloadavg()[0]
    log = open(args.log, "w") if args.log else subprocess.DEVNULL  # noqa: SIM115 (closed with the run)
    launcher = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    try:
        procs = sample(launcher.pid, args.period)
    finally:
        if launcher.poll() is None:
            time.sleep(5.0)  # the flight's end: let the launcher reap and log its processes
            launcher.send_signal(signal.SIGINT)
            try:
                launcher.wait(timeout=20)
            except subprocess.TimeoutExpired:
                launcher.kill()
                launcher.wait()
    if log is not subprocess.DEVNULL:
        log.close()
    if launcher.returncode not in (0, None, -signal.SIGINT) and not procs:
        print(f"flight_cpu: formation launch exited with status {launcher.returncode}", file=sys.stderr)
    table = rates(procs, args.window)
    print(
        f"load (1 min) before {load_before:.1f}, after {os.getloadavg()[0]:.1f}; "
        f"CPU s per wall s over {args.window:g} s"
    )
    print("| process | CPU s / s |\n|---|---|")
    for name, value in table:
        print(f"| {name} | {value:.3f} |")
    print(f"| **sum** | **{sum(v for _, v in table):.3f}** |")
    if args.json:
        args.json.write_text(json.dumps({str(k): v for k, v in procs.items()}))
    return 0 if table else 1


if __name__ == "__main__":
    sys.exit(main())
