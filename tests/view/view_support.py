"""Helpers of the view tests (not a test module; named uniquely so that the whole suite imports it,
unlike a second ``conftest``)."""

from __future__ import annotations

import os
import socket
import sys
from pathlib import Path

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
    """A ROS environment in a domain leased for this test session (launch_support.domain_for:
    no other run on the machine, nor another test of this session, flies in it); loopback-only
    discovery, UDP without shared memory. ``VIEW_TEST_DOMAIN`` pins the domain instead."""
    from formation_bringup.domains import HELD_ENV
    from formation_bringup.isolation import isolated
    from launch_support import domain_for

    pinned = os.environ.get("VIEW_TEST_DOMAIN")
    domain = int(pinned) + offset if pinned else domain_for(40 + offset)
    # not ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: with it, rmw_fastrtps adds shared memory, and a
    # view stopped uncleanly left its /dev/shm segments (formation_bringup.isolation)
    env = isolated(os.environ, domain)
    env[HELD_ENV] = str(domain)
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
