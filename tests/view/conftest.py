"""Fixtures of the view tests: one short lockstep flight flown with ``--view`` and ``--record``,
watched by a Foxglove WebSocket client from before its first step."""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from view_support import ROOT, formation, free_port, view_env, view_scenario


@dataclass(frozen=True)
class ViewedFlight:
    run_dir: Path
    bag: Path
    client: object  # FoxgloveClient, closed
    launch_output: str
    address_line: str


@pytest.fixture(scope="session")
def viewed_flight(tmp_path_factory, machine_alone) -> ViewedFlight:
    """``formation launch SCENARIO --view PORT --record BAG`` with a client subscribed to everything.

    The flight holds the machine alone (the root conftest's ``machine_alone``): the live client
    in this process must keep up with a lockstep flight at full speed, or the SDK drops the
    oldest messages of its queue, as it is meant to for a slow client."""
    with machine_alone():
        return _viewed_flight(tmp_path_factory)


def _viewed_flight(tmp_path_factory) -> ViewedFlight:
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
    out = ""
    try:
        client.connect(timeout=40)
        out, _ = proc.communicate(timeout=90)
    except OSError as exc:  # the view never listened: what the launch said is the diagnosis
        if proc.poll() is None:
            proc.kill()
        out = proc.communicate()[0]
        pytest.fail(f"no Foxglove server on port {port} ({exc}); formation launch printed:\n{out[-4000:]}")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        time.sleep(0.3)
        client.close()
    assert proc.returncode == 0, out
    line = next((x for x in out.splitlines() if "Foxglove view at" in x), "")
    return ViewedFlight(run_dir, bag, client, out, line)
