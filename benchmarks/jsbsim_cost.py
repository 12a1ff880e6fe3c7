"""Cost of flying JSBSim: section ``jsbsim`` of ``python benchmarks/run.py`` (docs/benchmarks.md).

Two measurements, both of the c172x obstacle pass (scenarios/c172x_obstacles.yaml, 7 aircraft):

1. **batch**: ``formation simulate scenarios/c172x_obstacles.yaml --plant jsbsim`` (the whole
   lockstep MAVLink chain in one process, mavlink_bridge.batch.simulate_plant: JSBSim at 100 Hz
   behind its autopilot, 5 bridge substeps per 0.1 s agent step, every MAVLink frame encoded and
   decoded) as a subprocess; its real-time factor is the simulated time over the flight's wall
   time (``metrics.json`` ``wall_time_s``: the step loop, start-up and trims excluded) and over
   the command's CPU time (everything, Python start-up included). The same command with
   ``--plant point-mass --airframe scenarios/airframes/c172x.yaml`` (eqs. 1-2 with the c172x's
   identified airframe) is the reference.
2. **launch**: ``formation launch SCENARIO --plant mavlink --fdm jsbsim`` (12 processes,
   lockstep) and the same launch with ``--fdm point-mass --airframe scenarios/airframes/c172x.yaml``,
   on the scenario cut to ``duration`` seconds, alternating (point-mass first), ``repeats`` each;
   the ratio of the median flight wall times (launch ``metrics.json`` ``wall_time_s``: from the
   clock start to the last step) is the target (<= 2); the whole command's wall time (process
   start-up, discovery and shutdown included) and the CPU of all its processes are reported too.

The machine is shared: every run records the load average at its end.
"""

from __future__ import annotations

import json
import math
import resource
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "c172x_obstacles.yaml"
C172X_AIRFRAME = ROOT / "scenarios" / "airframes" / "c172x.yaml"
PLANTS: dict[str, list[str]] = {
    "point-mass": ["--fdm", "point-mass", "--airframe", str(C172X_AIRFRAME)],
    "jsbsim": ["--fdm", "jsbsim", "--aircraft", "c172x"],
}
"""The two vehicles of the comparison: ``formation launch --plant mavlink`` options."""
RATIO_TARGET = 2.0


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else math.nan


def bench_batch(formation_cmd: list[str], workdir: Path, loadavg: Callable[[], list[float]]) -> dict:
    """``formation simulate SCENARIO --plant jsbsim`` and ``--plant point-mass`` (c172x airframe), once each."""
    out: dict = {}
    for name, options in (
        ("point-mass", ["--plant", "point-mass", "--airframe", str(C172X_AIRFRAME)]),
        ("jsbsim", ["--plant", "jsbsim", "--aircraft", "c172x"]),
    ):
        run_dir = workdir / f"jsbsim-batch-{name}"
        cmd = [*formation_cmd, "simulate", str(SCENARIO), *options, "--no-figures", "--quiet", "--out", str(run_dir)]
        cpu0, t0 = _children_cpu(), time.perf_counter()
        done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
        wall, cpu = time.perf_counter() - t0, _children_cpu() - cpu0
        entry: dict = {
            "command": "formation " + " ".join(cmd[len(formation_cmd) :]).replace(str(ROOT) + "/", ""),
            "returncode": done.returncode,
            "command_wall_s": wall,
            "cpu_s": cpu,
            "load_during": loadavg(),
        }
        if done.returncode == 0:
            m = json.loads((run_dir / "metrics.json").read_text())
            entry.update(
                sim_time_s=m["sim_time_s"],
                flight_wall_s=m["wall_time_s"],
                rtf_wall=m["sim_time_s"] / m["wall_time_s"],
                rtf_cpu=m["sim_time_s"] / cpu if cpu > 0 else math.nan,
                track_accuracy_pct=m["track_accuracy_pct"],
                collisions=m["collisions"],
            )
        else:
            entry["error"] = done.stderr.strip()[-1000:]
        out[name] = entry
    return out


def short_scenario(workdir: Path, duration: float) -> Path:
    """scenarios/c172x_obstacles.yaml cut to ``duration`` s (its name kept: the bridges' airframe is the c172x's)."""
    data = yaml.safe_load(SCENARIO.read_text())
    data["duration"] = float(duration)
    path = workdir / "c172x_obstacles_bench.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def bench_launch(run_launch, base_domain: int, workdir: Path, duration: float, repeats: int) -> dict:
    """The 7-aircraft lockstep launch through JSBSim and on the point-mass vehicle, alternating."""
    path = short_scenario(workdir, duration)
    runs: dict[str, list[dict]] = {name: [] for name in PLANTS}
    k = 0
    for rep in range(repeats):
        for name, options in PLANTS.items():
            cpu0 = _children_cpu()
            res = run_launch(
                path,
                workdir / f"jsbsim-launch-{name}-{rep}",
                base_domain + k % 2,
                "lockstep",
                timeout=300.0 + 30.0 * duration,
                extra=["--plant", "mavlink", *options],
            )
            k += 1
            m = res.get("metrics", {})
            entry = {
                "returncode": res.get("returncode"),
                "command_wall_s": res.get("elapsed_s"),
                "cpu_s": _children_cpu() - cpu0,
                "load_during": res.get("load_during"),
                "processes": m.get("processes"),
            }
            if m.get("wall_time_s"):
                entry.update(
                    flight_wall_s=m["wall_time_s"],
                    steps=m["steps"],
                    sim_time_s=m["sim_time_s"],
                    track_accuracy_pct=m.get("track_accuracy_pct"),
                    collisions=m.get("collisions"),
                )
            else:
                entry["log_tail"] = res.get("log_tail", "")[-1500:]
            runs[name].append(entry)
    out: dict = {"duration_s": float(duration), "repeats": repeats, "runs": runs}
    flight = {n: _median([r["flight_wall_s"] for r in rs if "flight_wall_s" in r]) for n, rs in runs.items()}
    command = {n: _median([r["command_wall_s"] for r in rs if r.get("command_wall_s")]) for n, rs in runs.items()}
    cpu = {n: _median([r["cpu_s"] for r in rs]) for n, rs in runs.items()}
    out["flight_wall_s"], out["command_wall_s"], out["cpu_s"] = flight, command, cpu
    out["ratio_flight_wall"] = flight["jsbsim"] / flight["point-mass"]
    out["ratio_command_wall"] = command["jsbsim"] / command["point-mass"]
    out["ratio_cpu"] = cpu["jsbsim"] / cpu["point-mass"]
    return out


def bench_jsbsim(
    formation_cmd: list[str], run_launch, loadavg, base_domain: int, workdir: Path, quick: bool, log
) -> dict:
    """Both measurements (``quick``: the launches cut to 5 s, once each; else 20 s, twice each)."""
    log("jsbsim: batch formation simulate --plant jsbsim / point-mass on c172x_obstacles ...")
    res: dict = {"batch": bench_batch(formation_cmd, workdir, loadavg)}
    log(f"jsbsim batch: {json.dumps({k: v.get('rtf_wall') for k, v in res['batch'].items()})}")
    log("jsbsim: 7-aircraft lockstep launches through JSBSim and on the point-mass vehicle ...")
    res["launch"] = bench_launch(run_launch, base_domain, workdir, 5.0 if quick else 20.0, 1 if quick else 2)
    log(f"jsbsim launch: flight wall ratio {res['launch']['ratio_flight_wall']:.2f}")
    return res


def report_jsbsim(v: dict, fmt) -> tuple[list[str], list[tuple[str, str, bool | None]]]:
    """Markdown lines of the section and its targets."""
    lines = [
        "## 6. JSBSim: batch real-time factor and the lockstep launch against the point-mass vehicle",
        "",
        "Command: `python benchmarks/run.py --sections jsbsim` (`benchmarks/jsbsim_cost.py`),",
        "scenarios/c172x_obstacles.yaml (7 aircraft, 40 s). **Batch**: the lockstep MAVLink chain in one",
        "process (`formation simulate --plant jsbsim`: JSBSim c172x at 100 Hz behind its autopilot, 5 bridge",
        "substeps per 0.1 s step, every frame through pymavlink), and the same chain on the point-mass vehicle",
        "with the c172x's identified airframe. Real-time factor: simulated time / flight wall time (the step",
        "loop) and / the command's CPU time (Python start-up and trims included). **Measured on the shared,",
        "loaded machine** (load average at the end of each run).",
        "",
        "| batch plant | flight wall [s] | command wall [s] | CPU [s] | RTF (wall) | RTF (CPU) | accuracy [%] "
        "| collisions | load |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, b in v.get("batch", {}).items():
        load = b.get("load_during") or [math.nan]
        lines.append(
            f"| {name} | {fmt(b.get('flight_wall_s'), 1)} | {fmt(b.get('command_wall_s'), 1)} | "
            f"{fmt(b.get('cpu_s'), 1)} | {fmt(b.get('rtf_wall'))} | {fmt(b.get('rtf_cpu'))} | "
            f"{fmt(b.get('track_accuracy_pct'))} | {b.get('collisions', '-')} | {fmt(load[0], 1)} |"
        )
    launch = v.get("launch", {})
    targets: list[tuple[str, str, bool | None]] = []
    js = v.get("batch", {}).get("jsbsim", {})
    if "rtf_wall" in js:
        targets.append(
            (
                "batch --plant jsbsim, c172x_obstacles (reported, no target)",
                f"real-time factor {js['rtf_wall']:.2f} (wall), {js['rtf_cpu']:.2f} (CPU), "
                f"load {fmt(js['load_during'][0], 1)}",
                None,
            )
        )
    if launch:
        lines += [
            "",
            "**Launch**: `formation launch SCENARIO --plant mavlink --fdm jsbsim` (lockstep, 12 processes) and",
            "the same with `--fdm point-mass --airframe scenarios/airframes/c172x.yaml`, the scenario cut to",
            f"{launch['duration_s']:g} s, alternating, {launch['repeats']} run(s) each. Flight wall: the launch's",
            "`wall_time_s` (clock start to the last step); command wall: the whole command (start-up, discovery,",
            "shutdown); CPU: all its processes. The launcher's defaults per vehicle: JSBSim at 100 Hz with the",
            "mismatch integrators and wind estimation on, the point-mass vehicle at its lockstep rate without them.",
            "",
            "| vehicle | run | flight wall [s] | command wall [s] | CPU [s] | steps | accuracy [%] | collisions "
            "| load |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for name, rs in launch["runs"].items():
            for k, r in enumerate(rs):
                load = r.get("load_during") or [math.nan]
                lines.append(
                    f"| {name} | {k + 1} | {fmt(r.get('flight_wall_s'), 1)} | {fmt(r.get('command_wall_s'), 1)} | "
                    f"{fmt(r.get('cpu_s'), 1)} | {r.get('steps', '-')} | {fmt(r.get('track_accuracy_pct'))} | "
                    f"{r.get('collisions', '-')} | {fmt(load[0], 1)} |"
                )
        lines += [
            "",
            f"JSBSim / point-mass, medians: flight wall {fmt(launch['ratio_flight_wall'])}x, command wall "
            f"{fmt(launch['ratio_command_wall'])}x, CPU {fmt(launch['ratio_cpu'])}x.",
        ]
        ratio = launch["ratio_flight_wall"]
        targets.append(
            (
                f"7-aircraft lockstep launch through JSBSim <= {RATIO_TARGET:g}x the point-mass vehicle's wall time",
                f"{ratio:.2f}x flight wall ({fmt(launch['ratio_command_wall'])}x whole command), same run",
                bool(ratio <= RATIO_TARGET) if math.isfinite(ratio) else None,
            )
        )
    lines.append("")
    return lines, targets
