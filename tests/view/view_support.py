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
