"""Helpers of the node packages' tests: one node under test and a probe node in one process.

Not used by any node. The probe publishes the inputs a node reads and records what it
publishes, over real DDS topics (the session's isolated domain), so a test checks messages in
and messages out, with the node's own QoS.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import contextmanager

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node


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
