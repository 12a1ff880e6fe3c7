"""Repeated lockstep flights through MAVLink and JSBSim: the same track to the bit, equal to the batch chain.

    python benchmarks/lockstep_repeat.py scenarios/c172x_obstacles.yaml scenarios/c172x_contrast.yaml --runs 3

For each scenario, flies ``formation launch SCENARIO --plant mavlink --fdm jsbsim --aircraft
AIRCRAFT`` (lockstep, 12 processes) ``runs`` times, one flight at a time, each in its own ROS
domain, and the batch chain once (``mavlink_bridge.batch.simulate_plant``: the same vehicles,
autopilots and bridges in one process, no ROS, no sockets; what ``formation simulate --plant
jsbsim`` flies). It reports, per flight, the aircraft's track accuracy (the bridges' measured
``vehicle_state``) against the ideal plant's, the collisions and the closest approach, and the
largest difference of every recorded array (``trajectory.npz``: positions, velocities,
accelerations, targets, crashes, virtual leader) from the first flight and of the positions
from the batch chain. "Bit-identical" means ``numpy.array_equal``: no tolerance. The faults each
flight's report lists are kept with it: lockstep is deterministic as long as nobody is declared
lost, and that decision (the virtual leader's ``agent_timeout``) is taken on the wall clock, so
a machine loaded enough to starve a process for seconds can change a flight (docs/jsbsim.md).

docs/jsbsim.md ("Lockstep repeatability") cites its output.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def launch(scenario: Path, out: Path, domain: int, aircraft: str, timeout: float) -> dict:
    """One lockstep flight through JSBSim; its metrics (``error`` on failure)."""
    cmd = [sys.executable, "-m", "formation_bringup.cli", "launch", str(scenario), "--plant", "mavlink"]
    cmd += ["--fdm", "jsbsim", "--aircraft", aircraft, "--out", str(out), "--domain", str(domain), "--no-figures"]
    try:
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {timeout:g} s"}
    metrics_file = out / "metrics.json"
    if run.returncode != 0 or not metrics_file.exists():
        return {"error": f"exit {run.returncode}: {(run.stderr or run.stdout)[-800:]}"}
    m = json.loads(metrics_file.read_text())
    return {
        "accuracy": m["track_accuracy_pct_mavlink"],
        "ideal": m["ideal_track_accuracy_pct"],
        "collisions": m["collisions_mavlink"],
        "closest": m["min_interagent_distance_m"],
        "steps": m["steps"],
        "wall_time_s": m["wall_time_s"],
        "faults": m.get("faults", []),  # e.g. agents dropped by the virtual leader's wall-clock timeout
    }


def batch_positions(scenario: Path, aircraft: str) -> np.ndarray:
    """The batch chain's aircraft positions, step by step (the oracle of tests/mavlink/test_jsbsim_swarm.py)."""
    from formation_bringup.commands.launch import plant_spec
    from formation_core.scenario import load_scenario
    from mavlink_bridge.batch import simulate_plant

    spec = plant_spec(argparse.Namespace(fdm="jsbsim", aircraft=aircraft, airframe=None), str(scenario))
    result, _report = simulate_plant(load_scenario(scenario), "proposed", spec)
    return result.p


def differences(first: dict[str, np.ndarray], other: dict[str, np.ndarray]) -> dict[str, float]:
    """Largest absolute difference per array (0.0 where bit-identical; inf where the shapes differ)."""
    from formation_core.record_io import ARRAY_FIELDS  # every per-step array the launcher records

    out = {}
    for name in ARRAY_FIELDS:
        if name not in first:
            continue
        a, b = first[name], other.get(name)
        if b is None or a.shape != b.shape:
            out[name] = float("inf")
        elif np.array_equal(a, b, equal_nan=True):
            out[name] = 0.0
        else:
            out[name] = float(np.nanmax(np.abs(a.astype(float) - b.astype(float))))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenarios", nargs="+", type=Path, help="scenario YAML files")
    ap.add_argument("--runs", type=int, default=3, help="flights per scenario (default 3)")
    ap.add_argument("--aircraft", default="c172x", help="JSBSim aircraft (default c172x)")
    ap.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "150")), help="first ROS domain")
    ap.add_argument("--timeout", type=float, default=900.0, help="wall-clock limit of one flight [s]")
    ap.add_argument("--json", type=Path, default=None, help="also write every flight here")
    args = ap.parse_args(argv)
    if args.runs < 2:
        ap.error("--runs: must be >= 2 (repeatability compares flights)")
    for path in args.scenarios:
        if not path.is_file():
            ap.error(f"scenarios: {path} is not a file")
    record: dict = {}
    ok = True
    with tempfile.TemporaryDirectory(prefix="lockstep_repeat_") as tmp:
        for s_index, scenario in enumerate(args.scenarios):
            rows, tracks = [], []
            for i in range(args.runs):
                out = Path(tmp) / f"{scenario.stem}-{i}"
                row = launch(scenario, out, args.domain + (s_index * args.runs + i) % 10, args.aircraft, args.timeout)
                if "error" not in row:
                    with np.load(out / "trajectory.npz") as d:
                        tracks.append({k: d[k] for k in d.files})
                    row["vs_first"] = differences(tracks[0], tracks[-1])
                rows.append(row)
                print(f"{scenario.name} run {i + 1}: {row}", flush=True)
            batch_p = batch_positions(scenario, args.aircraft)
            for row, track in zip((r for r in rows if "error" not in r), tracks, strict=True):
                p = track["p"]
                row["vs_batch_p_m"] = float(np.abs(p - batch_p).max()) if p.shape == batch_p.shape else float("inf")
            flown = [r for r in rows if "error" not in r]
            identical = len(flown) == args.runs and all(max(r["vs_first"].values()) == 0.0 for r in flown)
            equal_batch = len(flown) == args.runs and all(r["vs_batch_p_m"] == 0.0 for r in flown)
            ok &= identical and equal_batch
            record[scenario.name] = {"runs": rows, "bit_identical": identical, "equal_to_batch": equal_batch}
            gap = max((r["vs_batch_p_m"] for r in flown), default=float("nan"))
            accuracies = ", ".join(f"{r['accuracy']:.2f}" for r in flown)
            ideal = flown[0]["ideal"] if flown else float("nan")
            closest = min((r["closest"] for r in flown), default=float("nan"))
            print(
                f"{scenario.name}: {len(flown)} of {args.runs} flown; every array bit-identical across the flights: "
                f"{identical}; positions equal to the batch chain: {equal_batch} (largest gap {gap:.3g} m); "
                f"accuracy {accuracies} % (ideal plant {ideal:.2f} %); collisions "
                f"{[r['collisions'] for r in flown]}; closest {closest:.2f} m",
                flush=True,
            )
    if args.json is not None:
        args.json.write_text(json.dumps(record, indent=1))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
