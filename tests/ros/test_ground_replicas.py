"""Replicated planner and virtual leader, a deterministic takeover in lockstep.

``formation launch --replicas 2`` starts ``planner``, ``planner_b``, ``virtual_leader`` and
``virtual_leader_b``; the first of each is active, the ``_b`` ones shadow it unpublished. One
lockstep flight kills the active planner and, later, pauses the active virtual leader (the
clock) for 3 s (SIGSTOP, then SIGCONT: a hung active that comes back). Each standby takes over
(a ``takeover`` log line from ``planner_b`` and from ``virtual_leader_b``, in term 1); the paused
virtual leader, resumed, hears the newer term and stands down (no split brain: what it sent in
its stale term 0 is ignored by every receiver). The flight covers the scenario's whole duration,
exits 0, and its track is the no-fault batch simulator's (``formation simulate``) to 1e-6 m at
every step: the standbys continued from the last completed step with the active's state.

contrast.yaml cut to 8 s, one process for the seven agents, as tests/ros/test_ground_faults.py.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from launch_support import SCENARIOS, domain_for, launch, write_scenario

pytestmark = pytest.mark.ros


def _short_contrast(tmp_path: Path) -> Path:
    mapping = yaml.safe_load((SCENARIOS / "contrast.yaml").read_text())
    mapping["duration"] = 8.0
    return write_scenario(tmp_path, "contrast_short", mapping)


def test_killed_planner_and_paused_virtual_leader_are_replaced_without_split_brain_batch_track(
    tmp_path: Path,
) -> None:
    from formation_core.record_io import load_trajectory
    from formation_core.scenario import load_scenario
    from formation_core.simulator import simulate

    path = _short_contrast(tmp_path)
    out = tmp_path / "run"
    extra = ("--max-rate", "10", "--agents-per-process", "7", "--replicas", "2")
    kills = ("--kill", "planner@2", "--pause", "virtual_leader@4+3")
    run = launch(path, out, domain_for(71), *extra, *kills, timeout=240)
    assert run.returncode == 0, run.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())

    assert metrics["complete"] is True and metrics["cut_short"] is None
    assert metrics["samples_reported"] == metrics["samples_expected"] == 81
    died = {f["who"] for f in metrics["faults"] if f["kind"] == "process_exited"}
    assert died == {"planner"}, metrics["faults"]
    # a node's line may follow the progress bar on the same line: search for its prefix, not startswith
    lines = run.stderr.splitlines()
    took_over = [line for line in lines if "takeover:" in line and "active in term 1" in line]
    assert any("[planner_b] [" in line for line in took_over), run.stderr[-3000:]
    assert any("[virtual_leader_b] [" in line for line in took_over), run.stderr[-3000:]
    stood_down = [line for line in lines if "[virtual_leader] [" in line and "standing down" in line]
    assert stood_down and "replica term 1 is active" in stood_down[0], run.stderr[-3000:]

    record = load_trajectory(out / "trajectory.npz")
    batch = simulate(load_scenario(path), "proposed")
    assert record.p.shape == batch.p.shape
    np.testing.assert_allclose(record.p, batch.p, rtol=0, atol=1e-6)


def test_a_virtual_leader_killed_before_its_first_sample_is_replaced_by_the_standby_batch_track(
    tmp_path: Path,
) -> None:
    """``--kill-at-start virtual_leader@0``: the active virtual leader dies before it ever
    published (right after the processes started). The standby counts the active's silence from
    when it could itself have taken step 0 (every agent's state of step 0 in), takes over in term 1
    from step 0, and the flight is the no-fault batch run's to 1e-6 m, complete, exit 0."""
    from formation_core.record_io import load_trajectory
    from formation_core.scenario import load_scenario
    from formation_core.simulator import simulate

    path = _short_contrast(tmp_path)
    out = tmp_path / "run"
    extra = ("--max-rate", "10", "--agents-per-process", "7", "--replicas", "2")
    run = launch(path, out, domain_for(76), *extra, "--kill-at-start", "virtual_leader@0", timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["complete"] is True and metrics["cut_short"] is None
    assert metrics["samples_reported"] == metrics["samples_expected"] == 81
    (died,) = [f for f in metrics["faults"] if f["kind"] == "process_exited"]
    assert died["who"] == "virtual_leader" and "signal 9 (--kill)" in died["detail"], metrics["faults"]
    lines = run.stderr.splitlines()
    took_over = [line for line in lines if "[virtual_leader_b] [" in line and "takeover:" in line]
    assert took_over and "active in term 1 from step 0 " in took_over[0], run.stderr[-3000:]

    record = load_trajectory(out / "trajectory.npz")
    batch = simulate(load_scenario(path), "proposed")
    assert record.p.shape == batch.p.shape
    np.testing.assert_allclose(record.p, batch.p, rtol=0, atol=1e-6)


def test_no_replica_left_the_agents_fly_on_to_the_safe_end_and_the_report_says_so(tmp_path: Path) -> None:
    """``--replicas 1``, the virtual leader killed mid-flight (lockstep): the agents say so (a log
    line naming the silent topic), fly the last plan dead-reckoned for ``dead_reckon_time`` (3 s),
    then the scenario's safe end (a loiter circle here), stepping on by themselves to the
    scenario's end; the flight ends cut short, exit status 1, with what they flew in the report."""
    mapping = yaml.safe_load((SCENARIOS / "contrast.yaml").read_text())
    mapping.update(duration=8.0, safe_end={"kind": "loiter", "radius": 400.0, "turn": "left"})
    path = write_scenario(tmp_path, "contrast_loiter", mapping)
    out = tmp_path / "run"
    extra = ("--max-rate", "10", "--agents-per-process", "7", "--kill", "virtual_leader@2")
    run = launch(path, out, domain_for(73), *extra, timeout=240)
    assert run.returncode == 1, run.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["complete"] is False
    assert "virtual leader silent" in metrics["cut_short"]["reason"]
    t_cut = metrics["cut_short"]["t_s"]
    # The kill comes 2 s (wall) after the monitor's first virtual-leader sample: at load ~40 the
    # lockstep swarm had not stepped by then (t_cut 0.0 in one suite run), so only the bound holds.
    assert 0.0 <= t_cut < 7.0, metrics["cut_short"]
    died = {f["who"] for f in metrics["faults"] if f["kind"] == "process_exited"}
    assert died == {"virtual_leader"}, metrics["faults"]
    flown = metrics["leaderless"]
    assert flown is not None and flown["from_s"] == pytest.approx(t_cut)
    assert flown["to_s"] == pytest.approx(8.0)  # on to the scenario's end, never frozen
    assert flown["agents"] == flown["agents_degraded"] == list(range(1, 8))
    assert flown["collisions"] == 0 and flown["closest_approach_m"] > 2.0 * 1.0, flown
    assert any(f["kind"] == "leaderless" for f in metrics["faults"])
    lines = run.stderr.splitlines()
    told = [line for line in lines if "no virtual leader left: /formation/virtual_leader silent" in line]
    assert len(told) == 7, run.stderr[-3000:]  # every agent, once
    assert any("flying the safe end: a loiter circle of 400 m to the left" in line for line in lines)
    assert "FLIGHT CUT SHORT" in run.stdout + run.stderr


def test_respawned_replicas_rejoin_as_standbys_and_take_over_again_batch_track(tmp_path: Path) -> None:
    """``--respawn``: the active planner and virtual leader are killed, restarted as standbys that
    take the current state from the new actives (a ``rejoined as a standby`` line each, never from
    step 0), and then take over themselves when the others are killed in turn (term 2). The
    track is still the no-fault batch run's to 1e-6 m, with 0 collisions."""
    from formation_core.record_io import load_trajectory
    from formation_core.scenario import load_scenario
    from formation_core.simulator import simulate

    mapping = yaml.safe_load((SCENARIOS / "contrast.yaml").read_text())
    mapping["duration"] = 12.0
    path = write_scenario(tmp_path, "contrast_respawn", mapping)
    out = tmp_path / "run"
    extra = ("--max-rate", "10", "--agents-per-process", "7", "--replicas", "2", "--respawn")
    # the second kills leave the restarted replicas 10 s to start (3.4 and 4.8 s measured at load 11-19, more
    # than 8 s in a suite run at load 19: a replica not back by then is no standby, and the flight is cut short)
    kills = ("planner@2", "virtual_leader@2.5", "planner_b@12", "virtual_leader_b@12.5")
    run = launch(path, out, domain_for(74), *extra, *(a for k in kills for a in ("--kill", k)), timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["complete"] is True and metrics["collisions"] == 0
    died = [f["who"] for f in metrics["faults"] if f["kind"] == "process_exited"]
    assert sorted(died) == ["planner", "planner_b", "virtual_leader", "virtual_leader_b"], metrics["faults"]
    respawned = {f["who"] for f in metrics["faults"] if f["kind"] == "respawned"}
    assert {"planner", "virtual_leader"} <= respawned, metrics["faults"]
    lines = run.stderr.splitlines()
    for name in ("planner", "virtual_leader"):
        rejoined = [line for line in lines if f"[{name}] [" in line and "rejoined as a standby" in line]
        assert rejoined, run.stderr[-3000:]
        again = [line for line in lines if f"[{name}] [" in line and "takeover:" in line and "active in term 2" in line]
        assert again, run.stderr[-3000:]  # the restarted replica took over itself
    terms = sorted({f["detail"] for f in metrics["faults"] if f["kind"] == "takeover"})
    assert any("term 2 (was 1)" in d for d in terms), terms

    record = load_trajectory(out / "trajectory.npz")
    batch = simulate(load_scenario(path), "proposed")
    assert record.p.shape == batch.p.shape
    np.testing.assert_allclose(record.p, batch.p, rtol=0, atol=1e-6)


def test_respawn_needs_replicas(tmp_path: Path) -> None:
    path = _short_contrast(tmp_path)
    run = launch(path, tmp_path / "run", domain_for(75), "--respawn", timeout=60)
    assert run.returncode == 2 and "--respawn: needs --replicas >= 2" in run.stderr
