"""Which seeds of a scenario start on a collision course no controller can resolve.

    python benchmarks/start_feasibility.py SCENARIO [--seeds 100] [--first-seed 1000]

Whatever the control, two agents whose commands are bounded by u_max (eq. 18) move apart
from their straight-line relative motion p_ij + v_ij t by at most (2 u_max) t^2 / 2 at time t.
So min_t (|p_ij + v_ij t| + u_max t^2) is an upper bound on the least distance any
controller can keep between them; when it is below two agent radii, contact is certain.
Prints the seeds (seed variants as benchmarks/seed_spread.py) with such a pair.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import yaml
from formation_core.scenario import load_scenario
from seed_spread import variant


def best_possible_gap(p0: np.ndarray, v0: np.ndarray, u_max: float, horizon: float = 5.0) -> np.ndarray:
    """(N, N) upper bound on the least distance any |u| <= u_max control keeps per pair [m]."""
    t = np.linspace(0.0, horizon, 5001)
    rel_p = p0[:, None, :] - p0[None, :, :]
    rel_v = v0[:, None, :] - v0[None, :, :]
    free = np.linalg.norm(rel_p[None] + rel_v[None] * t[:, None, None, None], axis=3)
    return (free + u_max * t[:, None, None] ** 2).min(axis=0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=1000)
    args = ap.parse_args(argv)
    with open(args.scenario, encoding="utf-8") as fh:
        data = yaml.safe_load(fh)
    doomed = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        sc = load_scenario(variant(data, seed))
        bound = best_possible_gap(sc.p0, sc.v0, sc.u_max)
        np.fill_diagonal(bound, np.inf)
        i, j = np.unravel_index(np.argmin(bound), bound.shape)
        if bound[i, j] < 2.0 * sc.agent_radius:
            doomed.append(seed)
            print(
                f"seed {seed}: agents {i + 1} and {j + 1} can keep at most {bound[i, j]:.3f} m "
                f"(< {2 * sc.agent_radius:g} m): contact whatever the control"
            )
    print(f"{len(doomed)} of {args.seeds} seeds start with an unavoidable contact: {','.join(map(str, doomed))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
