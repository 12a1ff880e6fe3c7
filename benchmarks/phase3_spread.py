"""The ideal plant's own spread on a scenario when its start moves a little (docs/mavlink.md).

    python benchmarks/phase3_spread.py [SCENARIO] [--sigmas 0.1,0.3,1,3] [--runs 40] [--seed 3]

For each sigma, flies the scenario ``runs`` times with the batch simulator, every initial
position moved by N(0, sigma^2) per axis (seeded), and prints a markdown row: min, median and
max track accuracy, how many runs fall outside the nominal run's +-5 points, how many below
it, and how many had a collision.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np
from formation_core.metrics import compute_metrics
from formation_core.scenario import load_scenario
from formation_core.simulator import simulate


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default="scenarios/phase3.yaml")
    ap.add_argument("--method", default="proposed", choices=("proposed", "affine"))
    ap.add_argument("--sigmas", default="0.1,0.3,1,3")
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args(argv)
    scenario = load_scenario(args.scenario)
    nominal = compute_metrics(simulate(scenario, args.method))["track_accuracy_pct"]
    print(f"nominal run: {nominal:.2f} %")
    print("| start moved by | min | median | max | outside nominal +- 5 | below nominal - 5 | with a collision |")
    print("|---|---|---|---|---|---|---|")
    for sigma in (float(x) for x in args.sigmas.split(",")):
        rng = np.random.default_rng(args.seed)
        acc, collided = [], 0
        for _ in range(args.runs):
            p0 = scenario.p0 + rng.normal(0.0, sigma, scenario.p0.shape)
            m = compute_metrics(simulate(dataclasses.replace(scenario, p0=p0), args.method))
            acc.append(m["track_accuracy_pct"])
            collided += int(m["collisions"] > 0)
        a = np.array(acc)
        print(
            f"| {sigma:g} m | {a.min():.1f} % | {np.median(a):.1f} % | {a.max():.1f} % | "
            f"{int((np.abs(a - nominal) > 5).sum())} / {args.runs} | {int((a < nominal - 5).sum())} / {args.runs} | "
            f"{collided} / {args.runs} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
