"""Helpers of the multi-process tests: run `formation launch` in a ROS domain of its own."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import yaml
from formation_bringup.domains import HELD_ENV, DomainLease, lease_free
from formation_bringup.isolation import isolated

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def domain_range() -> range:
    """The ROS domains this test session may use: ``FORMATION_TEST_DOMAINS=LO-HI`` (inclusive;
    e.g. a developer's share of a machine, or one pytest-xdist worker's), else 1..100 (the UDP
    ports of every participant then stay below the ephemeral range, 32768)."""
    text = os.environ.get("FORMATION_TEST_DOMAINS", "")
    if not text:
        return range(1, 101)
    lo, sep, hi = text.partition("-")
    if not sep or not lo.isdigit() or not hi.isdigit() or not 0 <= int(lo) <= int(hi) <= 232:
        raise ValueError(f"FORMATION_TEST_DOMAINS: expected LO-HI with 0 <= LO <= HI <= 232, got {text!r}")
    return range(int(lo), int(hi) + 1)


_LEASES: dict[int, DomainLease] = {}


def domain_for(offset: int) -> int:
    """A ROS domain of :func:`domain_range` for the launches numbered ``offset`` of this test
    session: leased for the whole session (formation_bringup.domains), so no other run on the
    machine flies in it; the same offset always gives the same domain."""
    if offset not in _LEASES:
        domains = domain_range()
        start = (os.getpid() + 17 * offset) % len(domains)
        try:
            _LEASES[offset] = lease_free(domains[(start + i) % len(domains)] for i in range(len(domains)))
        except ValueError:  # a small range: reuse the domain this session leased first (its run has ended)
            _LEASES[offset] = _LEASES.pop(next(iter(_LEASES)))
    return _LEASES[offset].domain


def isolated_env(offset: int) -> dict[str, str]:
    """The environment of a test's processes in ``domain_for(offset)``: loopback UDP, no shared
    memory (formation_bringup.isolation), the lease marked as this session's."""
    domain = domain_for(offset)
    env = isolated(os.environ, domain)
    env[HELD_ENV] = str(domain)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def launch(scenario: Path, out: Path, domain: int, *extra: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    """`formation launch SCENARIO --out OUT --domain DOMAIN --no-figures EXTRA...`, captured."""
    cmd = [sys.executable, "-m", "formation_bringup.cli", "launch", str(scenario), "--out", str(out)]
    cmd += ["--domain", str(domain), "--no-figures", *extra]
    env = {**isolated(os.environ, domain), HELD_ENV: str(domain)}  # domain_for's lease is this session's
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=env)


def write_scenario(tmp_path: Path, name: str, mapping: dict) -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(mapping, sort_keys=False))
    return path
