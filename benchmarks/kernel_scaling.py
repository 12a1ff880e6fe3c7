"""Compiled control step at any swarm size (section "kernels" of benchmarks/run.py).

Each size N runs in its own process (``python benchmarks/kernel_scaling.py N``), which prints one
JSON line: its peak resident memory then tells what N agents cost. The swarm is
``generators.large_scenario(N, jitter=1, seed=1)`` (a grid at 10 m spacing translating at 30 m/s,
obstacles on its flanks, stress built directly). Measured:

* ``step_ms`` (wall) and ``step_cpu_ms`` (``time.process_time``): one control step of all N
  agents, ``kernels.step_agents`` (the compiled RK4 step of eqs. 16-18 with the proposed law,
  eq. 19, every obstacle active) from the initial state, median over ``REPEATS`` calls after one
  warm-up. The law is built from the generated stress by ``simulator.build_law`` without the
  Lemma 2 check, which the N = 10,000 grid fails (its smallest nontrivial stress eigenvalue, 8e-8
  of the diagonal, is below ``affine.PSD_TOL``; ``simulate`` refuses it on either backend);
* ``tick_ms``, ``tick_cpu_ms``: ``simulate(..., backend="compiled")`` per step (the whole tick
  loop: virtual leader, targets, collision screen, step, recording), median from the
  ``progress`` callback after 2 warm-up steps, where ``simulate`` accepts the formation
  (``null`` and the reason otherwise);
* ``numpy_step_ms``: ``control.step_agents`` on the same input, once (the reference), up to
  N = 2000;
* ``maxrss_kb``: the process's peak resident memory (``ru_maxrss``).
"""

from __future__ import annotations

import dataclasses
import json
import resource
import sys
import time

import numpy as np

REPEATS = 9
TICK_STEPS = 12


def measure(n: int) -> dict:
    from formation_core.control import Reference, WorldSample, step_agents
    from formation_core.errors import FormationError
    from formation_core.generators import large_scenario, load_generated
    from formation_core.simulator import build_law, simulate

    from formation_core import kernels

    scenario, stress = load_generated(large_scenario(n, duration=round((TICK_STEPS + 2) * 0.1, 6), jitter=1.0, seed=1))
    law = build_law(scenario, stress, list(scenario.leaders), "proposed")
    p, v = np.array(scenario.p0, dtype=float), np.array(scenario.v0, dtype=float)
    world = WorldSample(p=p, v=v, a=np.zeros_like(p), alive=np.ones(n, dtype=bool))
    ref = Reference(p, v, np.zeros_like(p), p.mean(axis=0), v.mean(axis=0), np.zeros(2), tuple(scenario.obstacles))
    idx = np.arange(n)
    kernels.step_agents(law, idx, world, ref, 0.1)  # warm-up: loads the machine code
    times, cpus = [], []
    for _ in range(REPEATS):
        t0, c0 = time.perf_counter(), time.process_time()
        kernels.step_agents(law, idx, world, ref, 0.1)
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    out: dict = {"n": n, "step_ms": 1e3 * float(np.median(times)), "step_min_ms": 1e3 * float(np.min(times))}
    out["step_cpu_ms"] = 1e3 * float(np.median(cpus))
    out["neighbours"] = _neighbours(scenario)
    if n <= 2000:
        t0 = time.perf_counter()
        step_agents(law, idx, world, ref, 0.1)
        out["numpy_step_ms"] = 1e3 * (time.perf_counter() - t0)
    walls: list[float] = []
    cpu_marks: list[float] = []

    def progress(_k: int) -> None:
        walls.append(time.perf_counter())
        cpu_marks.append(time.process_time())

    try:
        simulate(
            dataclasses.replace(scenario, steps=TICK_STEPS + 2),
            "proposed",
            progress=progress,
            stress=stress,
            backend="compiled",
        )
        out["tick_ms"] = 1e3 * float(np.median(np.diff(walls)[1:]))
        out["tick_cpu_ms"] = 1e3 * float(np.median(np.diff(cpu_marks)[1:]))
    except FormationError as exc:
        out["tick_ms"] = out["tick_cpu_ms"] = None
        out["tick_refused"] = str(exc).split(";")[0]
    out["maxrss_kb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return out


def _neighbours(scenario) -> float:
    from scipy.spatial import cKDTree

    tree = cKDTree(scenario.p0)
    radius = max(scenario.gains.sensing_range, scenario.gains.d_agent)
    return float(np.mean(tree.query_ball_point(scenario.p0, radius, return_length=True)) - 1.0)


if __name__ == "__main__":
    print(json.dumps(measure(int(sys.argv[1]))))
