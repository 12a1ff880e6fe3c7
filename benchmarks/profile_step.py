"""Time (or profile) the batch simulator on a generated swarm.

    python benchmarks/profile_step.py N STEPS [METHOD]
    python -m cProfile -s tottime benchmarks/profile_step.py 1000 20

Builds ``formation_core.generators.large_scenario(N)`` (jitter 1 m, seed 1), flies STEPS steps
with the precomputed stress and prints the median wall and CPU time per step (after two
warm-up steps) and the set-up time (loading, Lemma checks, law).
"""

from __future__ import annotations

import sys
import time

import numpy as np
from formation_core.generators import large_scenario, load_generated
from formation_core.simulator import simulate


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    n, steps = int(argv[0]), int(argv[1])
    method = argv[2] if len(argv) > 2 else "proposed"
    t0 = time.perf_counter()
    scenario, stress = load_generated(large_scenario(n, duration=round(steps * 0.1, 6), jitter=1.0, seed=1))
    t_load = time.perf_counter() - t0
    walls: list[float] = []
    cpus: list[float] = []

    def progress(_k: int) -> None:
        walls.append(time.perf_counter())
        cpus.append(time.process_time())

    t1 = time.perf_counter()
    record = simulate(scenario, method, progress=progress, stress=stress)
    total = time.perf_counter() - t1
    dw, dc = np.diff(walls)[1:], np.diff(cpus)[1:]
    print(
        f"N={n} {method}: {1e3 * np.median(dw):.2f} ms/step wall, {1e3 * np.median(dc):.2f} ms/step CPU "
        f"(median of {dw.size}); load {t_load:.2f} s, plan {total - record.meta['wall_time_s']:.2f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
