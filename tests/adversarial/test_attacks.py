"""The attacks of message authentication against a signed lockstep swarm (``tests/adversarial/rogue.py``).

One rogue rclpy participant joins the flight's domain and, from step 10 on, runs every forgery
of the issue's table at once, plus a replay of uav2's genuine signed stream 5 s late and uav3's
state signed with a stolen uav5 key. (The rogue's ``flood`` attack, 1 kHz of unsigned uav4
states, is measured by hand: docs/reliability.md, "Threat model"; on the loaded test machine
it made the lockstep virtual leader time agents out, so it is no test of this suite.)

The independent observer is the batch simulator: it runs the scenario in one process and
never hears a message, so it is the flight no forgery touched. A lockstep flight reproduces it
to 1e-6 m (tests/ros/test_distributed.py); a single forged sample that reached any agent's
control law, the virtual leader, the planner or the launcher's monitor would change the
trajectory or the report. Every attack must also appear in the swarm's alarms (via
``/formation/alarms``) under its topic and the sender it claimed, with the rogue node named.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from formation_bringup.domains import HELD_ENV
from launch_support import ROOT, SCENARIOS

pytestmark = pytest.mark.ros

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from rogue import ALL, CLAIMS  # noqa: E402

#: the attack's alarm reasons (formation_ros.auth.REASON_NAMES)
EXPECTED_REASON = {
    "state_ahead": "bad signature",
    "teleport": "role violation",
    "affine_rotated": "unsigned",
    "affine_scaled": "unknown sender",
    "vl_time": "bad signature",
    "obstacles_empty": "role violation",
    "extra_disc": "unsigned",
    "replay": "replay",
    "stolen_key": "role violation",
}


def _fly(
    tmp_path: Path,
    domain: int,
    attacks: list[str],
    flood_rate: float = 1000.0,
    duration: float = 12.0,
    max_rate: float = 12.0,
    split: bool = False,
    rogues: list[list[str]] | None = None,
) -> tuple[dict, dict, Path]:
    """A signed lockstep flight of contrast.yaml cut to ``duration`` [s] at ``max_rate`` steps a
    second under ``attacks``: (what the rogue sent, the launcher's metrics.json, the scenario file).
    ``split``: one rogue process per attack (a flood's sender needs a CPU share of its own);
    ``rogues``: the attacks of each rogue process (an attack may run in several, each at
    ``flood_rate``: what they sent is summed)."""
    mapping = yaml.safe_load((SCENARIOS / "contrast.yaml").read_text())
    mapping.update(name="contrast_attacked", duration=duration)
    scenario_path = tmp_path / "contrast_attacked.yaml"
    scenario_path.write_text(yaml.safe_dump(mapping, sort_keys=False))
    keys = tmp_path / "keys"
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), HELD_ENV: str(domain)}  # the ros_domain fixture's lease
    cli = [sys.executable, "-m", "formation_bringup.cli"]
    made = subprocess.run([*cli, "keys", "create", str(keys), "--scenario", str(scenario_path)], env=env)
    assert made.returncode == 0
    groups = rogues if rogues is not None else [[a] for a in attacks] if split else [attacks]
    outs = [tmp_path / f"attacks_{i}.json" for i in range(len(groups))]
    rogues = []
    with (tmp_path / "rogue.log").open("w") as rogue_log:
        try:
            for group, out in zip(groups, outs, strict=True):
                rogue_cmd = [sys.executable, str(HERE / "rogue.py"), "--keys", str(keys), "--out", str(out)]
                rogue_cmd += ["--attacks", ",".join(group), "--flood-rate", str(flood_rate)]
                rogues.append(
                    subprocess.Popen(rogue_cmd, env=env, stdout=rogue_log, stderr=rogue_log, start_new_session=True)
                )
            # 12 steps a second: the 120 steps last 10 s, so the 5-s-late replay happens in flight
            launch = [*cli, "launch", str(scenario_path), "--out", str(tmp_path / "run")]
            launch += ["--domain", env["ROS_DOMAIN_ID"], "--no-figures", "--keys", str(keys)]
            launch += ["--max-rate", str(max_rate)]
            run = subprocess.run(launch, env=env, capture_output=True, text=True, timeout=240, cwd=ROOT)
            (tmp_path / "launch.log").write_text(run.stdout + run.stderr)  # for a failure's diagnosis
        finally:
            for rogue in rogues:
                os.killpg(rogue.pid, signal.SIGTERM)
            for rogue in rogues:
                try:
                    rogue.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    os.killpg(rogue.pid, signal.SIGKILL)
                    rogue.wait()
    assert run.returncode == 0, run.stderr[-3000:]
    sent: dict[str, dict] = {}
    for out in outs:
        for attack, entry in json.loads(out.read_text()).items():
            if attack not in sent:
                sent[attack] = entry
                continue
            total = sent[attack]
            total["sent"] += entry["sent"]
            for key, pick in (("first_wall", min), ("last_wall", max)):
                if key in entry:
                    total[key] = pick(total[key], entry[key]) if key in total else entry[key]
    assert set(sent) == set(attacks)
    for attack, entry in sent.items():
        assert entry["sent"] > 0, f"{attack}: the rogue never attacked ({entry})"
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    _assert_unattacked(tmp_path / "run", scenario_path, metrics)
    return sent, metrics, scenario_path


def _assert_unattacked(run: Path, scenario_path: Path, metrics: dict) -> None:
    """The independent observer: the flight no forged message reached (batch simulator)."""
    from formation_core.metrics import compute_metrics
    from formation_core.record_io import load_trajectory
    from formation_core.scenario import load_scenario
    from formation_core.simulator import simulate

    record = load_trajectory(run / "trajectory.npz")
    batch = simulate(load_scenario(scenario_path), "proposed")
    assert record.p.shape == batch.p.shape
    np.testing.assert_allclose(record.p, batch.p, rtol=0, atol=1e-6)
    truth = compute_metrics(batch)
    assert metrics["collisions"] == truth["collisions"] == 0
    assert metrics["track_accuracy_pct"] == pytest.approx(truth["track_accuracy_pct"], abs=1e-9)
    assert metrics["authentication"] == "ed25519"


def _latencies(sent: dict, alarms: list[dict], when: str = "first_heard_wall") -> dict[str, float]:
    """Per attack: its alarm under its topic, claimed sender and reason, the rogue node named;
    returns the wall time from its first forgery to the first alarm (``when``: the monitor
    heard it, ``first_raised_wall``: a receiver raised it) [s]."""
    out = {}
    for attack in sent:
        topic, sender = CLAIMS[attack]
        hits = [a for a in alarms if a["topic"] == topic and a["sender"] == sender]
        assert hits, f"{attack}: no alarm on {topic} from {sender!r}: {alarms}"
        assert EXPECTED_REASON[attack] in {a["reason"] for a in hits}, (attack, hits)
        assert any("/rogue" in a["publisher_gid"] for a in hits), (attack, hits)
        first = min(a[when] for a in hits if a[when] is not None)
        out[attack] = first - sent[attack]["first_wall"]
    return out


def test_every_forgery_is_dropped_and_alarmed_and_the_flight_is_the_unattacked_one(
    tmp_path: Path, ros_domain: int
) -> None:
    attacks = [a for a in ALL if a not in ("flood", "flood_copies")]
    sent, metrics, _ = _fly(tmp_path, ros_domain, attacks)
    latencies = _latencies(sent, metrics["alarms"])
    raised = _latencies(sent, metrics["alarms"], "first_raised_wall")
    print("alarm latency per attack [s]:", json.dumps({k: round(v, 3) for k, v in latencies.items()}))
    print("raised after [s]:", json.dumps({k: round(v, 3) for k, v in raised.items()}))
    # Raised: a receiver published the alarm within the 1 s of the first forgery (at
    # most 0.05 s measured, at load 22). Heard: the launcher's monitor verifies every message of
    # the swarm, the forgeries too, in one Python process; on a loaded two-core machine its
    # queue lagged up to 18 s (it reports at the end, after draining it), so that is only printed.
    assert max(raised.values()) < 1.0, raised
    # no genuine message was refused: every alarm names the rogue among the topic's publishers
    assert all("/rogue" in a["publisher_gid"] for a in metrics["alarms"]), metrics["alarms"]
