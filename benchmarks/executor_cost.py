"""What the executor costs a flight: section ``executor`` of ``benchmarks/run.py``.

Every node process spins the executor ``formation_ros.executor`` chooses: rclpy's
SingleThreadedExecutor (the default) or its EventsExecutor (``FORMATION_EXECUTOR=events``).
This flies scenarios/phase3.yaml (7 agents, 400 steps) with each, alternating, ``repeats``
times: lockstep on the ideal plant (steps per second of the flight) and real time through
MAVLink on the point-mass vehicle (accuracy, collisions). For each flight it reports the CPU of
every process of the flight (``tree_cpu_s``: the launcher and all it waited for, start-up and
the launcher's report included) and of the agent processes alone.

    python benchmarks/run.py --sections executor
"""

from __future__ import annotations

import statistics
from pathlib import Path

KINDS = ("single", "events")
MODES = {"lockstep": [], "realtime": ["--plant", "mavlink"]}


def bench_flights(run_launch, scenario: Path, base_domain: int, workdir: Path, repeats: int, log) -> dict:
    """Each mode x executor ``repeats`` times, executors alternating within each repeat."""
    out: dict = {f"{mode}_{kind}": [] for mode in MODES for kind in KINDS}
    k = 0
    for r in range(repeats):
        for mode, extra in MODES.items():
            for kind in KINDS:
                res = run_launch(
                    scenario,
                    workdir / f"executor-{mode}-{kind}-{r}",
                    base_domain + k % 10,
                    mode,
                    timeout=300,
                    extra=extra,
                    env_extra={"FORMATION_EXECUTOR": kind},
                )
                k += 1
                m = res.get("metrics", {})
                entry = {
                    "returncode": res.get("returncode"),
                    "load_during": res.get("load_during"),
                    "tree_cpu_s": res.get("tree_cpu_s"),
                    "elapsed_s": res.get("elapsed_s"),
                }
                if m.get("wall_time_s"):
                    entry["steps_per_s"] = m["steps"] / m["wall_time_s"]
                    entry["track_accuracy_pct"] = m.get("track_accuracy_pct")
                    entry["collisions"] = m.get("collisions")
                if "agent_cpu" in res:
                    entry["agent_cpu_s"] = res["agent_cpu"]["cpu_s"]
                log(f"executor {mode} {kind} #{r + 1}: {entry}")
                out[f"{mode}_{kind}"].append(entry)
    return out


def _median(entries: list[dict], key: str) -> float | None:
    values = [e[key] for e in entries if e.get(key) is not None]
    return statistics.median(values) if values else None


def _fmt(x: float | None, digits: int = 1) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def report_lines(res: dict) -> list[str]:
    """The ``executor`` section of docs/benchmarks.md."""
    lines = ["## Executor", ""]
    add = lines.append
    add("Command: `python benchmarks/run.py --sections executor` (`benchmarks/executor_cost.py`):")
    add("scenarios/phase3.yaml (7 agents, 400 steps) flown with each executor of `formation_ros.executor`,")
    add("alternating, lockstep on the ideal plant and real time through MAVLink (point-mass vehicle). CPU: user +")
    add("system seconds of every process of the flight (launcher, nodes, bridges, vehicles; start-up and the")
    add("launcher's report included), and of the agent processes alone. Medians over the runs; the shared")
    add("machine's load in the last column.")
    add("")
    add(
        "| flight | executor | runs | steps/s | CPU, all processes [s] | CPU, agents [s] | accuracy [%] "
        "| collisions | load (1 min) |"
    )
    add("|---|---|---|---|---|---|---|---|---|")
    for mode in MODES:
        for kind in KINDS:
            entries = res.get(f"{mode}_{kind}") or []
            if not entries:
                continue
            loads = [e["load_during"][0] for e in entries if e.get("load_during")]
            collisions = [e["collisions"] for e in entries if e.get("collisions") is not None]
            add(
                f"| {mode} | {kind} | {len(entries)} | {_fmt(_median(entries, 'steps_per_s'))} | "
                f"{_fmt(_median(entries, 'tree_cpu_s'))} | {_fmt(_median(entries, 'agent_cpu_s'))} | "
                f"{_fmt(_median(entries, 'track_accuracy_pct'), 2)} | {collisions} | "
                f"{_fmt(statistics.median(loads) if loads else None)} |"
            )
    add("")
    return lines


def targets(res: dict) -> list[tuple[str, str, bool | None]]:
    """The EventsExecutor must not cost more CPU than the SingleThreadedExecutor (same run)."""
    out: list[tuple[str, str, bool | None]] = []
    for mode in MODES:
        single = _median(res.get(f"{mode}_single") or [], "tree_cpu_s")
        events = _median(res.get(f"{mode}_events") or [], "tree_cpu_s")
        if single and events:
            out.append(
                (
                    f"{mode} phase3 flight: EventsExecutor CPU below the SingleThreadedExecutor's, same run",
                    f"{100 * (events / single - 1):+.0f} % ({events:.1f} vs {single:.1f} CPU s)",
                    events < single,
                )
            )
    return out
