"""Fast DDS shared-memory segments a killed process left in /dev/shm, found and removed.

The launcher's runs use UDP only (:mod:`formation_bringup.isolation`), but a caller that chose
its own discovery (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` with ``ROS_STATIC_PEERS``, as
the multi-host set-up does) gets rmw_fastrtps's shared-memory transport too, and every process
killed with SIGKILL (``--kill``, the stop escalation) leaves its segments behind: the port
segments ``fastrtps_port<P>`` (``_el`` lock file, ``sem.fastrtps_port<P>_mutex``), whose RTPS
port P = 7400 + 250 domain + offset names the domain, and the participant's own
``fastrtps_<hex>`` segment. A segment is a zombie when no live process maps it (Fast DDS
unlinks its own on a clean exit); ``fastdds shm clean`` does the same on a full install.
"""

from __future__ import annotations

import contextlib
import re
import time
from pathlib import Path

SHM = Path("/dev/shm")
_PORT = re.compile(r"fastrtps_port(\d+)")
#: [s] a segment younger than this may be one a starting participant has not mapped yet
SETTLE = 2.0


def mapped_segments() -> set[str]:
    """Names of the /dev/shm files some live process maps (``/proc/*/maps``)."""
    names = set()
    for maps in Path("/proc").glob("[0-9]*/maps"):
        try:
            text = maps.read_text()
        except OSError:
            continue
        names.update(line.rsplit("/", 1)[-1] for line in text.splitlines() if "/dev/shm/" in line)
    return names


def domain_of(name: str) -> int | None:
    """The ROS domain of a port segment (its RTPS port), or None (not a domain's port)."""
    match = _PORT.search(name)
    if not match or int(match.group(1)) < 7400:
        return None
    return (int(match.group(1)) - 7400) // 250


def _base(name: str) -> str:
    return name.removeprefix("sem.").removesuffix("_mutex").removesuffix("_el")


def zombies(domain: int, since: float) -> list[Path]:
    """Unmapped Fast DDS segments of ``domain``'s ports, and the other unmapped ``fastrtps_*``
    segments created at or after ``since`` (wall clock, s), as the run that started then left
    them; not those younger than :data:`SETTLE` seconds."""
    if not SHM.is_dir():
        return []
    mapped = {_base(n) for n in mapped_segments()}
    now = time.time()
    out = []
    for path in SHM.glob("*fastrtps_*"):
        with contextlib.suppress(OSError):
            created = path.stat().st_mtime
            if _base(path.name) in mapped or now - created < SETTLE:
                continue
            owner = domain_of(path.name)
            if owner == domain or (owner is None and created >= since):
                out.append(path)
    return sorted(out)


def remove_zombies(domain: int, since: float) -> list[str]:
    """Remove :func:`zombies`; the names removed."""
    removed = []
    for path in zombies(domain, since):
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
            removed.append(path.name)
    return removed
