"""formation_core.priority: the priority a process claims is the one the scheduler applies.

Oracles: the kernel's own view (``getpriority``, ``/proc/PID/autogroup``) and the CPU each of
two busy processes actually gets when they share one core. The share test lowers the priority
(nice 19) rather than raising it, so that it never starves another job of the machine.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest
from formation_core.priority import autogroup_nice, autogroups_enabled

needs_autogroups = pytest.mark.skipif(not autogroups_enabled(), reason="the kernel has no session autogroups")

#: A child that claims ``nice`` (None: claims nothing), pinned to one CPU, then spins for
#: ``seconds`` and prints the claim's message, its nice, its autogroup nice and its CPU time.
CHILD = textwrap.dedent(
    """
    import json, os, sys, time
    from formation_core.priority import autogroup_nice, claim_priority
    nice, cpu, seconds = json.loads(sys.argv[1])
    os.sched_setaffinity(0, {cpu})
    why = claim_priority(nice, "test") if nice is not None else None
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass
    print(json.dumps([why, os.getpriority(os.PRIO_PROCESS, 0), autogroup_nice(), time.process_time()]))
    """
)


def _start(nice: int | None, seconds: float, new_session: bool, cpu: int) -> subprocess.Popen[str]:
    import json

    return subprocess.Popen(
        [sys.executable, "-c", CHILD, json.dumps([nice, cpu, seconds])],
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=new_session,
    )


def _result(proc: subprocess.Popen[str]) -> list:
    import json

    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0
    return json.loads(out)


def _cpu() -> int:
    return max(os.sched_getaffinity(0))


@needs_autogroups
def test_a_session_leader_sets_its_autogroup_and_gets_the_cpu_share_of_its_nice() -> None:
    """Two busy processes on one core, each leading its own session (as ``formation launch``
    starts them): the one that claims nice 19 gets a small share, as the nice says (without the
    autogroup nice the two sessions would share the core evenly, whatever the process nice)."""
    low = _start(19, 1.5, True, _cpu())
    other = _start(None, 1.5, True, _cpu())
    why, nice, group, low_cpu = _result(low)
    _, _, other_group, other_cpu = _result(other)
    assert why is None and nice == 19 and group == 19 and other_group == 0
    assert low_cpu < 0.3 * other_cpu, (low_cpu, other_cpu)


@needs_autogroups
def test_inside_a_shared_session_only_the_process_nice_changes_and_the_claim_says_why() -> None:
    """A process that does not lead its session (started from a terminal) must not change the
    session's autogroup: that would re-prioritise the shell and all its jobs."""
    before = autogroup_nice()
    why, nice, group, _ = _result(_start(5, 0.0, False, _cpu()))
    assert nice == 5 and group == before == autogroup_nice()
    assert why is not None and "only against the processes of its own session" in why and "setsid" in why


def test_a_host_of_k_nodes_claims_the_weight_of_k_processes() -> None:
    """nice_for_shares against the kernel's weight table: the chosen nice's weight is the
    nearest (as a ratio) to K nice-0 weights, within the table's 1.25x step."""
    from formation_core.priority import WEIGHTS, nice_for_shares

    assert nice_for_shares(1) == 0 and nice_for_shares(7) == -9 and nice_for_shares(1000) == -20
    for k in range(1, 80):
        nice = nice_for_shares(k)
        ratio = WEIGHTS[nice + 20] / (k * WEIGHTS[20])
        assert 1 / 1.13 < ratio < 1.13, (k, nice, ratio)
    with pytest.raises(ValueError, match="shares"):
        nice_for_shares(0)
