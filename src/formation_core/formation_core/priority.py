"""A process's CPU priority, as the Linux scheduler really applies it (ROS-free).

On a kernel with session autogroups (``/proc/sys/kernel/sched_autogroup_enabled`` = 1, the
default of most desktop and many server distributions, and of this project's CI machine), the
scheduler first shares the CPU between *sessions* and only then between the processes of a
session: a process's nice value orders it against the other processes of its own session, and
nothing else. ``formation launch`` starts every node, vehicle and switch in a session of its own
(``start_new_session``), so ``setpriority`` alone changes nothing there. Measured on this
project's two-core machine, four busy processes for 6 s, one at nice -10: each in its own
session, every one got 2.2 s of CPU; all in one session, the nice -10 one got 4.5 s and the
others 1.7 s each. The priority that counts across sessions is the session's autogroup nice
(``/proc/self/autogroup``, sched(7)).

:func:`claim_priority` therefore sets both when this process leads its own session (as the
launcher starts it), and only the process nice otherwise (started from a terminal, the session
is the terminal's: raising it would raise the shell and everything started from it), saying so.
"""

from __future__ import annotations

import os
from pathlib import Path

AUTOGROUP_SWITCH = Path("/proc/sys/kernel/sched_autogroup_enabled")
OWN_AUTOGROUP = Path("/proc/self/autogroup")


def autogroups_enabled(switch: Path = AUTOGROUP_SWITCH) -> bool:
    """Whether the kernel shares the CPU between sessions first (sched(7), "The autogroup feature")."""
    try:
        return switch.read_text().strip() == "1"
    except OSError:
        return False


def autogroup_nice(pid: int | str = "self") -> int | None:
    """The autogroup nice of process ``pid`` (``/proc/PID/autogroup`` reads
    ``/autogroup-N nice K``), or None where the kernel has no autogroups."""
    try:
        text = Path(f"/proc/{pid}/autogroup").read_text()
    except OSError:
        return None
    _, _, value = text.strip().rpartition(" ")
    try:
        return int(value)
    except ValueError:
        return None


def leads_own_session() -> bool:
    """Whether this process is the leader of its session (``setsid``, ``start_new_session``)."""
    return os.getsid(0) == os.getpid()


def claim_priority(nice: int, who: str) -> str | None:
    """Give this process the CPU priority ``nice`` (-20..19) against every other process of the
    machine, as far as the kernel lets it.

    Sets the process nice, and where the kernel groups by session and this process leads its
    own, the session's autogroup nice too. Returns None when both took effect, else one line
    (starting with ``who``) saying what was refused or why the priority counts only inside this
    session; the caller prints it and carries on with the priority it has.
    """
    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    except OSError as exc:
        return f"{who}: could not set nice {nice} ({exc.strerror}): it keeps its priority"
    if not autogroups_enabled():
        return None
    if not leads_own_session():
        return (
            f"{who}: nice {nice} counts only against the processes of its own session (the kernel shares "
            "the CPU between sessions first, sched(7) autogroup): start it with `setsid` for a session of its own"
        )
    try:
        OWN_AUTOGROUP.write_text(f"{nice}\n")
    except OSError as exc:
        return (
            f"{who}: could not set its session's autogroup nice {nice} ({exc.strerror}): its nice counts only "
            "inside its session (sched(7) autogroup)"
        )
    return None
