"""Shared pytest set-up for the cross-package tests.

Every test session gets its own ROS domain, loopback-only discovery and UDP transport, so
parallel runs never see each other's topics and a killed process leaves no shared memory
segment behind (see docs/architecture.md, "Isolation").
"""

from __future__ import annotations

import os


def _pick_domain() -> int:
    # Domains 1..101 keep the UDP ports of all participants below 32768 on Linux.
    return 1 + (os.getpid() % 100)


os.environ.setdefault("ROS_DOMAIN_ID", str(_pick_domain()))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
