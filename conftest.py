"""Test-session set-up shared by every package's test/ folder and the cross-package tests/.

* Isolation: the session gets a leased ROS domain of its own (formation_bringup.domains; with
  pytest-xdist, every worker a slice of the domain range, ``FORMATION_TEST_DOMAINS=LO-HI`` or
  1..100), loopback-only discovery and UDP only without shared memory
  (formation_bringup.isolation), for the test process itself and every process it starts.
* Real-time flights (marker ``realtime``) run alone: with pytest-xdist, the other workers wait
  at their next test while one flies (:func:`machine_share`). A real-time swarm's accuracy and
  clearances depend on getting its CPU on time; beside another worker's lockstep swarm or batch
  sweep on 2 cores its ticks arrive late, and the test would measure the neighbour.
* Leased domains for tests that start ROS processes themselves: the ``ros_domain`` fixture.
* Clean-up check: at the end of the session, a ``fastrtps_port*`` segment of /dev/shm of one of
  the session's domains, created during the session, that no live process maps, or a live
  process started by the session (it carries ``FORMATION_TEST_SESSION`` in its environment),
  fails the run; the processes are killed.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import signal
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

SESSION_ENV = "FORMATION_TEST_SESSION"
SHM = Path("/dev/shm")


def _worker_slice(text: str) -> str:
    """``LO-HI`` (or 1-100) cut into PYTEST_XDIST_WORKER_COUNT slices: this worker's one."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    lo, _, hi = (text or "1-100").partition("-")
    lo_i, hi_i = int(lo), int(hi)
    if not worker.startswith("gw"):
        return f"{lo_i}-{hi_i}"
    index, count = int(worker[2:]), int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    size = (hi_i - lo_i + 1) // count
    if size < 1:
        raise pytest.UsageError(f"FORMATION_TEST_DOMAINS={text}: fewer domains than xdist workers ({count})")
    start = lo_i + index * size
    return f"{start}-{start + size - 1}"


def _isolate_session() -> object:
    from formation_bringup.domains import DomainBusy, lease, lease_free
    from formation_bringup.isolation import isolate_this_process

    os.environ["FORMATION_TEST_DOMAINS"] = _worker_slice(os.environ.get("FORMATION_TEST_DOMAINS", ""))
    lo, _, hi = os.environ["FORMATION_TEST_DOMAINS"].partition("-")
    domains = range(int(lo), int(hi) + 1)
    held = None
    wanted = os.environ.get("ROS_DOMAIN_ID", "")
    if wanted.isdigit() and int(wanted) in domains:
        try:
            held = lease(int(wanted))
        except DomainBusy:
            held = None
    if held is None:
        start = os.getpid() % len(domains)
        held = lease_free(domains[(start + i) % len(domains)] for i in range(len(domains)))
    isolate_this_process(held.domain)
    os.environ[SESSION_ENV] = str(os.getpid())
    return held


_SESSION_LEASE = _isolate_session()
_SHM_BEFORE = {p.name for p in SHM.glob("*fastrtps*")} if SHM.is_dir() else set()


def _session_processes() -> list[int]:
    mark = f"{SESSION_ENV}={os.getpid()}".encode()
    out = []
    for environ in Path("/proc").glob("[0-9]*/environ"):
        pid = int(environ.parent.name)
        if pid == os.getpid():
            continue
        try:
            if mark in environ.read_bytes().split(b"\0") and not _own_helper(pid):
                out.append(pid)
        except OSError:
            continue
    return out


def _own_helper(pid: int) -> bool:
    """A helper of this pytest process itself that ends with it: multiprocessing's resource
    tracker (started by a test's process pool or Dask cluster in this process)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False
    ppid = int(stat.rsplit(")", 1)[1].split()[1])
    return ppid == os.getpid() and b"multiprocessing.resource_tracker" in cmdline


def _ours(name: str) -> bool:
    """Whether a Fast DDS segment belongs to one of the session's domains: its name carries the
    RTPS port (formation_bringup.shm.domain_of); the machine is shared, and other users'
    processes leave segments of their own domains."""
    from formation_bringup.shm import domain_of

    return domain_of(name) in _leased_domains()


_LOCK = re.compile(r"formation-domains/(\d+)\.lock$")


def _leased_domains() -> set[int]:
    """The domains this pytest process holds a lease on (formation_bringup.domains: an open,
    flock'ed ``formation-domains/<D>.lock``): its session domain and its launches'. Tests that
    still pick a domain from their pid (not leased) are not judged by the segment check."""
    out = set()
    for fd in Path("/proc/self/fd").iterdir():
        with contextlib.suppress(OSError):
            match = _LOCK.search(os.readlink(fd))
            if match:
                out.add(int(match.group(1)))
    return out


def leftovers() -> tuple[list[str], list[int]]:
    """Shared-memory segments of the session's domains, new since it began, that no live process
    maps (Fast DDS removes its own on a clean exit; a SIGKILLed participant leaves them), and the
    live processes of this session."""
    new = {p.name for p in SHM.glob("*fastrtps*") if _ours(p.name)} - _SHM_BEFORE if SHM.is_dir() else set()
    if new:
        from formation_bringup.shm import mapped_segments

        mapped = mapped_segments()
        new = {n for n in new if n not in mapped and n.removeprefix("sem.") not in mapped}
    return sorted(new), _session_processes()


#: Test files that fly multi-process swarms or depend on wall-clock timing: with pytest-xdist
#: (``--dist loadgroup``) they all run on one worker, one after the other, never beside each other.
FLIGHT_FILES = (
    "tests/ros/test_distributed.py",
    "tests/ros/test_leader_loss.py",
    "tests/ros/test_ground_faults.py",
    "tests/ros/test_ground_replicas.py",
    "tests/ros/test_introspection.py",
    "tests/ros/test_agent_host.py",
    "tests/mavlink/",
    "tests/bags/",
    "tests/netns/",
    "tests/view/",
    "tests/adversarial/",
    "src/formation_bringup/test/test_cli_sweep.py",
    "src/mavlink_bridge/test/test_bridge_node.py",
    "src/mavlink_bridge/test/test_sitl.py",
    "src/mavlink_bridge/test/test_fleet.py",
    "src/obstacle_server/test/test_obstacle_server.py",
    "src/formation_ros/test/test_run.py",
)
ROOT = Path(__file__).resolve().parent


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Put the :data:`FLIGHT_FILES` tests into one xdist group ("flights")."""
    for item in items:
        try:
            rel = Path(str(item.path)).resolve().relative_to(ROOT).as_posix()
        except ValueError:
            continue
        if rel.startswith(FLIGHT_FILES):
            item.add_marker(pytest.mark.xdist_group("flights"))


@contextlib.contextmanager
def machine_share(exclusive: bool) -> Iterator[None]:
    """This xdist run's CPU: shared by ordinary tests, held alone by a real-time one.

    A readers-writer lock on two ``flock(2)`` files of the run (``PYTEST_XDIST_TESTRUNUID``): a
    test takes the lock shared, a ``realtime`` test exclusive; everyone passes the turnstile
    first, which the exclusive holder keeps, so a waiting real-time test is not starved by the
    other workers' stream of short tests. Without xdist there is nobody to wait for."""
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID")
    if not run:
        yield
        return
    base = Path(tempfile.gettempdir()) / f"formation-tests-{run}"
    with open(f"{base}.turnstile", "a") as gate, open(f"{base}.cpu", "a") as cpu:
        fcntl.flock(gate, fcntl.LOCK_EX)
        try:
            fcntl.flock(cpu, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        finally:
            if not exclusive:
                fcntl.flock(gate, fcntl.LOCK_UN)
        yield  # closing the files drops both locks


@pytest.fixture(autouse=True)
def _cpu_share(request: pytest.FixtureRequest) -> Iterator[None]:
    """Every test holds its share of the machine (:func:`machine_share`)."""
    with machine_share(exclusive=request.node.get_closest_marker("realtime") is not None):
        yield


@pytest.fixture(scope="session")
def machine_alone():
    """For a session-scoped fixture that flies in wall-clock time (set up before any test's own
    share): ``with machine_alone(): ...`` holds the machine alone (:func:`machine_share`)."""
    return lambda: machine_share(exclusive=True)


@pytest.fixture
def ros_domain() -> Iterator[int]:
    """A ROS domain of this session's range (``FORMATION_TEST_DOMAINS``), leased for the test
    (formation_bringup.domains): no other run on the machine, nor another test, flies in it.
    A ``formation`` command given ``--domain`` must also get ``FORMATION_DOMAIN_HELD``."""
    from formation_bringup.domains import lease_free

    lo, _, hi = os.environ["FORMATION_TEST_DOMAINS"].partition("-")
    domains = range(int(lo), int(hi) + 1)
    start = (os.getpid() + time.monotonic_ns() // 1000) % len(domains)
    with lease_free(domains[(start + i) % len(domains)] for i in range(len(domains))) as held:
        yield held.domain


@pytest.fixture(scope="session", autouse=True)
def nothing_left_behind():
    """Fails the session when it leaves /dev/shm entries or processes (see the module docstring)."""
    yield
    deadline = time.monotonic() + 5.0  # processes being stopped by the last test's teardown
    shm, procs = leftovers()
    while procs and time.monotonic() < deadline:
        time.sleep(0.2)
        shm, procs = leftovers()
    names = {}
    for pid in procs:
        with contextlib.suppress(OSError):
            names[pid] = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()[:160]
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    if shm or procs:
        pytest.fail(
            f"the test session left behind: /dev/shm entries {shm[:20]}{' ...' if len(shm) > 20 else ''} "
            f"({len(shm)}), processes {names or procs} (killed)",
            pytrace=False,
        )
