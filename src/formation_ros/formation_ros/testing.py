"""Helpers of the node packages' tests: a node under test and a probe node in one process
(:func:`node_under_test`), or node processes and a probe node of the test process
(:func:`probe_processes`).

Not used by any node. The probe publishes the inputs a node reads and records what it
publishes, over real DDS topics (the session's isolated domain), so a test checks messages in
and messages out, with the node's own QoS.
"""

from __future__ import annotations

import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node


@dataclass
class ProcessProbe:
    """Node processes under test (each with its log file) and the test process's probe node,
    spun by its own executor on its own rclpy context."""

    procs: list[tuple[subprocess.Popen, Path]]
    node: Node
    executor: SingleThreadedExecutor
    clients: dict[str, Any] = field(default_factory=dict)

    def spin_until(self, done: Callable[[], bool], timeout: float, every: Callable[[], None] | None = None) -> bool:
        """Spin the probe until ``done()`` (True) or ``timeout`` s (``done()``'s last answer),
        calling ``every`` each round; a process under test that exits fails the test with its log."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if done():
                return True
            for proc, log in self.procs:
                assert proc.poll() is None, f"{log.stem} died (rc {proc.returncode}):\n{log.read_text()}"
            if every is not None:
                every()
            self.executor.spin_once(timeout_sec=0.05)
        return done()

    def call(self, srv_type: Any, name: str, request: Any, timeout: float, before: Callable[[], None] | None = None):
        """The response of service ``name`` to ``request``; ``before`` runs right before the call
        (e.g. signing it). One client per service, kept as a caller keeps it."""
        client = self.clients.get(name)
        if client is None:
            client = self.clients[name] = self.node.create_client(srv_type, name)
        assert self.spin_until(client.service_is_ready, timeout), f"service {name} not available"
        if before is not None:
            before()
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout), f"no response from {name}"
        return future.result()


def start_logged(cmd: list[str], env: dict[str, str], log: Path) -> subprocess.Popen:
    """``cmd`` as a child process, its output into ``log``."""
    with log.open("wb") as out:
        return subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT)


def stop_processes(procs: list[subprocess.Popen], grace: float = 10.0) -> None:
    """SIGINT to every process still running, then wait up to ``grace`` s each, then SIGKILL."""
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for proc in procs:
        try:
            proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@contextmanager
def probe_processes(
    procs: list[tuple[subprocess.Popen, Path]], domain_id: int, probe_name: str = "probe"
) -> Iterator[ProcessProbe]:
    """A :class:`ProcessProbe` over ``procs`` on a context of ``domain_id``; on exit the processes
    are stopped (:func:`stop_processes`) and the probe shut down."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node(probe_name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    probe = ProcessProbe(procs, node, executor)
    try:
        yield probe
    finally:
        stop_processes([proc for proc, _ in probe.procs])
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


@contextmanager
def node_under_test(factory: Callable[[], Node], params: dict[str, object]):
    """``rclpy.init`` with ``params`` as ``--ros-args -p`` overrides, the node, a probe node and
    an executor spinning both; yields ``(node, probe, spin_until)``."""
    args = ["--ros-args"]
    for key, value in params.items():
        args += ["-p", f"{key}:={value}"]
    rclpy.init(args=args)  # the default context: the node classes create their nodes in it
    executor = SingleThreadedExecutor()
    node = probe = None
    try:
        node = factory()
        probe = rclpy.create_node("probe")
        executor.add_node(node)
        executor.add_node(probe)

        def spin_until(done: Callable[[], bool], timeout: float = 20.0) -> bool:
            deadline = time.monotonic() + timeout
            while not done():
                if time.monotonic() > deadline:
                    return False
                executor.spin_once(timeout_sec=0.05)
            return True

        yield node, probe, spin_until
    finally:
        for n in (probe, node):
            if n is not None:
                executor.remove_node(n)
                n.destroy_node()
        executor.shutdown(timeout_sec=0.0)
        rclpy.try_shutdown()
