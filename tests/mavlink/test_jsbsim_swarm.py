"""The swarm through JSBSim: `formation launch ... --plant mavlink --fdm jsbsim` against the batch chain.

12 processes (7 JSBSim c172x vehicles behind their autopilots in one fleet process, 7 bridges
inverting eq. 4 with the identified airframe and its throttle map, 7 agents, the servers) fly
the first seconds of scenarios/c172x_contrast.yaml in lockstep. The oracle is a second,
independent execution of the same chain: ``formation simulate --plant jsbsim`` (mavlink_bridge.batch,
one process, no ROS, no sockets), which must give the same track at every step (measured:
identical to the last bit). uav4 starts 18 m from uav2, inside the 24 m at which the separation
between the aircraft on their measured states (deviation D21) acts, so the agents' use of their
neighbours' ``vehicle_state`` is part of what must agree.

Load is not loss: the fleet process is paused (SIGSTOP) for 4.5 s, longer than the virtual
leader's 3 s agent timeout, one second into the flight. Every agent then waits on its aircraft;
it re-sends its state meanwhile, so the virtual leader hears it alive and drops no one, and the
track stays the batch chain's.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from formation_bringup.commands.launch import plant_spec
from formation_core.scenario import load_scenario
from launch_support import SCENARIOS, domain_for, launch, write_scenario
from mavlink_bridge.batch import simulate_plant

pytestmark = pytest.mark.ros


def test_lockstep_jsbsim_swarm_equals_the_batch_chain(tmp_path: Path) -> None:
    mapping = yaml.safe_load((SCENARIOS / "c172x_contrast.yaml").read_text())
    mapping["duration"] = 5.0
    mapping["initial"]["positions"][3] = [10.2, 31.6]  # 18 m from uav2 at [28.2, 32.1]: D21 acts
    scenario_path = write_scenario(tmp_path, "c172x_short", mapping)
    out = tmp_path / "run"
    pause = ("--pause", "vehicles1-7@1+4.5")  # a starved plant: longer than agent_timeout (3 s)
    run = launch(scenario_path, out, domain_for(17), "--plant", "mavlink", "--fdm", "jsbsim", "--no-figures", *pause)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "pausing vehicles1-7" in run.stderr and "resuming vehicles1-7" in run.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert [f for f in metrics["faults"] if f["kind"] == "agent_dropped"] == [], metrics["faults"]
    assert (metrics["plant"], metrics["fdm"], metrics["aircraft"], metrics["mode"]) == (
        "mavlink",
        "jsbsim",
        "c172x",
        "lockstep",
    )
    assert metrics["processes"] == 12 and metrics["steps"] == 50
    flown = np.load(out / "trajectory.npz")["p"]
    spec = plant_spec(argparse.Namespace(fdm="jsbsim", aircraft="c172x", airframe=None), str(scenario_path))
    scenario = load_scenario(scenario_path)
    assert spec.separation(scenario.agent_radius, 3.0).d_act > np.linalg.norm(scenario.p0[3] - scenario.p0[1])
    batch, report = simulate_plant(scenario, "proposed", spec)
    gap = np.abs(flown - batch.p).max(axis=(1, 2))
    first = int(np.argmax(gap > 1e-6))
    assert gap.max() <= 1e-6, f"launch and batch differ by {gap.max():.3g} m (first at step {first})"
    # the aircraft really flew: the track left the start and the realised accelerations are the aircraft's
    assert np.linalg.norm(flown[-1] - flown[0], axis=1).min() > 200.0
    assert report.metrics()["accel_realisation_rms_mps2"] > 0.0
    assert "Traceback" not in run.stderr
