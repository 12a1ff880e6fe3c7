"""ProcessGroup: a launcher killed with SIGKILL (no chance to clean up) leaves no orphan."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

LAUNCHER = """
import os, sys, time
from formation_bringup.processes import ProcessGroup, ProcessSpec
group = ProcessGroup(dict(os.environ), log=None)
child = group.start(ProcessSpec("sleeper", [sys.executable, "-c", "import time; time.sleep(120)"]))
print(child.proc.pid, flush=True)
time.sleep(120)
"""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux-only")
def test_children_die_with_a_sigkilled_launcher() -> None:
    launcher = subprocess.Popen([sys.executable, "-c", LAUNCHER], stdout=subprocess.PIPE, text=True)
    try:
        child = int(launcher.stdout.readline())
        assert _alive(child)
        os.kill(launcher.pid, signal.SIGKILL)
        launcher.wait(timeout=10)
        deadline = time.monotonic() + 10.0
        while _alive(child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(child), "the child outlived its SIGKILLed launcher"
    finally:
        launcher.kill()
        with_child = locals().get("child")
        if isinstance(with_child, int) and _alive(with_child):
            os.kill(with_child, signal.SIGKILL)
