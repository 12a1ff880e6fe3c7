"""Cost of ``formation view``: a 7-aircraft real-time flight served to one Foxglove client.

Real-time flights of scenarios/contrast.yaml cut to ``duration`` seconds (its sudden obstacle
kept): one plain, then one with ``--view PORT`` per client of :data:`CLIENTS` (a WebSocket
client, subprotocol ``foxglove.sdk.v1``, subscribed to the channels of the shipped layout and the
agents' states, or to every channel the view advertises), at the agents' rate (10 Hz). Measured: the view
process's CPU (user + system over all its threads, /proc/<pid>/stat) from the client's first
scene message + 2 s to its last scene message (steady state: start-up and shutdown excluded),
as a share of one core, in total and per thread (/proc/<pid>/task); what the client received; the SDK's
slow-client reports; and the track accuracy of both flights (metrics.json). Real-time flights
take the CPU they get on a shared machine: both runs record the load average.
"""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "view"))  # the tests' Foxglove client


def _scenario(workdir: Path, duration: float) -> Path:
    data = yaml.safe_load((ROOT / "scenarios" / "contrast.yaml").read_text())
    data["name"], data["duration"] = "contrast_view_bench", float(duration)
    path = workdir / "contrast_view_bench.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _view_pid(domain: int) -> int | None:
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"view" in argv and b"--domain" in argv and str(domain).encode() in argv and b"--port" in argv:
            return int(entry.name)
    return None


def _thread_cpu(pid: int) -> dict[str, tuple[str, float]]:
    """thread id -> (thread name, user + system CPU so far [s]) of every thread of ``pid``."""
    out = {}
    tick = os.sysconf("SC_CLK_TCK")
    try:
        tasks = list(Path(f"/proc/{pid}/task").iterdir())
    except OSError:
        return out
    for task in tasks:
        try:
            text = (task / "stat").read_text()
        except OSError:
            continue
        fields = text.rsplit(")", 1)[1].split()
        out[task.name] = (text[text.index("(") + 1 : text.rindex(")")], (int(fields[11]) + int(fields[12])) / tick)
    return out


def _by_thread_name(first: dict, last: dict, seconds: float) -> dict[str, float]:
    """% of a core per thread name, its numbers dropped (``dds.udp.7412`` -> ``dds.udp``): threads of
    one kind summed (the SDK's workers, Fast DDS's receivers)."""
    out: dict[str, float] = {}
    for tid, (name, cpu) in last.items():
        kind = re.sub(r"([.\-]\d+)+$", "", name)
        out[kind] = out.get(kind, 0.0) + 100.0 * (cpu - first.get(tid, (name, 0.0))[1]) / seconds
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _launch(cmd: list[str], scenario: Path, out: Path, domain: int, env: dict, extra: list[str]) -> subprocess.Popen:
    argv = [*cmd, "launch", str(scenario), "--mode", "realtime", "--out", str(out), "--domain", str(domain)]
    return subprocess.Popen(
        [*argv, "--no-figures", *extra],
        env=env,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )


#: a viewed run whose client got fewer scenes than this share of the flight's steps is degraded
#: (the view handled fewer messages than the flight sent): its CPU is reported, not judged
DEGRADED_SHARE = 0.95


def layout_topics(topic: str) -> bool:
    """What the shipped layout shows (scene, transforms, metrics) and the agents' state channels."""
    return topic.startswith("/view/") or (topic.startswith("/uav") and topic.endswith("/state"))


CLIENTS = {
    "layout": layout_topics,  # what the shipped layout shows, plus the agents' state channels
    "everything": lambda topic: True,  # every channel the view advertises
}


def bench_view(cmd: list[str], env_of, duration: float, domain: int, workdir: Path, cpu_of, loadavg) -> dict:
    """The plain flight, then one viewed flight per client of :data:`CLIENTS`; ``cmd`` the formation
    command, ``env_of(domain)`` its environment."""
    scenario = _scenario(workdir, duration)
    out: dict = {"duration_s": duration, "agents": 7}
    plain = _launch(cmd, scenario, workdir / "plain", domain, env_of(domain), [])
    plain.communicate(timeout=duration * 4 + 180)
    out["plain"] = {"status": plain.returncode, "load_after": loadavg()}
    if plain.returncode == 0:
        out["plain"].update(_accuracy(workdir / "plain"))
    out["viewed"] = {}
    for k, (name, wanted) in enumerate(CLIENTS.items(), start=1):
        res = _viewed_flight(cmd, env_of, scenario, workdir / f"viewed-{name}", domain + k, cpu_of, loadavg, wanted)
        out["viewed"][name] = res
        if "track_accuracy_pct" in res and "track_accuracy_pct" in out["plain"]:
            res["accuracy_gap_pts"] = out["plain"]["track_accuracy_pct"] - res["track_accuracy_pct"]
    return out


def _viewed_flight(cmd, env_of, scenario: Path, run_dir: Path, domain: int, cpu_of, loadavg, wanted) -> dict:
    from foxglove_client import FoxgloveClient

    port = _free_port()
    viewed = _launch(cmd, scenario, run_dir, domain, env_of(domain), ["--view", str(port)])
    client = FoxgloveClient(f"ws://127.0.0.1:{port}", wanted)
    samples: list[tuple[float, float, dict]] = []
    stop = threading.Event()

    def sample() -> None:
        pid = None
        while not stop.is_set():
            pid = pid or _view_pid(domain)
            cpu = cpu_of(pid) if pid else None
            if cpu is not None:
                samples.append((time.monotonic(), cpu, _thread_cpu(pid)))
            time.sleep(0.25)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    first_scene = last_scene = None
    seen = 0  # the client's messages looked at so far
    try:
        client.connect(timeout=60)
        while viewed.poll() is None:
            with client.lock:
                arrived = client.messages[seen:]
            seen += len(arrived)
            if any(m.topic == "/view/scene" for m in arrived):  # a scene came since the last look
                last_scene = time.monotonic()
                first_scene = first_scene or last_scene
            time.sleep(0.1)
        viewed.communicate()
    finally:
        stop.set()
        sampler.join(timeout=5)
        client.close()
        if viewed.poll() is None:
            viewed.kill()
    res = {"status": viewed.returncode, "load_after": loadavg()}
    if viewed.returncode == 0:
        res.update(_accuracy(run_dir))
    # steady state: from 2 s after the first scene (start-up, discovery, schema building done) to
    # the last scene (the flight's end; the view's and the swarm's shutdown excluded)
    window = [s for s in samples if first_scene is not None and first_scene + 2.0 <= s[0] <= last_scene]
    if len(window) >= 2:
        (t0, c0, threads0), (t1, c1, threads1) = window[0], window[-1]
        res["view_cpu_pct_of_core"] = 100.0 * (c1 - c0) / (t1 - t0)
        res["view_threads_pct_of_core"] = _by_thread_name(threads0, threads1, t1 - t0)
        res["window_s"] = t1 - t0
    res["client_messages"] = len(client.messages)
    res["client_scene_messages"] = sum(1 for m in client.messages if m.topic == "/view/scene")
    res["client_topics"] = len({m.topic for m in client.messages})
    return res


def _accuracy(run_dir: Path) -> dict:
    m = json.loads((run_dir / "metrics.json").read_text())
    return {"track_accuracy_pct": m["track_accuracy_pct"], "collisions": m["collisions"]}


def report_view(v: dict, fmt) -> tuple[list[str], list[tuple[str, str, bool | None]]]:
    """Markdown lines of the section and its targets."""
    viewed = v["viewed"] if "layout" in v.get("viewed", {}) else {"everything": v["viewed"]}
    window = min((w.get("window_s", 0.0) for w in viewed.values()), default=0.0)
    lines = [
        "## 5. Foxglove view: cost of serving a real-time flight",
        "",
        "Command: `python benchmarks/run.py --sections view` (`benchmarks/view_cost.py`): scenarios/contrast.yaml",
        f"cut to {v['duration_s']:g} s, 7 aircraft, real time (10 Hz), flown plain and then with `--view PORT` and",
        "one WebSocket client (subprotocol `foxglove.sdk.v1`): *layout* subscribes to what the shipped layout",
        "shows (`/view/scene`, `/view/transforms`, `/view/metrics`) and the 7 `/uav<i>/state` channels;",
        "*everything* to every advertised channel (all formation topics: the view then also reads the commands,",
        "`/formation/metrics`, the markers). View CPU: user + system time of the view process (all threads) from",
        f"2 s after the client's first scene message to its last one (steady state, >= {fmt(window, 1)} s), in % of",
        "one core. Measured on the shared machine (load average after each run in the table): on a loaded",
        "machine real-time accuracy moves with the load from run to run, and the accuracy gap is noise-dominated.",
        "",
        "| flight | status | track accuracy [%] | collisions | view CPU [% of a core] | client messages (scene) "
        "| load after |",
        "|---|---|---|---|---|---|---|",
    ]
    p = v["plain"]
    lines.append(
        f"| plain | {p['status']} | {fmt(p.get('track_accuracy_pct'))} | {p.get('collisions', '-')} | - | - | "
        f"{fmt(p['load_after'][0], 1)} |"
    )
    for name, w in viewed.items():
        received = f"{w.get('client_messages', 0)} ({w.get('client_scene_messages', 0)})"
        lines.append(
            f"| view + client ({name}) | {w['status']} | {fmt(w.get('track_accuracy_pct'))} | "
            f"{w.get('collisions', '-')} | {fmt(w.get('view_cpu_pct_of_core'), 1)} | {received} | "
            f"{fmt(w['load_after'][0], 1)} |"
        )
    lines += [""]
    for name, w in viewed.items():
        threads = w.get("view_threads_pct_of_core")
        if threads:
            parts = ", ".join(f"`{t}` {fmt(pct, 1)}" for t, pct in list(threads.items())[:4])
            lines.append(f"View CPU by thread ({name}), % of a core: {parts} (`python`: the main thread, where")
            lines.append("rclpy's executor calls the view's callbacks; `dds.*`: Fast DDS; `tokio-*`: the SDK.")
            lines.append("")
    steps = round(v["duration_s"] / 0.1)  # the 10 Hz flight's steps: one scene each when the view keeps up
    degraded = {
        name: w.get("client_scene_messages", 0)
        for name, w in viewed.items()
        if w.get("client_scene_messages", 0) < DEGRADED_SHARE * steps
    }
    for name, scenes in degraded.items():
        lines.append(
            f"The *{name}* run is degraded: its client got {scenes} of the flight's {steps} scenes (the loaded "
            "machine starved the flight or the view, and best-effort readers dropped the rest), so the view "
            "handled fewer messages than a 10 Hz flight sends; its CPU figure is not judged against the target."
        )
        lines.append("")
    targets = []
    for name, w in viewed.items():
        cpu = w.get("view_cpu_pct_of_core")
        gap = w.get("accuracy_gap_pts", v.get("accuracy_gap_pts"))
        targets.append(
            (
                f"view serving 7 aircraft at 10 Hz to one client ({name}): < 5 % of a core",
                f"{fmt(cpu, 1)} %" + (f" (degraded: {degraded[name]} of {steps} scenes)" if name in degraded else ""),
                None if cpu is None or name in degraded else cpu < 5.0,
            )
        )
        targets.append(
            (
                f"real-time accuracy with a viewer ({name}) within 1 point of without",
                f"{fmt(gap)} points",
                None if gap is None else abs(gap) <= 1.0,
            )
        )
    return lines, targets


def env_default(domain: int) -> dict[str, str]:
    from formation_bringup.isolation import isolated

    env = isolated(os.environ, domain)  # loopback UDP, no shared memory
    env["PYTHONUNBUFFERED"] = "1"
    return env
