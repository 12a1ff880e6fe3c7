"""A scenario's results as a distribution over its random seeds (the every-seed work, item 3).

    python benchmarks/seed_spread.py SCENARIO [SCENARIO ...] [--seeds 100] [--first-seed 1000]
        [--method proposed|affine] [--jobs 2] [--set GAIN=VALUE ...] [--list SEED,SEED,...]

Run k flies the scenario with ``initial.positions.random_box.seed`` and
``initial.velocities.seed`` both set to ``first_seed + k`` (batch simulator, default backend).
A scenario whose start is an explicit list of positions (contrast) has no position seed: its
positions are moved by N(0, (1 m)^2) per axis drawn from ``numpy.random.default_rng(seed)``
instead (and an explicit velocity list stays as it is). ``--set`` overrides controller gains
(``controller:`` of the scenario) for experiments. Prints one markdown row per scenario:
runs, collision-free, all rejoined (every surviving agent ends within the tracking tolerance
of its target), accuracy median / p10 / min, least inter-agent distance and obstacle
clearance, and the worst seeds.

This is the measuring script of the controller work; the user-facing command is
``formation sweep``.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
import yaml

#: Standard deviation of the jitter of an explicit start [m] (contrast).
JITTER_M = 1.0


def variant(data: dict[str, Any], seed: int) -> dict[str, Any]:
    """The scenario mapping ``data`` with its start drawn from ``seed`` (see the module docstring)."""
    out = copy.deepcopy(data)
    init = out["initial"]
    pos = init["positions"]
    if isinstance(pos, dict) and "random_box" in pos:
        pos["random_box"]["seed"] = seed
    else:
        p = np.asarray(pos, dtype=float)
        init["positions"] = (p + np.random.default_rng(seed).normal(0.0, JITTER_M, p.shape)).tolist()
    vel = init.get("velocities")
    if isinstance(vel, dict) and "seed" in vel:
        vel["seed"] = seed
    return out


def fly(job: tuple[dict[str, Any], int, str]) -> dict[str, Any]:
    """Fly one variant; its seed and metrics, plus ``rejoined`` (all survivors end within tolerance)."""
    from formation_core.metrics import compute_metrics
    from formation_core.scenario import load_scenario
    from formation_core.simulator import simulate

    data, seed, method = job
    rec = simulate(load_scenario(variant(data, seed)), method)
    m = compute_metrics(rec)
    alive = ~rec.crashed[-1]
    err = np.linalg.norm(rec.p[-1] - rec.p_star[-1], axis=1)
    m["rejoined"] = bool(np.all(err[alive] <= rec.tracking_tolerance))
    m["final_error_max_m"] = float(err[alive].max()) if alive.any() else float("nan")
    m["seed"] = seed
    return m


def _least(values: list[float]) -> str:
    return f"{min(values):.2f}" if values else "-"


def _value(text: str) -> Any:
    return yaml.safe_load(text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenarios", nargs="+")
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--list", default="", help="comma-separated seeds instead of --seeds/--first-seed")
    ap.add_argument("--method", default="proposed", choices=("proposed", "affine"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="GAIN=VALUE")
    ap.add_argument("--verbose", action="store_true", help="one line per run")
    args = ap.parse_args(argv)
    if args.seeds < 1 or args.jobs < 1:
        ap.error("--seeds and --jobs must be >= 1")
    seeds = [int(s) for s in args.list.split(",") if s] or list(range(args.first_seed, args.first_seed + args.seeds))
    overrides = {}
    for item in args.set:
        key, sep, val = item.partition("=")
        if not sep:
            ap.error(f"--set {item!r}: expected GAIN=VALUE")
        overrides[key] = _value(val)
    print(
        "| scenario | runs | collision-free | all rejoined | accuracy median / p10 / min [%] "
        "| min inter-agent [m] | min clearance [m] | worst seeds |"
    )
    print("|---|---|---|---|---|---|---|---|")
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for path in args.scenarios:
            with open(path, encoding="utf-8") as fh:
                data = yaml.safe_load(fh)
            if overrides:
                data.setdefault("controller", {}).update(overrides)
            rows = list(pool.map(fly, [(data, s, args.method) for s in seeds]))
            acc = np.array([r["track_accuracy_pct"] for r in rows])
            free = sum(r["collisions"] == 0 for r in rows)
            rejoined = sum(r["rejoined"] for r in rows)
            gaps = [r["min_interagent_distance_m"] for r in rows if r["min_interagent_distance_m"] is not None]
            clear = [r["min_obstacle_clearance_m"] for r in rows if r["min_obstacle_clearance_m"] is not None]
            worst = sorted(rows, key=lambda r: r["track_accuracy_pct"])[:3]
            if args.verbose:
                for r in rows:
                    print(
                        f"  seed {r['seed']}: acc {r['track_accuracy_pct']:.1f} coll {r['collisions']} "
                        f"rejoined {r['rejoined']} final max err {r['final_error_max_m']:.1f} "
                        f"clear {r['min_obstacle_clearance_m']} gap {r['min_interagent_distance_m']}"
                    )
            print(
                f"| {os.path.basename(path).removesuffix('.yaml')} | {len(rows)} | {free} | {rejoined} | "
                f"{np.median(acc):.1f} / {np.percentile(acc, 10):.1f} / {acc.min():.1f} | "
                f"{_least(gaps)} | {_least(clear)} | "
                + ", ".join(f"{r['seed']} ({r['track_accuracy_pct']:.1f})" for r in worst)
                + (
                    " | colliding: " + ",".join(str(r["seed"]) for r in rows if r["collisions"])
                    if free < len(rows)
                    else " |"
                ),
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
