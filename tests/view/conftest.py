"""Fixtures of the view tests: one short lockstep flight flown with ``--view`` and ``--record``,
watched by a Foxglove WebSocket client from before its first step."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))

APPEAR, VANISH = 1.5, 2.5  # [s] the contrast obstacle's window, moved into the 3 s flight
DURATION = 3.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def view_env(offset: int = 0) -> dict[str, str]:
    """An isolated ROS environment; VIEW_TEST_DOMAIN picks the domain (default from the pid, 1..100)."""
    env = dict(os.environ)
    base = int(os.environ.get("VIEW_TEST_DOMAIN", 1 + (os.getpid() + 41) % 90))
    env["ROS_DOMAIN_ID"] = str(base + offset)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def formation(*args: str) -> list[str]:
    return [sys.executable, "-m", "formation_bringup.cli", *args]


def view_scenario(tmp: Path) -> Path:
    """scenarios/contrast.yaml cut to 3 s, its sudden obstacle active from 1.5 s to 2.5 s."""
    data = yaml.safe_load((ROOT / "scenarios" / "contrast.yaml").read_text())
    data["name"], data["duration"] = "contrast_view", DURATION
    (obstacle,) = data["obstacles"]
    obstacle["appear_at"], obstacle["vanish_at"] = APPEAR, VANISH
    path = tmp / "contrast_view.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@dataclass(frozen=True)
class ViewedFlight:
    run_dir: Path
    bag: Path
    client: object  # FoxgloveClient, closed
    launch_output: str
    address_line: str


@pytest.fixture(scope="session")
def viewed_flight(tmp_path_factory) -> ViewedFlight:
    """``formation launch SCENARIO --view PORT --record BAG`` with a client subscribed to everything."""
    from foxglove_client import FoxgloveClient

    tmp = tmp_path_factory.mktemp("viewed_flight")
    run_dir, bag, port = tmp / "run", tmp / "bag", free_port()
    env = view_env()
    proc = subprocess.Popen(
        formation(
            *("launch", str(view_scenario(tmp)), "--out", str(run_dir), "--domain", env["ROS_DOMAIN_ID"]),
            *("--no-figures", "--timeout", "60", "--view", str(port), "--record", str(bag)),
            *("--agents-per-process", "7"),  # one agent process: a quicker start on a loaded machine
        ),
        env=env,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    client = FoxgloveClient(f"ws://127.0.0.1:{port}", lambda topic: True)
    try:
        client.connect(timeout=40)
        out, _ = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        time.sleep(0.3)
        client.close()
    assert proc.returncode == 0, out
    line = next((x for x in out.splitlines() if "Foxglove view at" in x), "")
    return ViewedFlight(run_dir, bag, client, out, line)
