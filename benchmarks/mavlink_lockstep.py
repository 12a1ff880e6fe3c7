"""Lockstep MAVLink figures of docs/mavlink.md: one step's realisation, and a run's track.

    python benchmarks/mavlink_lockstep.py substeps [--cases 40] [--seed 1]
    formation launch scenarios/phase3.yaml --plant mavlink --out /tmp/a   # twice: /tmp/a, /tmp/b
    python benchmarks/mavlink_lockstep.py track /tmp/a [/tmp/b ...]

``substeps``: for 1, 2, 5 and 10 substeps per 0.1 s step, the worst distance, over random
states and commands (|u| up to 21 m/s^2, aerobatic airframe), between where the bridge's
re-linearised setpoints fly the vehicle model (``VehicleServer.on_system_time``, no sockets)
and the double integrator's exact step under the held acceleration.

``track``: each run directory's ``trajectory.npz`` against the batch simulator's ideal plant
(max distance over the agents at 0.1, 1, 5, 20 and 40 s, and its maximum), and every further
run against the first (the determinism check: 0 m).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
from formation_core.scenario import load_scenario
from formation_core.simulator import simulate
from mavlink_bridge.lockstep_check import one_step_errors

ROOT = Path(__file__).resolve().parents[1]
AEROBATIC = ROOT / "scenarios" / "airframes" / "aerobatic.yaml"
H = 0.1  # the scenarios' dt [s]


def one_step_error(substeps: int, cases: int, seed: int) -> tuple[float, float]:
    """Worst (position [m], velocity [m/s]) error of one lockstep step against p0 + v0 h + u h^2 / 2."""
    errors = one_step_errors(AEROBATIC, substeps, cases, seed, period_ms=round(H * 1000))
    return errors.position, errors.velocity


def substeps_table(cases: int, seed: int) -> None:
    print("| substeps per 0.1 s | position error | velocity error |")
    print("|---|---|---|")
    for n in (1, 2, 5, 10):
        p, v = one_step_error(n, cases, seed)
        print(f"| {n} ({1000 * H / n:g} ms) | {1000 * p:.2f} mm | {100 * v:.2f} cm/s |")


def track_table(runs: list[Path]) -> None:
    flown = [np.load(run / "trajectory.npz")["p"] for run in runs]
    meta = json.loads((runs[0] / "metrics.json").read_text())
    scenario = load_scenario(ROOT / "scenarios" / f"{meta['scenario']}.yaml")
    ideal = np.asarray(simulate(scenario, meta["method"]).p)
    gap = np.linalg.norm(flown[0] - ideal[: len(flown[0])], axis=2).max(axis=1)
    at = "; ".join(f"{t:g} s: {gap[min(round(t / scenario.dt), len(gap) - 1)]:.4f} m" for t in (0.1, 1, 5, 20, 40))
    worst = int(np.argmax(gap))
    print(f"{runs[0]} against the ideal plant: {at}; max {gap[worst]:.2f} m at {worst * scenario.dt:g} s")
    for run, p in zip(runs[1:], flown[1:], strict=True):
        same = p.shape == flown[0].shape
        diff = float(np.abs(p - flown[0]).max()) if same else math.inf
        print(f"{run} against {runs[0]}: max difference {diff:g} m")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    s = sub.add_parser("substeps", help="one step's realisation against the double integrator")
    s.add_argument("--cases", type=int, default=40)
    s.add_argument("--seed", type=int, default=1)
    t = sub.add_parser("track", help="runs' tracks against the ideal plant and each other")
    t.add_argument("runs", nargs="+", type=Path)
    args = ap.parse_args(argv)
    if args.what == "substeps":
        substeps_table(args.cases, args.seed)
    else:
        track_table(args.runs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
