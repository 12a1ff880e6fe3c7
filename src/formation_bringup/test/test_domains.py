"""Domain leases (formation_bringup.domains): one swarm per ROS domain on the machine."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from formation_bringup import domains

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(autouse=True)
def private_locks(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FORMATION_DOMAIN_LOCKS", str(tmp_path))
    monkeypatch.delenv(domains.HELD_ENV, raising=False)


def test_a_leased_domain_is_refused_with_the_holders_pid() -> None:
    with domains.lease(7):
        with pytest.raises(domains.DomainBusy, match=rf"ROS_DOMAIN_ID 7 is in use by process {os.getpid()}"):
            domains.lease(7)
        assert domains.lease_free([7, 8, 9]).domain == 8  # the next free one
    with domains.lease(7) as again:  # released: free again
        assert again.domain == 7


def test_the_kernel_releases_the_lease_of_a_killed_process(tmp_path: Path) -> None:
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from formation_bringup import domains; "
         "held = domains.lease(5); print('held', flush=True); time.sleep(60)"],
        stdout=subprocess.PIPE, text=True, env={**os.environ, "FORMATION_DOMAIN_LOCKS": str(tmp_path)},
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(domains.DomainBusy, match=f"process {holder.pid}"):
            domains.lease(5)
    finally:
        holder.kill()
        holder.wait()
    domains.lease(5).release()


def test_the_launcher_skips_a_domain_its_caller_holds(monkeypatch: pytest.MonkeyPatch) -> None:
    with domains.lease(12):
        monkeypatch.setenv(domains.HELD_ENV, "12")
        assert domains.lease_for_run(12, 0) is None
        monkeypatch.setenv(domains.HELD_ENV, "13")
        with pytest.raises(domains.DomainBusy):
            domains.lease_for_run(12, 0)
        free = domains.lease_for_run(None, 11)  # 1 + (11 + 0) % 100 = 12 is taken: 13
        assert free is not None and free.domain == 13


def test_launch_into_a_leased_domain_is_a_usage_error(tmp_path: Path) -> None:
    with domains.lease(9):
        run = subprocess.run(
            [sys.executable, "-m", "formation_bringup.cli", "launch", str(ROOT / "scenarios" / "phase1.yaml"),
             "--domain", "9", "--out", str(tmp_path / "run")],
            capture_output=True, text=True, timeout=60, env={**os.environ, "FORMATION_DOMAIN_LOCKS": str(tmp_path)},
        )  # fmt: skip
    assert run.returncode == 2, run.stderr
    assert f"ROS_DOMAIN_ID 9 is in use by process {os.getpid()}" in run.stderr
    assert "Traceback" not in run.stderr and not (tmp_path / "run").exists()
