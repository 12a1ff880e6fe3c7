"""Measure the formation stack and regenerate docs/benchmarks.md.

One command::

    python benchmarks/run.py            # full run (several minutes)
    python benchmarks/run.py --quick    # fewer repeats, steps and agents: about 3 minutes

It measures, on the machine it runs on:

1. batch simulator wall time of every shipped scenario (scenarios/*.yaml) with both methods,
   interleaved, median over repeats; the proposed / affine ratio of the same run (the paper's
   Table 1: 450 s / 40 s = 11.25 in MATLAB) and the real-time factor (simulated / wall time),
   on the default (compiled) backend and on the numpy reference;
2. the batch step cost against swarm size (generated grids, formation_core.generators), median
   per-step wall and CPU time after warm-up, a log-log plot (docs/benchmarks_scaling.png) and
   the least-squares growth exponent between N = 200 and 5000;
3. distributed lockstep throughput (steps/s) with ``formation launch`` (one OS process per
   agent, or K agents per process with ``--agents-per-process``) and the memory of every agent
   process (VmRSS / VmHWM from /proc);
4. real-time mode (10 Hz): deadline misses and state-to-command latency, measured from
   outside by a subscriber process on the run's ROS domain (same K options);
5. the seed sweep ``formation sweep scenarios/phase3.yaml --seeds 100 --method both --jobs 2``
   (200 flights on two local worker processes, figures included): wall and CPU time of the
   whole command (under 60 s on 2 cores).
6. ``formation view`` (the live view, ``benchmarks/view_cost.py``): CPU of serving a 7-aircraft
   real-time flight to one Foxglove client, and the flight's accuracy with and without it.
7. JSBSim (``benchmarks/jsbsim_cost.py``): the batch ``--plant jsbsim`` run of
   scenarios/c172x_obstacles.yaml as a real-time factor, and a 7-aircraft lockstep MAVLink launch
   through JSBSim against the same launch on the point-mass vehicle (wall-time ratio, target <= 2).

Raw numbers go to benchmarks/results/latest.json. Timings on a shared machine are noisy:
every figure is a median, CPU time (time.process_time) is reported next to wall time, and the
load average is recorded before and after.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import platform
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import auth_cost  # benchmarks/auth_cost.py, section "auth"
import executor_cost  # benchmarks/executor_cost.py, section "executor"
import kernel_scaling  # benchmarks/kernel_scaling.py, section "kernels"
import lockstep_budget  # benchmarks/lockstep_budget.py, section "budget"
import replica_cost  # benchmarks/replica_cost.py, section "replicas"

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
RESULTS = ROOT / "benchmarks" / "results"
PAPER_PROPOSED_S, PAPER_AFFINE_S = 450.0, 40.0

# --------------------------------------------------------------------------- helpers


def log(msg: str) -> None:
    print(f"[bench {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def median(values) -> float:
    return float(np.median(np.asarray(values, dtype=float))) if len(values) else math.nan


def percentile(values, q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else math.nan


def loadavg() -> list[float]:
    try:
        return [float(x) for x in Path("/proc/loadavg").read_text().split()[:3]]
    except OSError:
        return []


def machine() -> dict:
    cpu = "unknown"
    cores_listed = 0
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name") and cpu == "unknown":
                cpu = line.split(":", 1)[1].strip()
            if line.startswith("processor"):
                cores_listed += 1
    except OSError:
        pass
    try:
        mem_kb = int(
            next(x for x in Path("/proc/meminfo").read_text().splitlines() if x.startswith("MemTotal")).split()[1]
        )
    except (OSError, StopIteration, ValueError):
        mem_kb = 0
    import numpy
    import scipy

    try:
        commit = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
        ).stdout.strip()
        dirty = bool(
            subprocess.run(
                ["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                capture_output=True,
                text=True,
                check=False,
            ).stdout.strip()
        )
    except OSError:
        commit, dirty = "", False
    return {
        "cpu": cpu,
        "cores": os.cpu_count() or cores_listed,
        "memory_gb": round(mem_kb / 1024**2, 1),
        "kernel": platform.release(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "ros_distro": os.environ.get("ROS_DISTRO", "jazzy (pip wheels)"),
        "rmw": os.environ.get("RMW_IMPLEMENTATION", ""),
        "date": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "commit": commit + ("+dirty" if dirty else ""),
    }


# --------------------------------------------------------------------------- 1. batch scenarios


def bench_batch(repeats: int) -> tuple[dict, float | None]:
    """Every shipped scenario, both methods interleaved, on the default (compiled) backend and on numpy.

    The first compiled call of the run (numba's cache load, or the compilation on a fresh clone)
    is timed separately and left out of the medians by one warm-up flight per scenario and
    backend.
    """
    from formation_core.scenario import load_scenario
    from formation_core.simulator import default_backend, simulate

    backend = default_backend()
    out = {}
    first_call = None
    for path in sorted((ROOT / "scenarios").glob("*.yaml")):
        scenario = load_scenario(path)
        t0 = time.perf_counter()
        simulate(scenario, "proposed", backend=backend)  # warm-up (imports, kernel load, caches)
        if first_call is None:
            first_call = time.perf_counter() - t0
        simulate(scenario, "affine", backend="numpy")
        runs = {(b, m): [] for b in (backend, "numpy") for m in ("proposed", "affine")}
        for _ in range(repeats):
            for b, method in runs:  # interleaved: both methods and backends see the same machine load
                wall0, cpu0 = time.perf_counter(), time.process_time()
                record = simulate(scenario, method, backend=b)
                runs[(b, method)].append(
                    (time.perf_counter() - wall0, time.process_time() - cpu0, record.meta["wall_time_s"])
                )
                if record.meta.get("backend", "numpy") != b:
                    log(f"batch {path.stem}: {b} backend not supported, flew {record.meta.get('backend')}")
        entry = {"agents": scenario.num_agents, "steps": scenario.steps, "sim_time_s": scenario.duration}
        entry["backend"] = backend
        for (b, method), samples in runs.items():
            wall = median([s[0] for s in samples])
            stats = {
                "wall_s": wall,
                "cpu_s": median([s[1] for s in samples]),
                "loop_s": median([s[2] for s in samples]),
                "wall_all_s": [s[0] for s in samples],
                "rtf": scenario.duration / wall,
            }
            if b == backend:
                entry[method] = stats
            else:
                entry.setdefault("numpy", {})[method] = stats
        entry["ratio_wall"] = entry["proposed"]["wall_s"] / entry["affine"]["wall_s"]
        entry["ratio_cpu"] = entry["proposed"]["cpu_s"] / entry["affine"]["cpu_s"]
        if "numpy" in entry:
            ref = entry["numpy"]
            ref["ratio_wall"] = ref["proposed"]["wall_s"] / ref["affine"]["wall_s"]
            ref["ratio_cpu"] = ref["proposed"]["cpu_s"] / ref["affine"]["cpu_s"]
        out[path.stem] = entry
        log(
            f"batch {path.stem} [{backend}]: proposed {entry['proposed']['wall_s']:.4f} s, "
            f"affine {entry['affine']['wall_s']:.4f} s,"
            f" ratio {entry['ratio_wall']:.2f}, RTF {entry['proposed']['rtf']:.0f}"
            + (f"; numpy RTF {entry['numpy']['proposed']['rtf']:.0f}" if "numpy" in entry else "")
        )
    return out, first_call


# --------------------------------------------------------------------------- 2. scaling


def neighbours_per_agent(scenario) -> float:
    from scipy.spatial import cKDTree

    tree = cKDTree(scenario.p0)
    counts = tree.query_ball_point(
        scenario.p0, max(scenario.gains.sensing_range, scenario.gains.d_agent), return_length=True
    )
    return float(np.mean(counts) - 1.0)


def bench_scaling(sizes: list[int], steps: dict[int, int], warmup: int, methods: tuple[str, ...]) -> dict:
    from formation_core.generators import large_scenario, load_generated
    from formation_core.simulator import simulate

    out: dict = {"sizes": sizes, "warmup_steps": warmup, "runs": {}}
    for n in sizes:
        k = steps[n]
        t0 = time.perf_counter()
        mapping = large_scenario(n, duration=round((k + warmup) * 0.1, 6), jitter=1.0, seed=1)
        scenario, stress = load_generated(mapping)
        t_load = time.perf_counter() - t0
        entry = {"steps": k, "obstacles": len(scenario.obstacles), "edges": len(scenario.edges), "load_s": t_load}
        entry["neighbours"] = neighbours_per_agent(scenario)
        for method in methods:
            walls: list[float] = []
            cpus: list[float] = []

            def progress(_k: int, walls=walls, cpus=cpus) -> None:
                walls.append(time.perf_counter())
                cpus.append(time.process_time())

            t1 = time.perf_counter()
            record = simulate(scenario, method, progress=progress, stress=stress)
            total = time.perf_counter() - t1
            dw, dc = np.diff(walls)[warmup - 1 :], np.diff(cpus)[warmup - 1 :]
            entry[method] = {
                "step_wall_ms": 1e3 * median(dw),
                "step_cpu_ms": 1e3 * median(dc),
                "step_wall_p90_ms": 1e3 * percentile(dw, 90),
                "plan_s": total - record.meta["wall_time_s"],
                "collisions": int(record.crashed[-1].sum()),
            }
            log(
                f"scaling N={n} {method}: {entry[method]['step_wall_ms']:.2f} ms/step wall, "
                f"{entry[method]['step_cpu_ms']:.2f} ms cpu (plan {entry[method]['plan_s']:.2f} s)"
            )
        out["runs"][str(n)] = entry
    for method in methods:
        for kind in ("wall", "cpu"):
            pts = [(n, out["runs"][str(n)][method][f"step_{kind}_ms"]) for n in sizes if 200 <= n <= 5000]
            if len(pts) >= 2:
                x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
                slope = float(np.polyfit(x, y, 1)[0])
                out.setdefault("exponent", {}).setdefault(method, {})[kind] = slope
    return out


def plot_scaling(scaling: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = scaling["sizes"]
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    styles = {"proposed": "o-", "affine": "s--"}
    for method in ("proposed", "affine"):
        if method not in scaling["runs"][str(sizes[0])]:
            continue
        wall = [scaling["runs"][str(n)][method]["step_wall_ms"] for n in sizes]
        cpu = [scaling["runs"][str(n)][method]["step_cpu_ms"] for n in sizes]
        exp = scaling.get("exponent", {}).get(method, {}).get("cpu", math.nan)
        ax.loglog(sizes, wall, styles[method], label=f"{method}: wall")
        ax.loglog(sizes, cpu, styles[method], alpha=0.45, label=f"{method}: CPU (exponent {exp:.2f}, N=200-5000)")
    ref_n = np.array([sizes[0], sizes[-1]], dtype=float)
    base = scaling["runs"][str(sizes[-1])]["proposed"]["step_cpu_ms"]
    ax.loglog(ref_n, base * ref_n / ref_n[-1], ":", color="grey", label="slope 1 (linear)")
    ax.axhline(50.0, color="tab:red", lw=0.8, ls="-.", label="target: 50 ms at N = 1000")
    ax.set_xlabel("agents N")
    ax.set_ylabel("batch simulator time per step [ms]")
    ax.set_title("Batch step cost vs swarm size (median after warm-up)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --------------------------------------------------------------------------- ROS runs


def formation_cmd() -> list[str]:
    exe = shutil.which("formation")
    return [exe] if exe else [sys.executable, "-m", "formation_bringup.cli"]


def ros_env(domain: int) -> dict[str, str]:
    from formation_bringup.isolation import isolated

    env = isolated(os.environ, domain)  # loopback UDP, no shared memory
    env["PYTHONUNBUFFERED"] = "1"
    return env


def processes_mentioning(marker: str) -> dict[int, list[str]]:
    """PID -> argv of every process whose command line mentions ``marker``."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().decode(errors="replace").split("\0")
        except OSError:
            continue
        if marker in " ".join(argv):
            found[int(entry.name)] = argv
    return found


def agent_processes(marker: str) -> dict[int, str]:
    """PIDs of agent processes (``agent_node.node``: one agent; ``agent_node.host``: K agents) whose
    command line mentions ``marker`` (the run's scenario file), named as the launcher names them."""
    found = {}
    for pid, argv in processes_mentioning(marker).items():
        if "agent_node.node" in argv:
            name = next((p.split("/uav")[1] for p in argv if p.startswith("__ns:=/uav")), "?")
            found[pid] = f"uav{name}"
        elif "agent_node.host" in argv and "--agents" in argv[:-1]:
            found[pid] = f"agents{argv[argv.index('--agents') + 1]}"
    return found


def proc_memory(pid: int) -> dict[str, int] | None:
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    out = {}
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            out[key] = int(value.split()[0])  # kB
    return out


def proc_cpu(pid: int) -> float | None:
    """User + system CPU time of ``pid`` so far [s] (/proc/<pid>/stat)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def stop_group(proc: subprocess.Popen, what: str, grace: float = 30.0) -> None:
    """Wait up to ``grace`` s for ``proc`` (its own session); then SIGINT, SIGTERM, SIGKILL its group."""
    try:
        proc.wait(timeout=grace)
        return
    except subprocess.TimeoutExpired:
        pass
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        log(f"{what} (pid {proc.pid}) still running: sending {signal.Signals(sig).name} to its process group")
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=15.0)
            return
        except subprocess.TimeoutExpired:
            continue


def run_launch(
    scenario_path: Path,
    out_dir: Path,
    domain: int,
    mode: str,
    timeout: float,
    observe: int = 0,
    observe_s: float = 0.0,
    per_process: int = 1,
    extra: Sequence[str] = (),
    env_extra: dict[str, str] | None = None,
) -> dict:
    """Run ``formation launch`` as a subprocess, sampling the agents' memory; optionally observe topics.

    ``per_process``: ``--agents-per-process`` (K agents per OS process); ``extra``: more options;
    ``env_extra``: more environment variables. ``tree_cpu_s`` in the result: user + system CPU of
    the launcher and every process it waited for (all of the flight's processes)."""
    env = {**ros_env(domain), **(env_extra or {})}
    out_dir.mkdir(parents=True, exist_ok=True)
    observer = None
    obs_file = out_dir / "observer.json"
    obs_log = out_dir / "observer.log"
    if observe:
        observer = subprocess.Popen(
            [
                sys.executable,
                str(Path(__file__).resolve()),
                "--observe",
                str(observe),
                "--domain",
                str(domain),
                "--observe-out",
                str(obs_file),
                "--observe-seconds",
                str(observe_s),
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=obs_log.open("wb"),
            start_new_session=True,
        )
        time.sleep(1.0)
    cmd = [
        *formation_cmd(),
        "launch",
        str(scenario_path),
        "--mode",
        mode,
        "--out",
        str(out_dir / "run"),
        "--no-figures",
        "--domain",
        str(domain),
        "--timeout",
        str(timeout),
        "--agents-per-process",
        str(per_process),
        *extra,
    ]
    t0 = time.perf_counter()
    children_before = resource.getrusage(resource.RUSAGE_CHILDREN)
    launch_log = out_dir / "launch.log"
    # A file, not a pipe: a swarm that logs a lot must never block on a full pipe buffer.
    with launch_log.open("wb") as sink:
        proc = subprocess.Popen(cmd, env=env, stdout=sink, stderr=subprocess.STDOUT, start_new_session=True)
    memory: dict[int, dict] = {}
    names: dict[int, str] = {}
    marker = str(scenario_path)
    deadline = t0 + timeout + 60.0
    while proc.poll() is None:
        for pid, name in agent_processes(marker).items():
            names[pid] = name
            mem, cpu = proc_memory(pid), proc_cpu(pid)
            if mem:
                prev = memory.get(pid, {"VmHWM": 0, "cpu_s": 0.0, "first": time.perf_counter()})
                memory[pid] = {
                    "VmRSS": mem.get("VmRSS", 0),
                    "VmHWM": max(mem.get("VmHWM", 0), prev["VmHWM"]),
                    "cpu_s": max(cpu or 0.0, prev["cpu_s"]),
                    "first": prev["first"],
                    "last": time.perf_counter(),
                }
        if time.perf_counter() > deadline:
            stop_group(proc, "formation launch", grace=0.0)
            break
        time.sleep(0.5)
    stop_group(proc, "formation launch", grace=120.0)
    output = launch_log.read_text(errors="replace")
    elapsed = time.perf_counter() - t0
    children_after = resource.getrusage(resource.RUSAGE_CHILDREN)
    result: dict = {
        "returncode": proc.returncode,
        "elapsed_s": elapsed,
        "tree_cpu_s": (children_after.ru_utime - children_before.ru_utime)
        + (children_after.ru_stime - children_before.ru_stime),
        "command": " ".join(cmd),
        "agents_per_process": per_process,
        "load_during": loadavg(),  # at the end of the run: the 1-min figure covers its flight
    }
    metrics_path = out_dir / "run" / "metrics.json"
    if metrics_path.exists():
        result["metrics"] = json.loads(metrics_path.read_text())
    else:
        result["log_tail"] = output[-3000:]
    if memory:
        hwm = [m["VmHWM"] / 1024 for m in memory.values()]
        rss = [m["VmRSS"] / 1024 for m in memory.values()]
        result["memory_mb"] = {
            "processes": len(memory),
            "hwm_median": median(hwm),
            "hwm_max": max(hwm),
            "rss_median": median(rss),
            "rss_total": float(sum(rss)),
            "names": sorted(set(names.values())),
        }
        # CPU of the agent processes over their lifetime (start-up imports included): cores busy.
        cpu_s = sum(m["cpu_s"] for m in memory.values())
        span = max(m["last"] for m in memory.values()) - min(m["first"] for m in memory.values())
        result["agent_cpu"] = {"cpu_s": cpu_s, "span_s": span, "cores": cpu_s / span if span > 0 else math.nan}
    if observer is not None:
        if observer.poll() is None:
            observer.send_signal(signal.SIGINT)
        stop_group(observer, "observer", grace=30.0)
        if obs_file.exists():
            result["observed"] = json.loads(obs_file.read_text())
        else:
            result["observer_error"] = obs_log.read_text(errors="replace")[-2000:]
    return result


def write_generated(n: int, duration: float, directory: Path, name: str) -> Path:
    from formation_core.generators import large_scenario, to_yaml

    return to_yaml(large_scenario(n, duration=duration, jitter=1.0, seed=1, name=name), directory / f"{name}.yaml")


def run_key(n: int, per_process: int) -> str:
    """Results key of one ROS run: ``"20"`` (one process per agent) or ``"20/K10"``."""
    return str(n) if per_process == 1 else f"{n}/K{per_process}"


#: At most this many agent processes per run: 50 Python processes on 2 cores do not keep a
#: 10 Hz loop (the N = 50, K = 1 run of an earlier report never completed its flight), so
#: such runs are left out rather than spending minutes to fail.
MAX_AGENT_PROCESSES = 20


def runs_of(sizes: list[int], per_process: list[int]) -> list[tuple[int, int]]:
    """(N, K) of every run: each size with each K, skipping K >= N twice over (one process either
    way) and runs of more than MAX_AGENT_PROCESSES agent processes."""
    out = []
    for n in sizes:
        seen = set()
        for k in per_process:
            k_eff = min(k, n) if k > 1 else 1
            if k_eff not in seen and -(-n // k_eff) <= MAX_AGENT_PROCESSES:
                seen.add(k_eff)
                out.append((n, k_eff))
    return out


def bench_lockstep(
    sizes: list[int], duration: float, base_domain: int, workdir: Path, per_process: list[int] = (1,)
) -> dict:
    out = {}
    for k, (n, kp) in enumerate(runs_of(sizes, list(per_process))):
        path = write_generated(n, duration, workdir, f"lockstep{n}")
        log(f"lockstep N={n} K={kp}: formation launch ({duration:g} s simulated) ...")
        res = run_launch(
            path,
            workdir / f"lockstep{n}-K{kp}",
            base_domain + k,
            "lockstep",
            timeout=120 + 20 * duration * n / 7,
            per_process=kp,
        )
        res["agents"] = n
        m = res.get("metrics", {})
        if m.get("wall_time_s"):
            res["steps_per_s"] = m["steps"] / m["wall_time_s"]
            res["rtf"] = m["sim_time_s"] / m["wall_time_s"]
        log(f"lockstep N={n} K={kp}: {res.get('steps_per_s', math.nan):.1f} steps/s, memory {res.get('memory_mb')}")
        out[run_key(n, kp)] = res
    return out


def analyse_observed(obs: dict, n: int, dt_s: float, skip_s: float = 2.0) -> dict:
    """Deadline misses and state-to-command latency from the observer's receive times.

    The window is the flight: from ``skip_s`` after the last agent's first step (its state's
    step counter leaves 0) to 0.5 s before the first agent's last step.
    """
    state_raw = {int(k): np.asarray(v, dtype=float).reshape(-1, 2) for k, v in obs["state"].items()}
    state = {k: v[:, 0] for k, v in state_raw.items()}
    cmd = {int(k): np.asarray(v) for k, v in obs["cmd"].items()}
    first, last, idle = [], [], []
    for k, v in state_raw.items():
        stepping = np.flatnonzero(v[:, 1] >= 1)
        if stepping.size == 0:
            idle.append(k)
            continue
        first.append(v[stepping[0], 0])
        moved = np.flatnonzero(np.diff(v[:, 1]) > 0)
        last.append(v[moved[-1] + 1, 0] if moved.size else v[stepping[0], 0])
    if not first:
        return {"error": "no agent ever stepped"}
    for k in idle:  # agents that never stepped (never got the plan, or starved): left out, counted
        cmd.pop(k, None)
    t_start = max(first) + skip_s
    t_end = min(last) - 0.5
    if t_end <= t_start:
        return {"error": f"flight window too short ({t_end - t_start:.2f} s)"}
    intervals, ages, freshest = [], [], []
    for i, times in cmd.items():
        sel = times[(times >= t_start) & (times <= t_end)]
        intervals.extend(np.diff(sel).tolist())
        for t in sel:
            per = []
            for j, st in state.items():
                if j == i or st.size == 0:
                    continue
                pos = np.searchsorted(st, t, side="right") - 1
                if pos >= 0:
                    per.append(t - st[pos])
            if per:
                ages.extend(per)
                freshest.append(min(per))
    intervals_a = np.asarray(intervals)
    misses = int(np.count_nonzero(intervals_a > 1.5 * dt_s))
    return {
        "window_s": float(t_end - t_start),
        "commands": int(intervals_a.size + len(cmd)),
        "interval_median_ms": 1e3 * median(intervals_a),
        "interval_p99_ms": 1e3 * percentile(intervals_a, 99),
        "interval_max_ms": 1e3 * float(intervals_a.max()) if intervals_a.size else math.nan,
        "misses": misses,
        "miss_pct": 100.0 * misses / max(intervals_a.size, 1),
        "age_median_ms": 1e3 * median(ages),
        "age_p99_ms": 1e3 * percentile(ages, 99),
        "freshest_median_ms": 1e3 * median(freshest),
        "freshest_p99_ms": 1e3 * percentile(freshest, 99),
        "agents_never_stepped": len(idle),
    }


def bench_realtime(
    sizes: list[int], duration: float, base_domain: int, workdir: Path, per_process: list[int] = (1,)
) -> dict:
    out = {}
    for k, (n, kp) in enumerate(runs_of(sizes, list(per_process))):
        path = write_generated(n, duration, workdir, f"realtime{n}")
        log(f"realtime N={n} K={kp}: formation launch --mode realtime ({duration:g} s) with an observer ...")
        res = run_launch(
            path,
            workdir / f"realtime{n}-K{kp}",
            base_domain + k,
            "realtime",
            timeout=duration * 3 + 60 + 3 * n,
            observe=n,
            observe_s=duration * 3 + 120 + 3 * n,
            per_process=kp,
        )
        res["agents"] = n
        if "observed" in res:
            res["analysis"] = analyse_observed(res.pop("observed"), n, 0.1)
        log(f"realtime N={n} K={kp}: {res.get('analysis')} (load {res['load_during']})")
        out[run_key(n, kp)] = res
    return out


def observe_main(n: int, domain: int, out_file: Path, seconds: float) -> int:
    """Subscriber process: receive times of every /uav<i>/state and /uav<i>/cmd_accel message."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    from formation_msgs.msg import AccelCommand, AgentState
    from formation_ros import names

    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=50,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )
    rclpy.init(domain_id=domain)
    node = rclpy.create_node("benchmark_observer")
    rec: dict[str, dict[int, list[float]]] = {"state": {}, "cmd": {}}
    for i in range(1, n + 1):
        rec["state"][i], rec["cmd"][i] = [], []
        node.create_subscription(
            AgentState, names.agent_state(i), lambda m, i=i: rec["state"][i].append((time.monotonic(), m.step)), qos
        )
        node.create_subscription(
            AccelCommand, names.agent_command(i), lambda _m, i=i: rec["cmd"][i].append(time.monotonic()), qos
        )
    # One executor holding the node: its spin_once runs every callback one wait found ready.
    # rclpy.spin_once(node) would add and remove the node each call and rebuild the wait set of
    # all 2 N subscriptions per message: 1000 rebuilds a second at N = 50, an observer that then
    # lags and stretches the very intervals it measures.
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stop = time.monotonic() + seconds
    try:
        while rclpy.ok() and time.monotonic() < stop:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    out_file.write_text(json.dumps(rec))
    sys.stderr.flush()
    os._exit(0)  # do not wait for the DDS teardown of 2 N subscriptions (it can hang on a loaded machine)


# --------------------------------------------------------------------------- 5. seed sweep

SWEEP_ARGS = ("sweep", "scenarios/phase3.yaml", "--seeds", "100", "--method", "both", "--jobs", "2")


def bench_sweep(repeats: int, work: Path) -> dict:
    """Wall and CPU time (children) of the whole ``formation sweep`` command, median over ``repeats``.

    One untimed one-seed sweep first: after a change to formation_core.kernels numba compiles
    the kernels once (10-30 s) and caches them; the timed runs load them from the cache.
    """
    import resource

    walls, cpus, loads = [], [], []
    warm = [*formation_cmd(), *SWEEP_ARGS[:2], "--seeds", "1", "--jobs", "1", "--no-figures", "--quiet"]
    subprocess.run([*warm, "--out", str(work / "sweep-warm")], cwd=ROOT, capture_output=True, check=False)
    for k in range(repeats):
        out = work / f"sweep{k}"
        cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        done = subprocess.run(
            [*formation_cmd(), *SWEEP_ARGS, "--out", str(out), "--quiet"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=False,
        )
        wall = time.perf_counter() - t0
        cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        if done.returncode != 0:
            log(f"sweep failed ({done.returncode}): {done.stderr.strip()[-500:]}")
            return {"error": done.stderr.strip()[-500:]}
        walls.append(wall)
        cpus.append((cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime))
        loads.append(loadavg())
        log(f"sweep phase3 x 100 seeds x 2 methods: {wall:.1f} s wall, {cpus[-1]:.1f} s CPU")
    summary = json.loads((work / "sweep0" / "summary.json").read_text())
    return {
        "command": "formation " + " ".join(SWEEP_ARGS),
        "runs": sum(m["runs"] for m in summary["methods"].values()),
        "wall_s": median(walls),
        "wall_all_s": walls,
        "cpu_s": median(cpus),
        "load_during": loads[-1] if loads else [],
    }


# --------------------------------------------------------------------------- report


def fmt(x, digits=2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:,.{digits}f}"


def header(*cols: str) -> str:
    """A markdown table header row and its separator."""
    return "| " + " | ".join(cols) + " |\n" + "|---" * len(cols) + "|"


def row(*cells) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def load_1min(entry: dict) -> str:
    """The 1-minute load average a ROS run recorded at its end ("-" for older results)."""
    load = entry.get("load_during") or []
    return fmt(load[0], 1) if load else "-"


def verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("**met**" if ok else "**not met**")


def write_report(res: dict, path: Path, argv: list[str]) -> None:
    m = res["machine"]
    lines = []
    add = lines.append
    cmd = "python benchmarks/run.py" + (" --quick" if res["quick"] else "")
    add("# Benchmarks")
    add("")
    add(f"Generated by `{cmd}` (`{' '.join(argv) or 'no arguments'}`) on {m['date']}; do not edit by hand,")
    add("re-run the command. Raw numbers: `benchmarks/results/latest.json`. Every timing is a median; the")
    add("machine is shared (other jobs run concurrently), so CPU time (`time.process_time`) is given next to")
    add("wall time, and the load average is recorded.")
    add("")
    add("## How to run")
    add("")
    add("```sh")
    add("cd formation-swarm && source ros2_ws/activate.sh   # the root of your clone")
    add("python benchmarks/run.py --quick      # about 3 minutes: 3 repeats, 10 steps per size, N <= 20 for ROS")
    add("python benchmarks/run.py              # full: 7 repeats, 40 steps per size, real time also at N = 50")
    add("python benchmarks/run.py --sections batch,scaling   # only some (batch, scaling, lockstep, realtime, sweep)")
    add("python benchmarks/run.py --sections realtime --realtime-sizes 50 --agents-per-process 25,50 --domain 150")
    add("python benchmarks/run.py --sections view       # the Foxglove view's cost (not in the default run)")
    add("python benchmarks/run.py --sections jsbsim   # JSBSim: batch RTF, launch vs point-mass (domains 230-231)")
    add("python benchmarks/run.py --sections replicas # --replicas 2 against 1 in real time, CPU (domains 225-226)")
    add("```")
    add("")
    add("It rewrites this file, `docs/benchmarks_scaling.png` and `benchmarks/results/latest.json`. The ROS")
    add("sections start `formation launch` on ROS domains 180+ (`--domain` moves them) with loopback-only")
    add("discovery, so they do not disturb other runs on the machine. No unit test asserts a timing: the")
    add("targets below live in this report only.")
    add("")
    add("## Machine")
    add("")
    add("| | |")
    add("|---|---|")
    add(f"| CPU | {m['cpu']} |")
    add(f"| cores | {m['cores']} |")
    add(f"| memory | {m['memory_gb']} GB |")
    add(f"| kernel | {m['kernel']} |")
    add(f"| Python / numpy / scipy | {m['python']} / {m['numpy']} / {m['scipy']} |")
    add(f"| ROS 2 | {m['ros_distro']}, {m['rmw']} |")
    add(f"| commit | {m['commit']} |")
    add(f"| load average (1, 5, 15 min) before / after | {res['load_before']} / {res['load_after']} |")
    add(f"| total benchmark time | {res['elapsed_s']:.0f} s |")
    for name, when in res.get("kept", {}).items():
        add(f"| section `{name}` | not re-run: kept from the run of {when['date']} (commit {when['commit']}) |")
    add("")
    targets = []
    if "batch" in res:
        b = res["batch"]
        backend = next(iter(b.values()), {}).get("backend", "numpy")
        add("## 1. Batch simulator, shipped scenarios")
        add("")
        add(f"Command: `{cmd}` (section `batch`); each scenario is flown {res['repeats']} times per method and")
        add("backend, all interleaved, after one warm-up flight; wall = the whole `simulate()` call (planning")
        add("included), loop = the stepping loop only (`record.meta['wall_time_s']`); RTF = simulated time /")
        add(f"wall time. The main columns are the default backend (`{backend}`, formation_core.kernels), the")
        add('last three the numpy reference (`simulate(..., backend="numpy")`); both fly the same records')
        add('(docs/algorithm.md, "Batch simulator backends").')
        first = res.get("batch_first_call_s")
        if first is not None:
            add(
                f"First compiled call of the run (numba's cache load; on a fresh clone the compilation): {first:.2f} s."
            )
        add("")
        add(
            header(
                "scenario",
                "N",
                "steps",
                "proposed wall [s]",
                "affine wall [s]",
                "proposed / affine (wall)",
                "(CPU)",
                "RTF proposed",
                "RTF affine",
                "numpy: RTF proposed",
                "numpy: RTF affine",
                "numpy: proposed / affine",
            )
        )
        for name, e in b.items():
            ref = e.get("numpy", {})
            add(
                f"| {name} | {e['agents']} | {e['steps']} | {fmt(e['proposed']['wall_s'], 4)} | "
                f"{fmt(e['affine']['wall_s'], 4)} | {fmt(e['ratio_wall'])} | {fmt(e['ratio_cpu'])} | "
                f"{fmt(e['proposed']['rtf'], 0)} | {fmt(e['affine']['rtf'], 0)} | "
                f"{fmt(ref.get('proposed', {}).get('rtf'), 0)} | {fmt(ref.get('affine', {}).get('rtf'), 0)} | "
                f"{fmt(ref.get('ratio_wall'))} |"
            )
        add(
            f"| paper, Table 1 (MATLAB R2020a) | 7 | - | {PAPER_PROPOSED_S:.0f} | {PAPER_AFFINE_S:.0f} | "
            f"{PAPER_PROPOSED_S / PAPER_AFFINE_S:.2f} | - | - | - | - | - | - |"
        )
        add("")
        if "phase3" in b:
            p3 = b["phase3"]
            targets.append(
                (
                    "phase3.yaml batch >= 1000x faster than real time",
                    f"RTF {p3['proposed']['rtf']:.0f} (proposed), {p3['affine']['rtf']:.0f} (affine), "
                    f"backend {p3.get('backend', 'numpy')}",
                    min(p3["proposed"]["rtf"], p3["affine"]["rtf"]) >= 1000,
                )
            )
            targets.append(
                (
                    "phase3.yaml proposed <= 3x affine, same run",
                    f"{p3['ratio_wall']:.2f} (wall), {p3['ratio_cpu']:.2f} (CPU)",
                    p3["ratio_wall"] <= 3.0,
                )
            )
    if "scaling" in res:
        s = res["scaling"]
        add("## 2. Batch step cost vs swarm size")
        add("")
        add(f"Command: `{cmd}` (section `scaling`). Scenario: `formation_core.generators.large_scenario(N, jitter=1,")
        add("seed=1)`: a grid at 10 m spacing translating at 30 m/s with obstacles on its flanks, stress built")
        add("directly (no SDP) and passed as `simulate(..., stress=)`. Per-step times from the `progress` callback,")
        add(f"median over the steps after {s['warmup_steps']} warm-up steps. *Neighbours* = mean number of agents")
        add("within the sensing range (60 m) at t = 0: the pair terms of the proposed law cost O(N x neighbours).")
        add("CPU time counts every thread of the process: up to N = 256 the stress products are dense BLAS")
        add("calls, which OpenBLAS may spread over both cores (CPU > wall); above, they are CSR products.")
        add("")
        add("![step cost vs N](benchmarks_scaling.png)")
        add("")
        add(
            header(
                "N",
                "neighbours",
                "steps timed",
                "proposed wall [ms/step]",
                "proposed CPU",
                "affine wall",
                "affine CPU",
                "load + plan [s]",
            )
        )
        for n in s["sizes"]:
            e = s["runs"][str(n)]
            pr, af = e.get("proposed", {}), e.get("affine", {})
            add(
                row(
                    n,
                    f"{e['neighbours']:.0f}",
                    e["steps"],
                    fmt(pr.get("step_wall_ms")),
                    fmt(pr.get("step_cpu_ms")),
                    fmt(af.get("step_wall_ms")),
                    fmt(af.get("step_cpu_ms")),
                    fmt(e["load_s"] + pr.get("plan_s", 0.0)),
                )
            )
        add("")
        exp = s.get("exponent", {})
        add(
            "Least-squares growth exponent of the step time on log-log axes, N = 200 ... 5000: "
            + ", ".join(f"{meth} {fmt(v.get('wall'))} (wall) / {fmt(v.get('cpu'))} (CPU)" for meth, v in exp.items())
            + "."
        )
        add("")
        if "1000" in s["runs"] and "proposed" in s["runs"]["1000"]:
            e = s["runs"]["1000"]["proposed"]
            targets.append(
                (
                    "N = 1000: <= 50 ms per step",
                    f"{e['step_wall_ms']:.1f} ms wall, {e['step_cpu_ms']:.1f} ms CPU",
                    e["step_wall_ms"] <= 50.0,
                )
            )
        if "proposed" in exp:
            targets.append(
                (
                    "growth exponent < 1.3 (N = 200 ... 5000)",
                    f"{exp['proposed']['wall']:.2f} (wall), {exp['proposed']['cpu']:.2f} (CPU)",
                    exp["proposed"]["wall"] < 1.3,
                )
            )
    if "kernels" in res:
        lines.extend(kernel_scaling.report_lines(res["kernels"], cmd))
        targets += kernel_scaling.targets(res["kernels"])
    if "lockstep" in res:
        add("## 3. Distributed lockstep throughput and memory")
        add("")
        add(f"Command: `{cmd}` (section `lockstep`), which runs, per N, `formation launch <generated.yaml>")
        add("--mode lockstep --no-figures --domain D` on a `large_scenario(N)` written to a temporary YAML (the")
        add("planner computes its own stress from the file). K = `--agents-per-process`: K = 1 is one OS")
        add("process per agent; K > 1 runs ceil(N / K) `agent_node.host` processes of K agents each (one")
        add("executor, inputs subscribed once per process, docs/architecture.md); planner, virtual leader and")
        add("obstacle server come on top. Steps/s = `steps / wall_time_s` of the run's `metrics.json`. Memory:")
        add("VmHWM (peak) and VmRSS (last sample) of every agent process of the run, from `/proc/<pid>/status`,")
        add("sampled every 0.5 s. Load: 1-minute load average at the end of the run.")
        add("")
        add(
            header(
                "N",
                "K",
                "processes",
                "steps",
                "wall [s]",
                "steps/s",
                "RTF",
                "agent process VmHWM median / max [MB]",
                "agents' VmRSS total [MB]",
                "load",
                "launch total [s]",
            )
        )
        for key, e in res["lockstep"].items():
            mt, mem = e.get("metrics", {}), e.get("memory_mb", {})
            add(
                f"| {e.get('agents', key)} | {e.get('agents_per_process', 1)} | {mt.get('processes', '-')} | "
                f"{mt.get('steps', '-')} | {fmt(mt.get('wall_time_s'))} | "
                f"{fmt(e.get('steps_per_s'), 1)} | {fmt(e.get('rtf'), 1)} | {fmt(mem.get('hwm_median'), 0)} / "
                f"{fmt(mem.get('hwm_max'), 0)} | {fmt(mem.get('rss_total'), 0)} | {load_1min(e)} | "
                f"{fmt(e['elapsed_s'], 0)} |"
            )
        add("")
    if "realtime" in res:
        add("## 4. Real-time mode: deadline misses and state-to-command latency (10 Hz)")
        add("")
        add(f"Command: `{cmd}` (section `realtime`): `formation launch <generated.yaml> --mode realtime --domain D`")
        add("with a separate subscriber process (`benchmarks/run.py --observe N --domain D`) on the same domain,")
        add("reliable/volatile QoS, recording the receive time (monotonic clock) of every `/uav<i>/state` and")
        add("`/uav<i>/cmd_accel` message. The first 2 s after the last agent's first command and the last 0.5 s")
        add("are dropped. *Interval*: time between consecutive commands of one agent (nominal 100 ms); a")
        add("*miss* is an interval > 1.5 dt = 150 ms. *Information age*: for each command of agent i and each")
        add("other agent j, receive time of the command minus receive time of j's newest state before it - the")
        add("age of the neighbour data the command could at best have used (an upper bound of the true")
        add("state-to-command latency by the observer's own delivery delay, which it cannot separate);")
        add("*freshest* is the youngest neighbour state per command. Agents tick unsynchronised, so ages are")
        add("spread over one period even with zero processing delay: median ~ dt/2 is the ideal.")
        add("")
        add("K = `--agents-per-process` (K > 1: the K agents of a process tick from one timer and are stepped")
        add("together; each process also publishes its agents' states of a tick as one `/formation/agent_states`")
        add("message, which the planner, the virtual leader, the obstacle server and the launcher's monitor read")
        add("instead of the N state topics). The observer spins one executor holding its node, so one wait")
        add("runs every callback found ready (not one wait-set rebuild per message). Runs of more than")
        add(f"{MAX_AGENT_PROCESSES} agent processes (N = 50 with K = 1) are not run: 50 Python processes on 2 cores")
        add("do not keep a 10 Hz loop (such a run never completed its flight in an earlier report).")
        add("Memory: VmHWM of each agent process. Agents' CPU: user + system time of all agent processes over")
        add("their lifetime (start-up included) divided by that lifetime, in cores. Load: 1-minute load average")
        add("at the end of the run (other jobs on the machine take CPU from the swarm).")
        add("")
        add(
            header(
                "N",
                "K",
                "window [s]",
                "commands",
                "interval median / p99 / max [ms]",
                "misses",
                "information age median / p99 [ms]",
                "freshest median / p99 [ms]",
                "agent process VmHWM median [MB]",
                "agents' CPU [cores]",
                "load",
            )
        )
        for key, e in res["realtime"].items():
            n, kp = e.get("agents", key), e.get("agents_per_process", 1)
            a = e.get("analysis")
            if not a or "error" in a:
                why = (a or {}).get("error") or e.get("observer_error", "")[-200:] or "no observation"
                if e.get("returncode"):
                    why += f"; formation launch exited with status {e['returncode']} after {e['elapsed_s']:.0f} s"
                    why += " without completing the flight"
                add(f"| {n} | {kp} | failed: {why} | | | | | | | | {load_1min(e)} |")
                continue
            add(
                row(
                    n,
                    kp,
                    fmt(a["window_s"], 1),
                    a["commands"],
                    " / ".join(fmt(a[k], 0) for k in ("interval_median_ms", "interval_p99_ms", "interval_max_ms")),
                    f"{a['misses']} ({fmt(a['miss_pct'], 1)} %)",
                    f"{fmt(a['age_median_ms'], 0)} / {fmt(a['age_p99_ms'], 0)}",
                    f"{fmt(a['freshest_median_ms'], 1)} / {fmt(a['freshest_p99_ms'], 1)}",
                    fmt(e.get("memory_mb", {}).get("hwm_median"), 0),
                    fmt(e.get("agent_cpu", {}).get("cores")),
                    load_1min(e),
                )
            )
        add("")
        at50 = [e for e in res["realtime"].values() if e.get("agents", 0) == 50 and "miss_pct" in e.get("analysis", {})]
        if at50:
            best = min(at50, key=lambda e: e["analysis"]["miss_pct"])
            targets.append(
                (
                    "real time, 10 Hz, N = 50: < 1 % deadline misses",
                    f"{best['analysis']['miss_pct']:.2f} % (K = {best.get('agents_per_process', 1)})",
                    best["analysis"]["miss_pct"] < 1.0,
                )
            )
    if "sweep" in res and "wall_s" in res["sweep"]:
        sw = res["sweep"]
        add("## 5. Seed sweep")
        add("")
        add(f"Command: `{cmd} --sections sweep`, which times `{sw['command']}` as a whole (Python start-up,")
        add("the kernel load, 200 flights on two local worker processes, runs.csv, summary.json, the figures")
        add(f"and the worst runs re-flown), median of {len(sw['wall_all_s'])} run(s), after an untimed one-seed")
        add("sweep (numba's kernel cache is then loaded, not compiled, by the timed runs).")
        add("")
        add(header("flights", "wall [s]", "wall, every run [s]", "CPU (all processes) [s]", "load (1 min)"))
        add(
            row(
                sw["runs"],
                fmt(sw["wall_s"], 1),
                ", ".join(fmt(w, 1) for w in sw["wall_all_s"]),
                fmt(sw["cpu_s"], 1),
                load_1min(sw),
            )
        )
        add("")
        add("The flights take CPU time, not wall time: with two cores to itself the command needs about its CPU")
        add("time / 2 plus its serial start-up; the wall time above is what it got on the machine as loaded then.")
        add("")
        targets.append(
            (
                "formation sweep phase3, 100 seeds, both methods, --jobs 2: < 60 s wall",
                f"{sw['wall_s']:.1f} s wall ({sw['cpu_s']:.1f} s CPU, load {load_1min(sw)})",
                sw["wall_s"] < 60.0,
            )
        )
    if "view" in res:
        from view_cost import report_view

        view_lines, view_targets = report_view(res["view"], fmt)
        lines += view_lines
        targets += view_targets
    if "jsbsim" in res:
        from jsbsim_cost import report_jsbsim

        jsbsim_lines, jsbsim_targets = report_jsbsim(res["jsbsim"], fmt)
        lines += jsbsim_lines
        targets += jsbsim_targets
    if "auth" in res:
        targets += auth_cost.targets(res["auth"])
    if "executor" in res:
        targets += executor_cost.targets(res["executor"])
    if "replicas" in res:
        targets += replica_cost.targets(res["replicas"])
    if "budget" in res:
        targets += lockstep_budget.targets(res["budget"])
    add("## Targets")
    add("")
    add("| target | measured | |")
    add("|---|---|---|")
    for name, value, ok in targets:
        add(f"| {name} | {value} | {verdict(ok)} |")
    add("")
    if "auth" in res:
        lines.extend(auth_cost.report_lines(res["auth"]))
    if "executor" in res:
        lines.extend(executor_cost.report_lines(res["executor"]))
    if "replicas" in res:
        lines.extend(replica_cost.report_lines(res["replicas"]))
    if "budget" in res:
        lines.extend(lockstep_budget.report_lines(res["budget"]))
    add("## Other commands")
    add("")
    add("* `python benchmarks/check_identical.py --save before.npz` on the old code, then `--check before.npz`")
    add("  on the new: every shipped scenario (both methods) and a generated 200-agent run must give bitwise")
    add("  identical trajectories and metrics (tolerance 1e-12) - run it after any optimisation of the core.")
    add("* `python -m cProfile -s tottime benchmarks/profile_step.py 1000 20` profiles a generated N = 1000 run.")
    add("")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


# --------------------------------------------------------------------------- main

#: ``--agents-per-process`` of the ROS sections: one process per agent, 10 agents per process, and
#: all agents in one process (K >= N runs once, as K = N).
DEFAULT_PER_PROCESS = [1, 25, 50]


def int_list(text: str) -> list[int]:
    """``"1,10"`` -> ``[1, 10]`` (positive integers)."""
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers like 1,10, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


SECTIONS = (
    "batch",
    "scaling",
    "kernels",
    "lockstep",
    "realtime",
    "sweep",
    "view",
    "auth",
    "jsbsim",
    "replicas",
    "executor",
    "budget",
)


def keep_sections(res: dict, ran: set[str], previous: Path) -> None:
    """Carry the sections not run this time over from the previous results file, marked as such
    (``res["kept"]``: section -> date and commit of the run that measured it)."""
    try:
        prev = json.loads(previous.read_text())
    except (OSError, ValueError):
        return
    for name in SECTIONS:
        if name not in ran and name in prev:
            res[name] = prev[name]
            if name == "batch" and "batch_first_call_s" in prev:
                res["batch_first_call_s"] = prev["batch_first_call_s"]
            m = prev.get("kept", {}).get(name) or prev.get("machine", {})
            res.setdefault("kept", {})[name] = {"date": m.get("date", "?"), "commit": m.get("commit", "?")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, steps and agents (about 3 minutes)")
    ap.add_argument(
        "--sections",
        default="batch,scaling,kernels,lockstep,realtime,sweep,auth,jsbsim,replicas,executor",
        help=f"comma-separated subset of {','.join(SECTIONS)} (default: all but view)",
    )
    ap.add_argument("--out", type=Path, default=DOCS / "benchmarks.md", help="report to write")
    ap.add_argument("--domain", type=int, default=None, help="first ROS_DOMAIN_ID of the ROS runs (default 180)")
    ap.add_argument("--from-json", type=Path, default=None, help="only re-render the report from saved results")
    ap.add_argument("--results", type=Path, default=RESULTS / "latest.json", help="raw results file to write (JSON)")
    ap.add_argument(
        "--agents-per-process",
        type=int_list,
        default=DEFAULT_PER_PROCESS,
        metavar="K[,K...]",
        help="lockstep and realtime: run each N with each K (formation launch --agents-per-process; "
        f"default {','.join(map(str, DEFAULT_PER_PROCESS))})",
    )
    ap.add_argument("--lockstep-sizes", type=int_list, default=None, metavar="N[,N...]", help="default 7,20")
    ap.add_argument(
        "--realtime-sizes", type=int_list, default=None, metavar="N[,N...]", help="default 7,20,50 (--quick: 7,20)"
    )
    # internal: the observer subprocess of the real-time section
    ap.add_argument("--observe", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--observe-out", type=Path, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--observe-seconds", type=float, default=300.0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.observe:
        return observe_main(args.observe, args.domain, args.observe_out, args.observe_seconds)

    if args.from_json:
        res = json.loads(args.from_json.read_text())
        write_report(res, args.out, res.get("argv", []))
        log(f"wrote {args.out} from {args.from_json}")
        return 0
    sections = {s.strip() for s in args.sections.split(",") if s.strip()}
    quick = args.quick
    t_start = time.perf_counter()
    res: dict = {"quick": quick, "machine": machine(), "load_before": loadavg(), "repeats": 3 if quick else 7}
    log(f"machine: {res['machine']}")
    if "batch" in sections:
        res["batch"], res["batch_first_call_s"] = bench_batch(res["repeats"])
    if "scaling" in sections:
        sizes = [7, 50, 200, 1000, 5000]
        steps = {n: (10 if quick else 40) for n in sizes}
        steps[5000] = 6 if quick else 20
        res["scaling"] = bench_scaling(sizes, steps, warmup=2, methods=("proposed", "affine"))
        plot_scaling(res["scaling"], DOCS / "benchmarks_scaling.png")
    if "kernels" in sections:
        res["kernels"] = kernel_scaling.bench(log=log)
    base = args.domain if args.domain is not None else 180
    with tempfile.TemporaryDirectory(prefix="formation-bench-") as tmp:
        work = Path(tmp)
        per_process = args.agents_per_process
        if "lockstep" in sections:
            sizes = args.lockstep_sizes or [7, 20]
            res["lockstep"] = bench_lockstep(sizes, 5.0 if quick else 15.0, base, work, per_process)
        if "realtime" in sections:
            sizes = args.realtime_sizes or ([7, 20] if quick else [7, 20, 50])
            res["realtime"] = bench_realtime(sizes, 8.0 if quick else 20.0, base + 10, work, per_process)
        if "sweep" in sections:
            res["sweep"] = bench_sweep(1 if quick else 3, work)
        if "view" in sections:
            from view_cost import bench_view

            res["view"] = bench_view(formation_cmd(), ros_env, 20.0, base + 30, work, proc_cpu, loadavg)
            log(f"view: {res['view']}")
        if "jsbsim" in sections:
            from jsbsim_cost import bench_jsbsim

            res["jsbsim"] = bench_jsbsim(formation_cmd(), run_launch, loadavg, base + 50, work, quick, log)
        if "auth" in sections:
            res["auth"] = {"messages": auth_cost.bench_messages(500 if quick else 2000)}
            res["auth"]["flights"] = auth_cost.bench_flights(
                run_launch, write_generated, base + 40, work, 5.0 if quick else 10.0
            )
        if "executor" in sections:
            res["executor"] = executor_cost.bench_flights(
                run_launch, ROOT / "scenarios" / "phase3.yaml", base + 20, work, 1 if quick else 2, log
            )
        if "budget" in sections:
            res["budget"] = lockstep_budget.bench(base + 60, 1 if quick else 2, log)
        if "replicas" in sections:
            res["replicas"] = replica_cost.bench_replicas(
                run_launch, write_generated, base + 45, work, 8.0 if quick else 20.0
            )
    res["load_after"] = loadavg()
    keep_sections(res, sections, args.results)
    res["argv"] = sys.argv[1:] if argv is None else argv
    res["elapsed_s"] = time.perf_counter() - t_start
    args.results.parent.mkdir(parents=True, exist_ok=True)
    args.results.write_text(json.dumps(res, indent=1, default=float) + "\n")
    write_report(res, args.out, sys.argv[1:] if argv is None else argv)
    log(f"wrote {args.out} and {args.results} in {res['elapsed_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
