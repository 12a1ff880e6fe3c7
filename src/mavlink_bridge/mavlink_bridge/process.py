"""Run a MAVLink vehicle (or any line-logging program) as a child process and watch its stdout. ROS-free.

Used by the tests and by launchers: :class:`VehicleProcess` starts
``python -m mavlink_bridge.vehicle`` (or ``formation vehicle``) on ``udp:127.0.0.1:0``, reads
the free port the vehicle picked from its first log line (no port race), keeps every stdout
line, and stops the process it started (SIGTERM, then SIGKILL) — and only that one.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence

LISTEN_RE = re.compile(r"listening on udp:([0-9.]+):(\d+)")


class ProcessError(RuntimeError):
    """The child exited early or did not print what was expected in time (the message quotes its output)."""


class LoggedProcess:
    """A child process whose combined stdout/stderr lines are collected by a reader thread."""

    def __init__(
        self,
        cmd: Sequence[str],
        *,
        env: dict[str, str] | None = None,
        cwd: str | None = None,
        new_session: bool = False,
    ) -> None:
        """``new_session``: start the child in a session of its own, as ``formation launch`` does."""
        self.cmd = list(cmd)
        self.env = env
        self.cwd = cwd
        self.new_session = new_session
        self.proc: subprocess.Popen[str] | None = None
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self._reader: threading.Thread | None = None

    def start(self) -> LoggedProcess:
        self.proc = subprocess.Popen(
            self.cmd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            bufsize=1,
            env=self.env,
            cwd=self.cwd,
            start_new_session=self.new_session,
        )
        self._reader = threading.Thread(target=self._read, name=f"reader-{self.proc.pid}", daemon=True)
        self._reader.start()
        return self

    def _read(self) -> None:
        assert self.proc is not None and self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    @property
    def output(self) -> str:
        with self._cond:
            return "\n".join(self.lines)

    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def wait_for(self, pattern: str | re.Pattern[str], timeout: float, start: int = 0) -> re.Match[str]:
        """First output line (from index ``start``) matching ``pattern``.

        Raises:
            ProcessError: on timeout or when the process exits first; quotes the output.
        """
        regex = re.compile(pattern) if isinstance(pattern, str) else pattern
        deadline = time.monotonic() + timeout
        index = start
        with self._cond:
            while True:
                while index < len(self.lines):
                    match = regex.search(self.lines[index])
                    if match:
                        return match
                    index += 1
                remaining = deadline - time.monotonic()
                reader_done = self._reader is not None and not self._reader.is_alive()
                if remaining <= 0 or (reader_done and index >= len(self.lines)):
                    break
                self._cond.wait(min(remaining, 0.1))
        exited = self.proc is not None and self.proc.poll() is not None
        state = f"exited with code {self.proc.returncode}" if exited and self.proc is not None else "running"
        tail = "\n".join(self.lines[-30:])
        raise ProcessError(
            f"{' '.join(self.cmd)}: no line matching {regex.pattern!r} within {timeout:g} s ({state}); output:\n{tail}"
        )

    def count(self, pattern: str) -> int:
        regex = re.compile(pattern)
        with self._cond:
            return sum(1 for line in self.lines if regex.search(line))

    def stop(self, timeout: float = 5.0) -> int | None:
        """SIGTERM (SIGINT for ROS nodes works too), then SIGKILL after ``timeout``; returns the exit code."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout)
        if self._reader is not None:
            self._reader.join(timeout)
        return self.proc.returncode

    def __enter__(self) -> LoggedProcess:
        return self.start() if self.proc is None else self

    def __exit__(self, *exc: object) -> None:
        self.stop()


class VehicleProcess(LoggedProcess):
    """``python -m mavlink_bridge.vehicle --listen udp:127.0.0.1:0 ARGS`` (or another command); knows its port.

    Args:
        args: extra vehicle options (``--sysid``, ``--initial``, ``--signing-key`` ...).
        command: the program, default ``[sys.executable, "-m", "mavlink_bridge.vehicle"]``
            (e.g. ``["formation", "vehicle"]``).
        duration: the vehicle exits on its own after this many seconds (a leak guard).
    """

    def __init__(
        self,
        args: Sequence[str] = (),
        *,
        command: Sequence[str] | None = None,
        duration: float = 120.0,
        env: dict[str, str] | None = None,
        startup_timeout: float = 15.0,
    ) -> None:
        base = list(command) if command else [sys.executable, "-m", "mavlink_bridge.vehicle"]
        super().__init__(
            [*base, "--listen", "udp:127.0.0.1:0", "--duration", f"{duration:g}", *args],
            env=env if env is not None else dict(os.environ),
        )
        self.startup_timeout = startup_timeout
        self.host = "127.0.0.1"
        self.port = 0

    def start(self) -> VehicleProcess:
        super().start()
        try:
            match = self.wait_for(LISTEN_RE, self.startup_timeout)
        except ProcessError:
            self.stop()
            raise
        self.host, self.port = match.group(1), int(match.group(2))
        return self

    def __enter__(self) -> VehicleProcess:
        return self.start() if self.proc is None else self

    @property
    def url(self) -> str:
        """Where a client sends to: ``udpout:HOST:PORT``."""
        return f"udpout:{self.host}:{self.port}"

    def stats(self) -> dict[str, int]:
        """Counters of the vehicle's last ``stats:`` log line (empty before the first)."""
        with self._cond:
            lines = [line for line in self.lines if " stats: " in line]
        if not lines:
            return {}
        fields = lines[-1].split(" stats: ", 1)[1].split()
        return {k: int(v) for k, v in (f.split("=", 1) for f in fields)}
