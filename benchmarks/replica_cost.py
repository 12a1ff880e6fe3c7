"""The cost of replicated ground nodes: section ``replicas`` of ``benchmarks/run.py``.

The same generated 7-agent scenario flown in real time with ``--replicas 1`` (one planner, one
virtual leader) and ``--replicas 2`` (each with a standby that shadows it), one after the other
in the same run. Measured: the CPU time of the whole flight, every process the launcher started
and the launcher itself (``RUSAGE_CHILDREN`` of this process before and after: the launcher
reaps its processes and is reaped by us), over the flight's wall time, so both flights count
the same things; the track accuracy, and that no standby took over (a false takeover is a
``takeover`` fault in the report).
"""

from __future__ import annotations

import resource
from pathlib import Path


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def bench_replicas(run_launch, write_scenario, base_domain: int, workdir: Path, duration: float) -> dict:
    """One real-time flight per replica count; CPU of everything the launcher ran [s, cores]."""
    path = write_scenario(7, duration, workdir, "replicas7")
    out: dict = {}
    for k, replicas in enumerate((1, 2)):
        before = _children_cpu_s()
        res = run_launch(
            path,
            workdir / f"replicas-{replicas}",
            base_domain + k,
            "realtime",
            timeout=300,
            per_process=7,
            extra=["--replicas", str(replicas)],
        )
        cpu_s = _children_cpu_s() - before
        m = res.get("metrics", {})
        faults = m.get("faults", [])
        out[f"replicas_{replicas}"] = {
            "returncode": res.get("returncode"),
            "cpu_s": cpu_s,
            "elapsed_s": res.get("elapsed_s"),
            "cores": cpu_s / res["elapsed_s"] if res.get("elapsed_s") else None,
            "track_accuracy_pct": m.get("track_accuracy_pct"),
            "collisions": m.get("collisions"),
            "takeovers": sum(1 for f in faults if isinstance(f, dict) and f.get("kind") == "takeover"),
            "load_during": res.get("load_during"),
        }
    return out


def report_lines(res: dict) -> list[str]:
    """The ``replicas`` section of docs/benchmarks.md."""
    lines = ["## Replicated ground nodes", ""]
    add = lines.append
    add("Command: `python benchmarks/run.py --sections replicas` (`benchmarks/replica_cost.py`): the same generated")
    add("7-agent scenario in real time (`--agents-per-process 7`), `--replicas 1` then `--replicas 2`, in the same")
    add("run. CPU: every process of the flight and the launcher (start-up included), from the benchmark's")
    add("reaped children; measured on the shared two-core machine (load average in the last column).")
    add("")
    add("| run | exit | CPU [s] | wall [s] | CPU [cores] | accuracy [%] | collisions | takeovers | load (1 min) |")
    add("|---|---|---|---|---|---|---|---|---|")
    for key, e in res.items():
        cores = f"{e['cores']:.2f}" if e.get("cores") is not None else "-"
        load = e.get("load_during") or ["-"]
        add(
            f"| {key} | {e.get('returncode')} | {e['cpu_s']:.1f} | {e.get('elapsed_s') or 0:.1f} | {cores} | "
            f"{e.get('track_accuracy_pct', '-')} | {e.get('collisions', '-')} | {e.get('takeovers')} | {load[0]} |"
        )
    add("")
    return lines


def targets(res: dict) -> list[tuple[str, str, bool | None]]:
    """The replicas add < 10 % CPU to a 7-agent real-time flight (the same run's two flights)."""
    one, two = res.get("replicas_1", {}), res.get("replicas_2", {})
    if not one.get("cpu_s") or "cpu_s" not in two:
        return []
    more = two["cpu_s"] / one["cpu_s"] - 1.0
    return [
        (
            "--replicas 2 adds < 10 % CPU to a 7-agent real-time flight, same run",
            f"{100 * more:+.0f} % ({two['cpu_s']:.1f} vs {one['cpu_s']:.1f} s CPU)",
            more < 0.10,
        )
    ]
