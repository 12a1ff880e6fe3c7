"""Helpers of the multi-process tests: run `formation launch` in a ROS domain of its own."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def domain_for(offset: int) -> int:
    """A ROS domain for one launch of this test session (1..100: UDP ports stay below 32768)."""
    return 1 + (os.getpid() + 17 * offset) % 100


def launch(scenario: Path, out: Path, domain: int, *extra: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    """`formation launch SCENARIO --out OUT --domain DOMAIN --no-figures EXTRA...`, captured."""
    cmd = [sys.executable, "-m", "formation_bringup.cli", "launch", str(scenario), "--out", str(out)]
    cmd += ["--domain", str(domain), "--no-figures", *extra]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def write_scenario(tmp_path: Path, name: str, mapping: dict) -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(mapping, sort_keys=False))
    return path
