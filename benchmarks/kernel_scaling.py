"""Compiled control step at any swarm size (section "kernels" of benchmarks/run.py).

Each size N runs in its own process (``python benchmarks/kernel_scaling.py N``), which prints one
JSON line: its peak resident memory then tells what N agents cost. The swarm is
``generators.large_scenario(N, jitter=1, seed=1)`` (a grid at 10 m spacing translating at 30 m/s,
obstacles on its flanks, stress built directly). Measured:

* ``step_ms`` (wall) and ``step_cpu_ms`` (``time.process_time``): one control step of all N
  agents, ``kernels.step_agents`` (the compiled RK4 step of eqs. 16-18 with the proposed law,
  eq. 19, every obstacle active) from the initial state, median over ``REPEATS`` calls after one
  warm-up. The law is built from the generated stress by ``simulator.build_law`` (no Lemma 2
  check; ``simulate`` checks it, with a tolerance that scales with N,
  ``affine.eigenvalue_tolerance``, which the N = 10,000 grid, smallest nontrivial eigenvalue 8e-8
  of the diagonal, passes);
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
import os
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


# --------------------------------------------------------------------------- section "kernels" of run.py

#: Swarm sizes of the section (each in its own process).
SIZES = (50, 200, 1000, 2000, 5000, 10000)
#: Targets of the compiled backend at any N (docs/benchmarks.md, section kernels).
PER_AGENT_RATIO_MAX = 2.0
STEP_1000_MAX_MS = 10.0
STEP_10000_MAX_MS = 150.0
EXPONENT_MAX = 1.1


def bench(sizes=SIZES, log=print) -> dict:
    """Run :func:`measure` for every size in a fresh process; derived figures in ``"derived"``."""
    import subprocess
    from pathlib import Path

    runs: dict = {}
    load_before = list(os.getloadavg())
    for n in sizes:
        done = subprocess.run(
            [sys.executable, str(Path(__file__).resolve()), str(n)],
            capture_output=True,
            text=True,
            check=True,
            timeout=3600,
        )
        runs[str(n)] = json.loads(done.stdout.strip().splitlines()[-1])
        e = runs[str(n)]
        log(
            f"kernels N={n}: step {e['step_ms']:.2f} ms wall / {e['step_cpu_ms']:.2f} ms CPU, "
            f"tick {e.get('tick_ms')}, rss {e['maxrss_kb'] / 1024:.0f} MiB"
        )
    load = {"before": load_before, "after": list(os.getloadavg())}
    return {"sizes": list(sizes), "runs": runs, "derived": derive(runs, list(sizes)), "load": load}


def derive(runs: dict, sizes: list[int]) -> dict:
    """Per-agent costs, the growth exponent over N = 200 ... 10,000 and the memory per agent."""
    out: dict = {}
    for kind, key in (("wall", "step_ms"), ("cpu", "step_cpu_ms")):
        per = {n: 1e3 * runs[str(n)][key] / n for n in sizes}  # us per agent-step
        out[f"us_per_agent_{kind}"] = {str(n): per[n] for n in sizes}
        if 50 in per and 1000 in per:
            out[f"ratio_1000_50_{kind}"] = per[1000] / per[50]
        pts = [(n, runs[str(n)][key]) for n in sizes if 200 <= n <= 10000]
        if len(pts) >= 2:
            x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
            out[f"exponent_{kind}"] = float(np.polyfit(x, y, 1)[0])
    lo, hi = min(sizes), max(sizes)
    out["memory_per_agent_kb"] = (runs[str(hi)]["maxrss_kb"] - runs[str(lo)]["maxrss_kb"]) / (hi - lo)
    return out


def _fmt(x, digits: int = 2) -> str:
    return "-" if x is None else f"{x:,.{digits}f}"


def report_lines(res: dict, cmd: str) -> list[str]:
    """The report's section on the compiled backend at any N."""
    d = res["derived"]
    lines = [
        "## 2b. Compiled control step at any N",
        "",
        f"Command: `nice -n 19 {cmd} --sections kernels` (each N a fresh process running",
        "`benchmarks/kernel_scaling.py N`). Scenario as section 2 (`large_scenario(N, jitter=1, seed=1)`,",
        "proposed law, every obstacle active). *Step*: one `kernels.step_agents` call for all N agents from",
        "the initial state (the compiled RK4 step, eqs. 16-18), median of 9 after a warm-up. *Tick*:",
        '`simulate(..., backend="compiled")` per step from the `progress` callback (virtual leader,',
        "targets, collision screen, step, recording); `-` where `simulate` refuses the formation (the",
        "Lemma 2 check's tolerance scales with N, `affine.eigenvalue_tolerance`, so the N = 10,000 grid,",
        "smallest nontrivial eigenvalue 8e-8 of the diagonal, now flies; the step is timed on the law",
        "built from the generated stress without the check). *numpy step*: `control.step_agents`, once. Peak",
        "RSS: `ru_maxrss` of the process (numba and LLVM included, hence the memory per agent is the",
        "difference between the largest and smallest N over their difference).",
        "",
    ]
    if "load" in res:
        before, after = res["load"]["before"], res["load"]["after"]
        steps = [res["runs"][str(n)] for n in res["sizes"]]
        inflation = max(e["step_ms"] / e["step_cpu_ms"] for e in steps if e["step_cpu_ms"] > 0.0)
        lines += [
            f"Measured on the shared 2-core machine at a 1-minute load of {before[0]:.1f} before and "
            f"{after[0]:.1f} after: wall times are inflated by the other jobs (up to {inflation:.0f}x here), so the",
            "verdicts below use CPU time, itself slowed by the contention for caches and cores.",
            "",
        ]
    lines += [
        "| N | neighbours | step wall [ms] | step CPU [ms] | us per agent-step (CPU) | tick wall [ms] "
        "| tick CPU [ms] | numpy step [ms] | peak RSS [MiB] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for n in res["sizes"]:
        e = res["runs"][str(n)]
        lines.append(
            f"| {n} | {e['neighbours']:.0f} | {_fmt(e['step_ms'])} | {_fmt(e['step_cpu_ms'])} "
            f"| {_fmt(d['us_per_agent_cpu'][str(n)])} | {_fmt(e.get('tick_ms'))} | {_fmt(e.get('tick_cpu_ms'))} "
            f"| {_fmt(e.get('numpy_step_ms'))} | {e['maxrss_kb'] / 1024:,.0f} |"
        )
    tick = _tick_ratio(res["runs"])
    lines += [
        "",
        "The N = 50 step includes `kernels.step_agents`' per-call packing (obstacles, stress rows,",
        "parameters: a few tenths of a millisecond), which the tick loop does once per flight; the tick's",
        f"per-agent cost N = 1000 / N = 50 is {_fmt(tick)} (CPU).",
        "",
        f"Per-agent step cost N = 1000 / N = 50: {_fmt(d.get('ratio_1000_50_wall'))} (wall), "
        f"{_fmt(d.get('ratio_1000_50_cpu'))} (CPU). Growth exponent of the step time, N = 200 ... 10,000: "
        f"{_fmt(d.get('exponent_wall'))} (wall), {_fmt(d.get('exponent_cpu'))} (CPU). Memory per agent: "
        f"{_fmt(d['memory_per_agent_kb'], 1)} KiB (peak RSS, N = {min(res['sizes'])} ... {max(res['sizes'])}).",
        "",
    ]
    return lines


def _tick_ratio(runs: dict) -> float | None:
    """Per-agent tick CPU cost of N = 1000 over N = 50 (None without both)."""
    a, b = runs.get("1000", {}).get("tick_cpu_ms"), runs.get("50", {}).get("tick_cpu_ms")
    return None if a is None or b is None else (a / 1000.0) / (b / 50.0)


def targets(res: dict) -> list[tuple[str, str, bool | None]]:
    """(target, measured, met) rows of the issue-15 targets, judged on CPU time (the machine is shared)."""
    d, runs = res["derived"], res["runs"]
    rows: list[tuple[str, str, bool | None]] = []
    if "ratio_1000_50_cpu" in d:
        rows.append(
            (
                f"compiled: per-agent step cost N = 1000 <= {PER_AGENT_RATIO_MAX:g}x N = 50",
                f"{d['ratio_1000_50_cpu']:.2f}x (CPU), {d['ratio_1000_50_wall']:.2f}x (wall)",
                d["ratio_1000_50_cpu"] <= PER_AGENT_RATIO_MAX,
            )
        )
    tick = _tick_ratio(runs)
    if tick is not None:
        rows.append(
            (
                f"compiled: per-agent tick cost (simulate) N = 1000 <= {PER_AGENT_RATIO_MAX:g}x N = 50",
                f"{tick:.2f}x (CPU)",
                tick <= PER_AGENT_RATIO_MAX,
            )
        )
    for n, limit in ((1000, STEP_1000_MAX_MS), (10000, STEP_10000_MAX_MS)):
        if str(n) in runs:
            e = runs[str(n)]
            rows.append(
                (
                    f"compiled: N = {n:,} step <= {limit:g} ms",
                    f"{e['step_cpu_ms']:.1f} ms CPU, {e['step_ms']:.1f} ms wall",
                    e["step_cpu_ms"] <= limit,
                )
            )
    if "exponent_cpu" in d:
        rows.append(
            (
                f"compiled: growth exponent <= {EXPONENT_MAX:g} (N = 200 ... 10,000)",
                f"{d['exponent_cpu']:.2f} (CPU), {d['exponent_wall']:.2f} (wall)",
                d["exponent_cpu"] <= EXPONENT_MAX,
            )
        )
    rows.append(("compiled: memory per agent reported", f"{d['memory_per_agent_kb']:.1f} KiB", True))
    return rows
