"""One swarm per ROS domain on this machine: leases on ROS_DOMAIN_IDs.

Two ``formation launch`` runs in one domain corrupt each other without an error: each one's
virtual leader counts the other's subscribers, and each launcher's monitor gets the other
swarm's transient-local history (the last 100 steps of a finished run arrive at once, so a run
"ends" at its first loop with no step 0 and reports nothing, or reports three steps). A lease
is an exclusive ``flock(2)`` on ``<lock dir>/formation-domains/<domain>.lock``, held while the
run lives and released by the kernel when its process ends, even by SIGKILL, so a crashed run
never leaves a domain taken.

The lock directory is ``$FORMATION_DOMAIN_LOCKS`` or the system's temporary directory: every
user of the machine sees the same leases. A caller that holds the lease itself (a test session
that watches the run's domain) passes ``FORMATION_DOMAIN_HELD=<domain>`` to the launcher.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

#: Environment variable naming a domain the calling process already leases for this run.
HELD_ENV = "FORMATION_DOMAIN_HELD"


class DomainBusy(ValueError):
    """The domain is leased by another live process (``holder``: its pid, when known)."""

    def __init__(self, domain: int, holder: int | None) -> None:
        who = f"process {holder}" if holder else "another process"
        super().__init__(
            f"ROS_DOMAIN_ID {domain} is in use by {who} (another formation run on this machine): "
            "pick another --domain, or leave --domain out to get a free one"
        )
        self.domain = domain
        self.holder = holder


def lock_dir() -> Path:
    """Where the lease files live (created on first use)."""
    base = Path(os.environ.get("FORMATION_DOMAIN_LOCKS") or tempfile.gettempdir())
    path = base / "formation-domains"
    path.mkdir(mode=0o1777, parents=True, exist_ok=True)
    return path


class DomainLease:
    """An exclusive lease on one ROS domain; release it with :meth:`release` or ``with``."""

    def __init__(self, domain: int, fd: int) -> None:
        self.domain = domain
        self._fd: int | None = fd

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the only descriptor drops the flock
            self._fd = None

    def __del__(self) -> None:
        self.release()

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def lease(domain: int) -> DomainLease:
    """Lease ``domain`` or raise :class:`DomainBusy` naming the holder's pid."""
    if not 0 <= domain <= 232:
        raise ValueError(f"--domain: ROS_DOMAIN_ID must be 0..232, got {domain}")
    path = lock_dir() / f"{domain}.lock"
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = None
        with contextlib.suppress(OSError, ValueError):
            holder = int(os.pread(fd, 32, 0).decode().strip() or 0) or None
        os.close(fd)
        raise DomainBusy(domain, holder) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return DomainLease(domain, fd)


def lease_free(candidates: Iterable[int]) -> DomainLease:
    """The first of ``candidates`` nobody leases; ValueError when all are taken."""
    tried = []
    for domain in candidates:
        tried.append(domain)
        with contextlib.suppress(DomainBusy):
            return lease(domain)
    raise ValueError(f"--domain: every candidate ROS_DOMAIN_ID is in use ({len(tried)} tried)")


def lease_for_run(domain: int | None, start: int) -> DomainLease | None:
    """The launcher's lease: ``domain`` itself (None when the caller holds it, see ``HELD_ENV``),
    or, when ``domain`` is None, the first free one of 1..100 from ``start`` on (domains up to
    101 keep every participant's UDP ports below the ephemeral range)."""
    if domain is not None:
        return None if os.environ.get(HELD_ENV) == str(domain) else lease(domain)
    return lease_free(1 + (start + i) % 100 for i in range(100))
