"""Fixtures of the bag tests: one short lockstep flight recorded to MCAP, shared by the session."""

from __future__ import annotations

import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest
from bag_support import formation_cmd, ros_env, short_scenario

FLIGHT_DURATION = 3.0  # [s] of the contrast set-up: 30 steps, about 10-15 s of wall time in lockstep


@dataclass(frozen=True)
class RecordedFlight:
    scenario: Path
    bag: Path
    run_dir: Path
    launch_output: str


@pytest.fixture(scope="session")
def recorded_flight(tmp_path_factory) -> RecordedFlight:
    """``formation launch SHORT.yaml --record BAG --out RUN`` (lockstep, MCAP)."""
    tmp = tmp_path_factory.mktemp("recorded_flight")
    scenario = short_scenario(tmp, FLIGHT_DURATION)
    bag, run_dir = tmp / "flight_bag", tmp / "run"
    env = ros_env("recorded-flight")
    out = subprocess.run(
        formation_cmd(
            *("launch", str(scenario), "--mode", "lockstep", "--record", str(bag), "--out", str(run_dir)),
            *("--no-figures", "--domain", env["ROS_DOMAIN_ID"], "--timeout", "50"),
        ),
        env=env,
        capture_output=True,
        text=True,
        timeout=58,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert (run_dir / "metrics.json").is_file(), out.stdout + out.stderr
    assert (bag / "metadata.yaml").is_file(), "the launcher stops the recorder cleanly"
    assert f"recorded the flight into {bag.resolve()}" in out.stderr, "the launcher says where the bag went"
    assert "  track accuracy [%]  " in out.stdout, "the launcher prints the labelled table of `simulate`"
    return RecordedFlight(scenario, bag, run_dir, out.stdout + out.stderr)
