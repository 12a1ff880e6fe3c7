"""Where a lockstep step goes: CPU per process and per message, start-up before step 0.

    python benchmarks/lockstep_budget.py [SCENARIO] [--runs 2] [--domain 160] [--profile]
        [--variant NAME=VAR=VALUE ...]

Flies ``formation launch SCENARIO --mode lockstep --no-figures`` (default scenarios/phase3.yaml,
7 agents, K = 1, ideal plant: what most flights of the test suite are), niced, ``--runs`` times
per variant, variants alternating (A/B in the same sitting), and reports per flight:

* steps/s of the flight (``steps / wall_time_s`` of metrics.json) and its start-up
  (``startup_wall_s``: the processes' start to the first virtual-leader sample) and the
  whole command's wall time;
* per process kind (agent, virtual leader, planner, obstacle server, the launcher with its
  monitor): CPU (user + system, ``/proc/PID/stat``) per step of the flight, from the sample
  before step 0 to the end, and the start-up CPU before it;
* with ``--profile`` (``FORMATION_PROFILE_DIR``, formation_ros.run: every node's spin loop
  under cProfile on the CPU clock, which slows the nodes down, so its steps/s are not the
  figure): per process kind, the messages each receiver takes per step (guarded
  subscriptions' callbacks), and the CPU per step in Ed25519 verification, signing,
  (de)serialisation, the executor's wait-set handling and the rest.

A variant ``NAME=VAR=VALUE`` sets the environment variable VAR for its flights (e.g.
``events=FORMATION_EXECUTOR=events``); the default variant is the environment as it is. The
machine is shared: the 1-minute load average before and after each flight is printed; compare
variants only within one sitting. docs/benchmarks.md, "Lockstep step budget", cites the output.
"""

from __future__ import annotations

import argparse
import json
import os
import pstats
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from flight_cpu import TICKS, descendants, label, process_table  # noqa: E402

KINDS = (
    ("agent_node", "agent"),
    ("virtual_leader_node", "virtual leader"),
    ("affine_planner_node", "planner"),
    ("obstacle_server", "obstacle server"),
    ("launcher", "launcher + monitor"),
)

#: cProfile function names -> budget category (the first match wins)
CATEGORIES = (
    ("verify", ("verify' of 'cryptography",)),
    ("sign", ("sign' of 'cryptography",)),
    ("serialise", ("rclpy_serialize", "rclpy_deserialize", "publish_raw", "_rclpy_pybind11.publish")),
    (
        "wait set",
        (
            "_rclpy_pybind11.wait",
            "waitable.py",
            "add_event",
            "add_subscription",
            "add_timer",
            "add_service",
            "add_client",
            "add_guard",
            "event_handler.py",
            "contextlib.py",
            "executors.py",
            "callback_groups.py",
            "task.py",
        ),
    ),
)


def kind_of(name: str) -> str:
    """Budget row of a process label (formation_bringup's launcher or ``-m module``)."""
    for marker, kind in KINDS:
        if marker in name:
            return kind
    return "other"


def sample_flight(root: int, out_dir: Path, period: float) -> list[tuple[float, dict[int, tuple[str, int]]]]:
    """``(monotonic s, pid -> (label, CPU ticks))`` of ``root`` and its descendants every ``period``
    s until ``root`` exits."""
    samples, names = [], {}
    while True:
        now = time.monotonic()
        table = process_table()
        if root not in table:
            break
        tree = descendants(root, table)
        snap = {}
        for pid in tree:
            if pid in table:
                if pid not in names:
                    names[pid] = "launcher" if pid == root else label(pid)
                snap[pid] = (names[pid], table[pid][1])
        samples.append((now, snap))
        time.sleep(period)
    return samples


def first_step_time(out_dir: Path, started: float, metrics: dict) -> float | None:
    """Monotonic time of step 0: the command's start plus the launcher's ``startup_wall_s``."""
    startup = metrics.get("startup_wall_s")
    return None if startup is None else started + float(startup)


def cpu_by_kind(samples, t0: float | None) -> tuple[dict[str, float], dict[str, float], dict[str, int]]:
    """Per kind: CPU s before ``t0`` (start-up) and after it (the flight and the stop); processes."""
    before: dict[str, float] = {}
    after: dict[str, float] = {}
    count: dict[str, int] = {}
    last: dict[int, tuple[str, int]] = {}
    at_t0: dict[int, int] = {}
    for when, snap in samples:
        for pid, (name, ticks) in snap.items():
            last[pid] = (name, ticks)
            if t0 is not None and when <= t0:
                at_t0[pid] = ticks
    for pid, (name, ticks) in last.items():
        kind = kind_of(name)
        count[kind] = count.get(kind, 0) + 1
        pre = at_t0.get(pid, 0)
        before[kind] = before.get(kind, 0.0) + pre / TICKS
        after[kind] = after.get(kind, 0.0) + (ticks - pre) / TICKS
    return before, after, count


def profile_budget(directory: Path, steps: int) -> dict[str, dict[str, float]]:
    """Per kind, per process: messages taken per step and CPU ms per step by category."""
    out: dict[str, list[dict[str, float]]] = {}
    for path in sorted(directory.glob("*.prof")):
        try:
            stats = pstats.Stats(str(path))
        except (EOFError, ValueError, TypeError, OSError):
            continue  # a process killed while writing its profile
        row = {"total": 0.0, "messages": 0.0, **{c: 0.0 for c, _ in CATEGORIES}, "other": 0.0}
        for (file, line, func), (_cc, ncalls, tottime, _ct, _callers) in stats.stats.items():
            key = f"{file}:{line}({func})"
            row["total"] += tottime
            for cat, needles in CATEGORIES:
                if any(n in key for n in needles):
                    row[cat] += tottime
                    break
            else:
                row["other"] += tottime
            if file.endswith("formation_ros/auth.py") and func == "handle":
                row["messages"] += ncalls
        name = path.stem.rsplit("-", 1)[0]
        kind = {"agent": "agent", "virtual_leader": "virtual leader", "affine_planner": "planner"}.get(name, name)
        kind = kind.replace("_", " ")
        scale = {k: (1.0 if k == "messages" else 1e3) / max(steps, 1) for k in row}
        out.setdefault(kind, []).append({k: v * scale[k] for k, v in row.items()})
    return {k: {c: statistics.median(r[c] for r in rows) for c in rows[0]} for k, rows in out.items()}


def fly(scenario: Path, domain: int, env_extra: dict[str, str], profile: bool, period: float) -> dict:
    """One flight; its figures."""
    work = Path(tempfile.mkdtemp(prefix="lockstep-budget-"))
    env = dict(os.environ, **env_extra)
    if profile:
        env["FORMATION_PROFILE_DIR"] = str(work / "profiles")
    cmd = ["nice", "-n", "19", sys.executable, "-m", "formation_bringup.cli", "launch", str(scenario)]
    cmd += ["--mode", "lockstep", "--no-figures", "--domain", str(domain), "--out", str(work / "run")]
    load_before = os.getloadavg()[0]
    started = time.monotonic()
    with open(work / "launch.log", "w") as log:
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        samples = sample_flight(proc.pid, work, period)
        proc.wait()
    total = time.monotonic() - started
    try:
        metrics = json.loads((work / "run" / "metrics.json").read_text())
    except (OSError, ValueError):
        return {"error": f"no metrics.json (exit {proc.returncode}); log: {work / 'launch.log'}"}
    steps = int(metrics.get("steps", 0))
    wall = float(metrics.get("wall_time_s") or 0.0)
    before, after, count = cpu_by_kind(samples, first_step_time(work, started, metrics))
    res = {
        "exit": proc.returncode,
        "steps": steps,
        "complete": metrics.get("complete"),
        "accuracy_pct": metrics.get("track_accuracy_pct"),
        "steps_per_s": steps / wall if wall > 0 else None,
        "startup_wall_s": metrics.get("startup_wall_s"),
        "command_wall_s": total,
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
        "processes": count,
        "startup_cpu_s": before,
        "flight_cpu_ms_per_step": {k: v / max(steps, 1) * 1e3 for k, v in after.items()},
        "work": str(work),
    }
    if profile:
        res["profile"] = profile_budget(work / "profiles", steps)
    return res


#: Messages one lockstep step of phase3 (7 agents, K = 1, 3 leaders, ideal plant) puts on the wire,
#: from the subscriptions the nodes create (docs/architecture.md, topic table): topic ->
#: (publishers, receivers per message, Ed25519 verifications per message).
HOPS = {
    "/uav<i>/state": (7, 10, 10),  # 6 other agents, virtual leader, planner, obstacle server, monitor
    "/formation/virtual_leader": (1, 9, 9),  # 7 agents, planner, monitor
    "/formation/affine": (1, 8, 8),  # every agent subscribes (followers ignore it), monitor
    "/clock": (1, 10, 0),  # every node under use_sim_time (unsigned)
    "/uav<i>/cmd_accel": (7, 0, 0),  # signed; nobody subscribes with the ideal plant
}
TARGET_STEPS_PER_S = 60.0


def bench(base_domain: int, runs: int, log) -> dict:
    """Section ``budget`` of benchmarks/run.py: the executors alternating, ``runs`` flights each."""
    variants = {"single": {"FORMATION_EXECUTOR": "single"}, "events": {"FORMATION_EXECUTOR": "events"}}
    out: dict[str, list[dict]] = {name: [] for name in variants}
    k = 0
    for _ in range(runs):
        for name, env in variants.items():
            res = fly(ROOT / "scenarios" / "phase3.yaml", base_domain + k % 10, env, False, 0.2)
            k += 1
            out[name].append(res)
            log(f"budget {name}: {res}")
    return out


def _ok(runs: list[dict]) -> list[dict]:
    return [x for x in runs if "error" not in x and x.get("steps_per_s")]


def report_lines(res: dict) -> list[str]:
    """The ``budget`` section of docs/benchmarks.md."""
    lines = ["## Lockstep step budget", ""]
    add = lines.append
    add("Command: `python benchmarks/run.py --sections budget` (or `python benchmarks/lockstep_budget.py")
    add("--variant single=FORMATION_EXECUTOR=single --variant events=FORMATION_EXECUTOR=events [--profile]`):")
    add("scenarios/phase3.yaml, 7 agents, K = 1, ideal plant, `formation launch --mode lockstep`, executors")
    add("alternating. CPU per step: user + system of each process (`/proc/PID/stat`) from step 0 to the")
    add("processes' exit, divided by the steps; start-up: the processes' start to the first virtual-leader")
    add("sample (`startup_wall_s` of metrics.json) and the CPU spent before it. Measured on the shared")
    add("two-core machine (load in the table); steps/s and wall times depend on it, CPU per step much less.")
    add("")
    add(
        "| executor | flights | steps/s | start-up [s] | command [s] | agents (7) [ms/step] | virtual leader | planner "
        "| obstacle server | launcher + monitor | all [ms/step] | start-up CPU [s] | load (1 min) |"
    )
    add("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    med = statistics.median
    step_cpu: dict[str, float] = {}  # executor -> all processes' CPU per step [ms], for the reading below
    for name, runs in res.items():
        ok = _ok(runs)
        if not ok:
            continue
        cpu = {kind: med(x["flight_cpu_ms_per_step"].get(kind, 0.0) for x in ok) for _, kind in KINDS}
        step_cpu[name] = sum(cpu.values())
        start_cpu = med(sum(x["startup_cpu_s"].values()) for x in ok)
        loads = "/".join(f"{x['load_before']:.0f}-{x['load_after']:.0f}" for x in ok)
        add(
            f"| {name} | {len(ok)} | {med(x['steps_per_s'] for x in ok):.1f} | "
            f"{med(x['startup_wall_s'] for x in ok):.1f} | {med(x['command_wall_s'] for x in ok):.1f} | "
            f"{cpu['agent']:.1f} | {cpu['virtual leader']:.1f} | {cpu['planner']:.1f} | {cpu['obstacle server']:.1f} | "
            f"{cpu['launcher + monitor']:.1f} | {sum(cpu.values()):.1f} | {start_cpu:.1f} | {loads} |"
        )
    add("")
    add("Per message hop, one step (from the nodes' subscriptions; re-sends come on top, see below):")
    add("")
    add("| topic | publishers | receivers per message | Ed25519 verifications per message | receptions per step |")
    add("|---|---|---|---|---|")
    total_rx = total_verify = 0
    for topic, (pubs, rx, ver) in HOPS.items():
        total_rx += pubs * rx
        total_verify += pubs * ver
        add(f"| `{topic}` | {pubs} | {rx} | {ver} | {pubs * rx} |")
    add(f"| **all** | | | **{total_verify} verifications** | **{total_rx}** |")
    add("")
    add("Re-sends, at about 10 steps/s: every agent's timer re-sends its state every `resend_period` (0.25 s)")
    add("whether or not a step waits (`agent_node.node.on_timer`): 7 x 10 receptions per 2.5 steps, 28 per")
    add("step, as bytes the receivers refuse undecoded (no verification, but one executor round each). The")
    add("virtual leader's watchdog re-sent its sample, newly signed, and `/clock` on the same period, and the")
    add("planner answered each re-send with a newly signed affine sample: about 7 more verifications and 11")
    add("receptions per step. Not changed yet (its flight tests could not be run to the end on the loaded")
    add("machine): the virtual leader re-sending only a sample published at least half a `resend_period`")
    add("before (at more than 8 steps/s: none) and no `/clock` with it removes those; a re-send must stay")
    add("signed anew, since a receiver refuses a copy of bytes it has without counting it as hearing the")
    add("sender, and a standby replica takes over from an active it does not hear.")
    add("")
    single, events = step_cpu.get("single", float("nan")), step_cpu.get("events", float("nan"))
    add(f"Reading: about 125 receptions per step cost {single:.0f} ms of CPU with the SingleThreadedExecutor")
    add(f"({single / 125:.2f} ms each, node logic included) and {events:.0f} ms with the EventsExecutor in this run")
    add("(145 and 90 ms at load 15-27, 2026-12-21); the 87 Ed25519 verifications alone")
    add("are about 10 ms (auth section: 0.11-0.15 ms each). 60 steps/s on two cores allows at most 33 ms")
    add("of CPU per step in all, about 0.27 ms per reception: not reachable with K = 1 (ten processes each")
    add("receiving and verifying every state) by trimming per-message overhead; it takes fewer receptions:")
    add("K > 1 (`--agents-per-process`, inputs received and verified once per process; section 3: N = 20,")
    add("K = 20 at 6x the steps/s of K = 1). With the EventsExecutor the processes did not end on SIGINT")
    add("(`formation launch` SIGTERMed them after its grace period), hence its longer command time.")
    add("Start-up: ten Python processes, each importing its node before step 0. `python -c 'import")
    add("agent_node.node'` took 1.1 s, 0.4 s of it SciPy; SciPy is now imported where it is used")
    add("(formation_core.lazy_scipy), and the agents, the virtual leader and the obstacle server fly")
    add("without it: 0.74 s (measured 2026-12-21 on an idle machine). The planner still loads SciPy and")
    add("cvxpy for its contingency plans. On two cores a flight spends its first 6-8 s before step 0")
    add("(contrast.yaml in lockstep: `startup_wall_s` 7.5 s before, 6.9 s after, one flight each).")
    add("")
    return lines


def targets(res: dict) -> list[tuple[str, str, bool | None]]:
    """Lockstep phase3 (7 agents, K = 1) at >= 60 steps/s with the executor formation launch uses
    (``events``: formation_bringup.commands.launch sets ``FORMATION_EXECUTOR`` so)."""
    ok = _ok(res.get("events", []))
    if not ok:
        return []
    rate = statistics.median(x["steps_per_s"] for x in ok)
    loads = ", ".join(f"{x['load_before']:.0f}" for x in ok)
    return [
        (
            f"lockstep phase3, 7 agents, K = 1: >= {TARGET_STEPS_PER_S:.0f} steps/s",
            f"{rate:.1f} steps/s (load {loads})",
            rate >= TARGET_STEPS_PER_S,
        )
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios" / "phase3.yaml"))
    ap.add_argument("--runs", type=int, default=1, help="flights per variant (default 1)")
    ap.add_argument("--domain", type=int, default=160, help="ROS domain of the first flight (default 160)")
    ap.add_argument("--profile", action="store_true", help="also profile every node (slows it down)")
    ap.add_argument("--period", type=float, default=0.2, help="seconds between /proc samples (default 0.2)")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=VAR=VALUE")
    ap.add_argument("--json", type=Path, help="write the results here")
    args = ap.parse_args(argv)
    variants: dict[str, dict[str, str]] = {}
    for text in args.variant:
        m = re.fullmatch(r"([\w.-]+)=([A-Za-z_]\w*)=(.*)", text)
        if m is None:
            print(f"lockstep_budget: error: --variant {text!r}: expected NAME=VAR=VALUE", file=sys.stderr)
            return 2
        variants.setdefault(m.group(1), {})[m.group(2)] = m.group(3)
    if not variants:
        variants = {"as is": {}}
    if args.runs < 1:
        print("lockstep_budget: error: --runs must be >= 1", file=sys.stderr)
        return 2
    results: dict[str, list[dict]] = {name: [] for name in variants}
    k = 0
    for r in range(args.runs):
        for name, env in variants.items():
            res = fly(Path(args.scenario), args.domain + k % 10, env, args.profile, args.period)
            k += 1
            results[name].append(res)
            print(f"[{name} #{r}] {json.dumps(res, default=str)}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, default=str))
    for name, runs in results.items():
        ok = [x for x in runs if "error" not in x]
        if not ok:
            continue
        med = statistics.median
        print(f"\n## {name}: {len(ok)} flight(s)")
        rate, startup = med(x["steps_per_s"] for x in ok), med(x["startup_wall_s"] for x in ok)
        loads = [round(x["load_before"], 1) for x in ok]
        command = med(x["command_wall_s"] for x in ok)
        print(f"steps/s {rate:.1f}; start-up {startup:.1f} s; command {command:.1f} s; load {loads}")
        print("| process kind | processes | start-up CPU [s] | flight CPU per step [ms] |\n|---|---|---|---|")
        for kind in sorted(ok[0]["flight_cpu_ms_per_step"]):
            print(
                f"| {kind} | {ok[0]['processes'][kind]} | {med(x['startup_cpu_s'].get(kind, 0) for x in ok):.2f} | "
                f"{med(x['flight_cpu_ms_per_step'].get(kind, 0) for x in ok):.2f} |"
            )
        if "profile" in ok[0]:
            cats = ["messages", "verify", "sign", "serialise", "wait set", "other", "total"]
            print("| process (median of its kind) | " + " | ".join(cats) + " |\n|---" * (len(cats) + 1) + "|")
            for kind, row in sorted(ok[0]["profile"].items()):
                print(f"| {kind} | " + " | ".join(f"{row[c]:.2f}" for c in cats) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
