"""A scenario with sensors against the same scenario without them, over seeds (docs/scenarios.md).

    python benchmarks/weather_seeds.py [WEATHER] [--base scenarios/phase3.yaml] [--seeds 20]

Seed s moves both flights' random start (``initial.positions.random_box.seed`` and
``initial.velocities.seed`` = s, when the scenario draws them) and the sensor noise
(``sensors.seed`` = s), so each pair starts alike. Flies both in the batch simulator (ideal
plant) and prints a markdown table: runs with a collision, track accuracy median / p10 / min,
closest approach, and the estimate's RMS errors.
"""

from __future__ import annotations

import argparse
import copy
import sys
from collections.abc import Mapping

import numpy as np
import yaml
from formation_core.metrics import compute_metrics
from formation_core.scenario import load_scenario
from formation_core.simulator import simulate


def _reseeded(data: Mapping, seed: int) -> dict:
    out = copy.deepcopy(dict(data))
    positions = out.get("initial", {}).get("positions")
    if isinstance(positions, Mapping) and "random_box" in positions:
        positions["random_box"]["seed"] = seed
    velocities = out.get("initial", {}).get("velocities")
    if isinstance(velocities, Mapping):
        velocities["seed"] = seed
    if isinstance(out.get("sensors"), Mapping):
        out["sensors"]["seed"] = seed
    return out


def _row(name: str, runs: list[dict]) -> str:
    acc = np.array([m["track_accuracy_pct"] for m in runs])
    collided = sum(int(m["collisions"] > 0) for m in runs)
    closest = min(m["min_interagent_distance_m"] for m in runs)
    rms_p = [m.get("position_rms_m") for m in runs if m.get("position_rms_m") is not None]
    est = f"{np.mean(rms_p):.2f} m" if rms_p else "- (exact)"
    return (
        f"| {name} | {collided} / {len(runs)} | {np.median(acc):.1f} % | {np.percentile(acc, 10):.1f} % | "
        f"{acc.min():.1f} % | {closest:.1f} m | {est} |"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default="scenarios/phase3_weather.yaml")
    ap.add_argument("--base", default="scenarios/phase3.yaml")
    ap.add_argument("--method", default="proposed", choices=("proposed", "affine"))
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args(argv)
    tables = {}
    for path in (args.base, args.scenario):
        with open(path, encoding="utf-8") as handle:
            data = yaml.safe_load(handle)
        runs = []
        for seed in range(args.seeds):
            record = simulate(load_scenario(_reseeded(data, seed)), args.method)
            metrics = compute_metrics(record)
            metrics.update(record.meta.get("sensing", {}))
            runs.append(metrics)
        tables[path] = runs
    print(f"{args.seeds} seeds, batch simulator (ideal plant), method {args.method}")
    print(
        "| scenario | runs with a collision | accuracy median | p10 | min | closest approach "
        "| estimate RMS error (vector) |"
    )
    print("|---|---|---|---|---|---|---|")
    for path, runs in tables.items():
        print(_row(path, runs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
