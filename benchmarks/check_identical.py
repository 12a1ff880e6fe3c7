"""Check that optimisations of the core leave simulation results unchanged.

Runs every shipped scenario (scenarios/*.yaml) with both methods and a generated 200-agent
grid (formation_core.generators.large_scenario, obstacles on its path, both methods), and
saves or compares the full trajectories (p, v, u, p*, v*, crashed, virtual leader, speed
scale) and the metrics (wall time excepted)::

    python benchmarks/check_identical.py --save /tmp/before.npz     # on the old code
    python benchmarks/check_identical.py --check /tmp/before.npz    # on the new code

``--check`` prints, per run, whether the arrays are bitwise equal and else the largest
absolute difference, and exits 1 when one exceeds ``--tol`` (default 1e-12). The 200-agent run
injects the generated stress through ``formation_core.simulator.check_formation`` with a
dense stress, which works on every version of the simulator (with or without the ``stress=``
argument of ``simulate``), so old and new code see the same law.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIELDS = ("p", "v", "u", "p_star", "v_star", "crashed", "vl_p", "vl_v", "speed_scale")


def _grid_runs(n: int, duration: float):
    from formation_core.affine import check_formation
    from formation_core.generators import large_scenario, load_generated

    from formation_core import simulator

    scenario, stress = load_generated(large_scenario(n, duration=duration, jitter=1.0, seed=1))
    dense = stress.toarray()
    original = simulator.check_formation

    def with_stress(nominal, edges, leaders, stress=None):
        return check_formation(nominal, edges, leaders, stress=dense)

    simulator.check_formation = with_stress
    try:
        for method in ("proposed", "affine"):
            yield f"{scenario.name}-{method}", simulator.simulate(scenario, method)
    finally:
        simulator.check_formation = original


def runs(grid_n: int, grid_duration: float):
    from formation_core.scenario import load_scenario
    from formation_core.simulator import simulate

    for path in sorted((ROOT / "scenarios").glob("*.yaml")):
        scenario = load_scenario(path)
        for method in ("proposed", "affine"):
            yield f"{scenario.name}-{method}", simulate(scenario, method)
    if grid_n:
        yield from _grid_runs(grid_n, grid_duration)


def collect(grid_n: int, grid_duration: float) -> dict[str, np.ndarray]:
    from formation_core.metrics import compute_metrics

    out: dict[str, np.ndarray] = {}
    for name, record in runs(grid_n, grid_duration):
        for f in FIELDS:
            out[f"{name}/{f}"] = np.asarray(getattr(record, f))
        metrics = {k: v for k, v in compute_metrics(record).items() if k != "wall_time_s"}
        out[f"{name}/metrics"] = np.array(json.dumps(metrics, sort_keys=True))
        print(f"{name}: {record.meta['wall_time_s']:.2f} s wall, metrics {metrics}", file=sys.stderr)
    return out


def compare(ref: dict[str, np.ndarray], new: dict[str, np.ndarray], tol: float) -> bool:
    ok = True
    for key in sorted(set(ref) | set(new)):
        if key not in ref or key not in new:
            print(f"{key}: only in {'reference' if key in ref else 'new run'}")
            ok = False
            continue
        a, b = ref[key], new[key]
        if key.endswith("/metrics"):
            same = str(a) == str(b)
            if not same:
                ma, mb = json.loads(str(a)), json.loads(str(b))
                diffs = {k: (ma[k], mb.get(k)) for k in ma if ma[k] != mb.get(k)}
                worst = max(
                    (abs(x - y) for x, y in diffs.values() if isinstance(x, float) and isinstance(y, float)),
                    default=np.inf,
                )
                print(f"{key}: differs {diffs}")
                ok = ok and worst <= tol
            continue
        if a.shape != b.shape:
            print(f"{key}: shape {a.shape} vs {b.shape}")
            ok = False
            continue
        if np.array_equal(a, b):
            continue
        diff = float(np.max(np.abs(a.astype(float) - b.astype(float))))
        print(f"{key}: max |difference| = {diff:.3g}")
        ok = ok and diff <= tol
    return ok


def sparse_vs_dense(n: int, duration: float) -> int:
    """Fly a generated N-agent swarm with the CSR stress products and again with dense ones.

    Not bitwise (a CSR product sums in another order than BLAS), so this reports the largest
    position difference; above ``control._SPARSE_MIN_AGENTS`` agents the law uses CSR.
    """
    from formation_core.generators import large_scenario, load_generated
    from formation_core.simulator import simulate

    from formation_core import control

    scenario, stress = load_generated(large_scenario(n, duration=duration, jitter=1.0, seed=1))
    limit = control._SPARSE_MIN_AGENTS
    out = {}
    for method in ("proposed", "affine"):
        sparse = simulate(scenario, method, stress=stress)
        control._SPARSE_MIN_AGENTS = 10**9
        try:
            dense = simulate(scenario, method, stress=stress)
        finally:
            control._SPARSE_MIN_AGENTS = limit
        out[method] = float(np.max(np.abs(sparse.p - dense.p)))
        print(f"N={n} {method}: CSR vs dense stress products, max |p difference| = {out[method]:.3g} m")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--save", type=Path, help="write the results here (.npz)")
    group.add_argument("--check", type=Path, help="compare against these saved results (.npz)")
    group.add_argument(
        "--sparse-vs-dense", type=int, metavar="N", help="compare CSR and dense stress products on N agents"
    )
    ap.add_argument("--tol", type=float, default=1e-12, help="largest acceptable absolute difference")
    ap.add_argument("--grid-n", type=int, default=200, help="agents of the generated run (0: skip)")
    ap.add_argument("--grid-duration", type=float, default=10.0, help="simulated time of the generated run [s]")
    args = ap.parse_args(argv)
    if args.sparse_vs_dense:
        return sparse_vs_dense(args.sparse_vs_dense, args.grid_duration)
    new = collect(args.grid_n, args.grid_duration)
    if args.save:
        np.savez_compressed(args.save, **new)
        print(f"saved {len(new)} arrays to {args.save}")
        return 0
    with np.load(args.check) as data:
        ref = {k: data[k] for k in data.files}
    ok = compare(ref, new, args.tol)
    equal = sum(1 for k in ref if k in new and str(ref[k]) == str(new[k]) if k.endswith("/metrics")) + sum(
        1 for k in ref if k in new and not k.endswith("/metrics") and np.array_equal(ref[k], new[k])
    )
    print(f"{equal}/{len(ref)} arrays bitwise identical; {'OK' if ok else 'FAILED'} (tol {args.tol:g})")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
