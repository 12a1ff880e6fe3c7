"""Repeated real-time flights through MAVLink, against the ideal plant (docs/mavlink.md, "Real-time runs").

    python benchmarks/realtime_runs.py scenarios/phase3.yaml --runs 10
    python benchmarks/realtime_runs.py scenarios/c172x_obstacles.yaml --runs 10 --fdm jsbsim --aircraft c172x

Flies ``formation launch SCENARIO --plant mavlink --mode realtime`` (with ``--fdm``/``--aircraft``
and any ``--launch-arg``) ``runs`` times, one flight at a time, in ROS domain ``--domain``, each
in its own output directory, and reads each run's ``metrics.json``: the aircraft's track accuracy (the
bridges' measured ``vehicle_state``), the ideal plant's on the same scenario, the collisions and
the closest approach. The machine's 1-minute load (``os.getloadavg``) before and after each run
is printed with it: a real-time flight shares the cores with everything else running, so its
numbers are only comparable between runs at like loads. So is the speed of one core just before
the run (:func:`cpu_probe`, the seconds of a fixed loop): on a virtual machine it changes with
what the neighbours do, unseen in the load; and so is the share of the machine's CPU time the
hypervisor gave to other guests during the flight (:func:`steal_share`, "steal" in
``/proc/stat``: 1 % idle here, 11-33 % with both cores busy at the slow times). The summary gives the accuracy's median,
p10 and minimum, the median's gap to the ideal plant, the collision-free runs and the smallest
closest approach; ``--json FILE`` also writes every run. ``--keep DIR`` keeps each run's output
directory, with the launcher's output in ``launch.log`` (``--launch-arg=--verbose`` for every
node's log lines: the bridges' "the swarm's clock runs" line dates each aircraft's release).

Each run takes about a minute on 2 cores (the flight's 40 s, the swarm's start and the ideal
plant's 20 perturbed batch runs of the launcher's report).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def kept_time(trajectory: Path) -> float:
    """How much of the wall clock the vehicles flew: the distance the aircraft covered over the
    distance their own velocities say they covered (sum over agents and steps of |p_k+1 - p_k|
    over (|v_k| + |v_k+1|) dt / 2). 1.0: the vehicles kept real time; below: their physics fell
    behind the wall clock (a loaded machine drops the backlog, docs/mavlink.md)."""
    d = np.load(trajectory)
    p, v, t = d["p"], d["v"], d["t"]
    moved = np.linalg.norm(np.diff(p, axis=0), axis=2).sum()
    speed = np.linalg.norm(v, axis=2)
    said = (0.5 * (speed[1:] + speed[:-1]) * np.diff(t)[:, None]).sum()
    return float(moved / said) if said > 0 else float("nan")


#: Iterations of :func:`cpu_probe`'s loop: 0.6-1.0 s on this machine.
PROBE_LOOPS = 5_000_000


def cpu_probe() -> float:
    """Seconds one core takes for a fixed pure-Python loop, just before a flight: the machine's
    speed as the flight will find it. A virtual machine's cores are not always as fast: measured
    here 2.31 s and, minutes later with nothing else running (load 2, no steal time reported),
    3.5-4.1 s for four times this loop; a batch's flights fell behind real time at the slower.
    The 1-minute load cannot show that; this can."""
    namespace: dict = {}  # module-level names (dictionary lookups), as most of a node's Python does
    start = time.perf_counter()
    exec(f"total = 0\nfor i in range({PROBE_LOOPS}):\n    total += i", namespace)
    return time.perf_counter() - start


def cpu_times() -> list[int]:
    """The machine's CPU times so far (``/proc/stat``'s ``cpu`` line: user, nice, system, idle,
    iowait, irq, softirq, steal, in clock ticks); empty where there is no ``/proc/stat``."""
    try:
        with open("/proc/stat") as f:
            return [int(x) for x in f.readline().split()[1:9]]
    except (OSError, ValueError):
        return []


def steal_share(before: list[int], after: list[int]) -> float | None:
    """Percent of the machine's CPU time between two :func:`cpu_times` that the hypervisor gave
    to other guests (steal): a flight then runs on slower cores than the load shows."""
    if len(before) < 8 or len(after) < 8:
        return None
    total = sum(after) - sum(before)
    return 100.0 * (after[7] - before[7]) / total if total > 0 else None


def flight(scenario: str, out: Path, domain: int, extra: list[str], timeout: float) -> dict:
    """One real-time flight; its metrics with the machine's load and speed (:func:`cpu_probe`)
    around it (``error`` on failure)."""
    cmd = [sys.executable, "-m", "formation_bringup.cli", "launch", scenario, "--plant", "mavlink"]
    cmd += ["--mode", "realtime", "--out", str(out), "--domain", str(domain), "--no-figures", *extra]
    probe = cpu_probe()
    load_before = os.getloadavg()[0]
    times = cpu_times()
    try:
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {timeout:g} s", "load_before": load_before, "cpu_probe_s": probe}
    row: dict = {"load_before": load_before, "load_after": os.getloadavg()[0], "returncode": run.returncode}
    row["cpu_probe_s"] = probe
    row["steal_pct"] = steal_share(times, cpu_times())
    if out.is_dir():  # kept (``--keep``) or not, the launcher's output goes with the run's files
        (out / "launch.log").write_text(run.stdout + run.stderr)
    metrics_file = out / "metrics.json"
    if run.returncode != 0 or not metrics_file.exists():
        row["error"] = (run.stderr or run.stdout)[-800:]
        return row
    m = json.loads(metrics_file.read_text())
    row.update(
        accuracy=m["track_accuracy_pct_mavlink"],
        ideal=m["ideal_track_accuracy_pct"],
        collisions=m["collisions_mavlink"],
        closest=m["min_interagent_distance_m"],
        clearance=m.get("min_obstacle_clearance_m"),
        kept_time=kept_time(out / "trajectory.npz"),
    )
    return row


def summary(rows: list[dict]) -> dict:
    """Median, p10 and minimum accuracy, the median's gap to the ideal plant, collision-free runs."""
    ok = [r for r in rows if "error" not in r]
    if not ok:
        return {"runs": len(rows), "flown": 0}
    acc = np.array([r["accuracy"] for r in ok])
    ideal = float(np.median([r["ideal"] for r in ok]))
    return {
        "runs": len(rows),
        "flown": len(ok),
        "median_pct": float(np.median(acc)),
        "p10_pct": float(np.percentile(acc, 10)),
        "min_pct": float(acc.min()),
        "ideal_pct": ideal,
        "median_gap_pts": ideal - float(np.median(acc)),
        "collision_free": sum(1 for r in ok if r["collisions"] == 0),
        "closest_min_m": float(min(r["closest"] for r in ok)),
        "load_median": float(np.median([r["load_before"] for r in ok])),
        "kept_time_min": float(min(r["kept_time"] for r in ok)),
        "cpu_probe_s": [float(min(r["cpu_probe_s"] for r in ok)), float(max(r["cpu_probe_s"] for r in ok))],
        "steal_pct_max": max((r["steal_pct"] for r in ok if r.get("steal_pct") is not None), default=None),
    }


def _pct(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.0f} %"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", help="scenario YAML file")
    ap.add_argument("--runs", type=int, default=10, help="flights (default 10)")
    ap.add_argument("--fdm", choices=("point-mass", "jsbsim"), default="point-mass")
    ap.add_argument("--aircraft", default=None, help="--fdm jsbsim: JSBSim aircraft (launcher default c172x)")
    ap.add_argument("--launch-arg", action="append", default=[], help="a further `formation launch` argument")
    ap.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "150")), help="ROS domain")
    ap.add_argument("--timeout", type=float, default=600.0, help="wall-clock limit of one flight [s]")
    ap.add_argument("--json", type=Path, default=None, help="also write every run and the summary here")
    ap.add_argument(
        "--keep",
        type=Path,
        default=None,
        help="keep each run's output directory (its launch.log included) under this one",
    )
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error("--runs: must be >= 1")
    if not Path(args.scenario).is_file():
        ap.error(f"scenario: {args.scenario} is not a file")
    extra = ["--fdm", args.fdm] + (["--aircraft", args.aircraft] if args.aircraft else []) + args.launch_arg
    rows = []
    with tempfile.TemporaryDirectory(prefix="realtime_runs_") as tmp:
        for i in range(args.runs):
            out = (args.keep if args.keep is not None else Path(tmp)) / f"run{i}"
            row = flight(args.scenario, out, args.domain, extra, args.timeout)
            rows.append(row)
            if "error" in row:
                print(f"run {i + 1}: FAILED (load {row['load_before']:.1f}): {row['error']}", flush=True)
                continue
            print(
                f"run {i + 1}: {row['accuracy']:.2f} % (ideal {row['ideal']:.2f} %), {row['collisions']} collision(s), "
                f"closest {row['closest']:.2f} m, vehicles kept {row['kept_time']:.3f} of real time, "
                f"load {row['load_before']:.1f} -> {row['load_after']:.1f}, cpu probe {row['cpu_probe_s']:.2f} s, "
                f"steal {_pct(row['steal_pct'])}",
                flush=True,
            )
    s = summary(rows)
    if s["flown"]:
        print(
            f"{args.scenario} ({args.fdm}), {s['flown']} of {s['runs']} flown: "
            f"accuracy median {s['median_pct']:.2f} %, p10 {s['p10_pct']:.2f} %, min {s['min_pct']:.2f} % "
            f"(ideal plant {s['ideal_pct']:.2f} %, median gap {s['median_gap_pts']:.2f} points); "
            f"collision-free {s['collision_free']} of {s['flown']}; closest approach min {s['closest_min_m']:.2f} m; "
            f"vehicles kept >= {s['kept_time_min']:.3f} of real time; load median {s['load_median']:.1f}; "
            f"cpu probe {s['cpu_probe_s'][0]:.2f}-{s['cpu_probe_s'][1]:.2f} s; steal at most {_pct(s['steal_pct_max'])}"
        )
    if args.json is not None:
        record = {"scenario": args.scenario, "extra": extra, "runs": rows, "summary": s}
        args.json.write_text(json.dumps(record, indent=1))
    return 0 if s["flown"] == s["runs"] else 1


if __name__ == "__main__":
    sys.exit(main())
