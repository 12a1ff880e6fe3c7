"""Start, watch and stop a group of OS processes (the project's stand-in for ros2 launch).

Each process runs in its own session (process group), its output is streamed line by line with
a ``[name]`` prefix, a process that dies is reported with its exit status, and stopping escalates
SIGINT -> SIGTERM -> SIGKILL per group after a grace period, so no stray process survives.
On Linux every child also gets SIGTERM from the kernel if the launcher itself dies (even by
SIGKILL: ``PR_SET_PDEATHSIG``), so a killed launcher leaves no orphaned swarm behind.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TextIO

#: prctl(2) option: the signal a child gets when its parent dies (Linux).
PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """preexec_fn of every child: SIGTERM when the launcher dies (no-op where prctl is missing)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        pass


@dataclass
class ProcessSpec:
    """One process to start: a name for its log prefix, its argv and extra environment."""

    name: str
    argv: list[str]
    env: dict[str, str] = field(default_factory=dict)


@dataclass
class Managed:
    spec: ProcessSpec
    proc: subprocess.Popen
    reader: threading.Thread
    reported: bool = False


class ProcessGroup:
    """The processes of one run.

    Args:
        env: base environment of every process.
        log: where prefixed output goes (None: discard).
        quiet_patterns: substrings of lines not to echo (still counted).

    ``prepare`` (set after construction, None by default): applied to every spec before it starts
    (``formation launch --sros2``: each process's enclave, formation_bringup.security.Sros2Run).
    """

    def __init__(self, env: dict[str, str], log: TextIO | None = sys.stderr, echo: Callable[[str], bool] | None = None):
        self.env = env
        self.log = log
        self.echo = echo or (lambda line: True)
        self.procs: list[Managed] = []
        self._lock = threading.Lock()
        self.deaths: list[tuple[str, int]] = []
        self.prepare: Callable[[ProcessSpec], ProcessSpec] | None = None

    def _pump(self, name: str, stream) -> None:
        for raw in iter(stream.readline, b""):
            line = raw.decode(errors="replace").rstrip()
            if self.log is not None and self.echo(line):
                with self._lock:
                    print(f"[{name}] {line}", file=self.log, flush=True)
        stream.close()

    def start(self, spec: ProcessSpec) -> Managed:
        if self.prepare is not None:
            spec = self.prepare(spec)
        env = dict(self.env)
        env.update(spec.env)
        proc = subprocess.Popen(
            spec.argv,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
        )
        reader = threading.Thread(target=self._pump, args=(spec.name, proc.stdout), daemon=True)
        reader.start()
        managed = Managed(spec, proc, reader)
        self.procs.append(managed)
        return managed

    def start_all(self, specs: Sequence[ProcessSpec]) -> None:
        for spec in specs:
            self.start(spec)

    def poll(self) -> list[tuple[str, int]]:
        """Newly exited processes as (name, exit status); each reported once."""
        out = []
        for m in self.procs:
            code = m.proc.poll()
            if code is not None and not m.reported:
                m.reported = True
                out.append((m.spec.name, code))
                self.deaths.append((m.spec.name, code))
        return out

    def running(self) -> list[str]:
        return [m.spec.name for m in self.procs if m.proc.poll() is None]

    def find(self, name: str) -> Managed:
        """The newest process started as ``name`` (a restarted one replaces its dead predecessor)."""
        for m in reversed(self.procs):
            if m.spec.name == name:
                return m
        raise KeyError(name)

    def signal(self, name: str, sig: int) -> None:
        m = self.find(name)
        if m.proc.poll() is None:
            os.killpg(m.proc.pid, sig)

    def stop(
        self, grace: float = 5.0, term_grace: float = 3.0, last: tuple[str, ...] = (), drain: float = 0.5
    ) -> dict[str, int]:
        """SIGINT every group, then SIGTERM, then SIGKILL; returns each process's exit status.

        The processes named in ``last`` (the spectators: recorder, view) are stopped the same
        way after every other one has exited, and ``drain`` seconds later: what the swarm
        published up to its end (a lockstep agent re-sends its last state until it stops) is
        still recorded and served."""
        first = [m for m in self.procs if m.spec.name not in last]
        spectators = [m for m in self.procs if m.spec.name in last]
        self._stop_these(first, grace, term_grace)
        if spectators and any(m.proc.poll() is None for m in spectators):
            if first:
                time.sleep(drain)
            self._stop_these(spectators, grace, term_grace)
        for m in self.procs:
            with contextlib.suppress(ProcessLookupError, PermissionError):  # strays of an exited process
                os.killpg(m.proc.pid, signal.SIGKILL)
            m.proc.wait()
            m.reader.join(timeout=2.0)
        return {m.spec.name: m.proc.returncode for m in self.procs}

    @staticmethod
    def _stop_these(procs: list[Managed], grace: float, term_grace: float) -> None:
        for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, term_grace), (signal.SIGKILL, 5.0)):
            alive = [m for m in procs if m.proc.poll() is None]
            if not alive:
                break
            for m in alive:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(m.proc.pid, sig)
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and any(m.proc.poll() is None for m in alive):
                time.sleep(0.05)
