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

A process that hosts K nodes (``mavlink_bridge.host``'s bridges, ``agent_node.host``'s agents)
would, as K processes, get K shares of a contended machine; as one process at nice 0 it gets
one, and on a slow machine it falls K times behind its peers. :func:`claim_shares` gives it the
nice whose weight is K nice-0 processes' (the kernel's weight table, :data:`WEIGHTS`).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

#: The kernel's CPU weight of each nice value -20..19 (``sched_prio_to_weight`` in
#: kernel/sched/core.c): each step is about 1.25x; nice 0 weighs 1024.
WEIGHTS = (
    88761, 71755, 56483, 46273, 36291, 29154, 23254, 18705, 14949, 11916,
    9548, 7620, 6100, 4904, 3906, 3121, 2501, 1991, 1586, 1277,
    1024, 820, 655, 526, 423, 335, 272, 215, 172, 137,
    110, 87, 70, 56, 45, 36, 29, 23, 18, 15,
)  # fmt: skip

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


def nice_for_shares(shares: int) -> int:
    """The nice whose weight is nearest (as a ratio) to ``shares`` nice-0 processes' (0 for one;
    -9 for 7: 7620 against 7168; at most -20, 86.7 shares)."""
    if shares < 1:
        raise ValueError(f"shares: must be >= 1, got {shares}")
    target = math.log(shares * WEIGHTS[20])
    return min(range(-20, 20), key=lambda nice: abs(math.log(WEIGHTS[nice + 20]) - target))


def claim_shares(shares: int, who: str) -> str | None:
    """:func:`claim_priority` of :func:`nice_for_shares` (``shares`` nodes in this process);
    nothing to do for one."""
    nice = nice_for_shares(shares)
    return None if nice == 0 else claim_priority(nice, who)
