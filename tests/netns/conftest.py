"""Fixtures of the several-hosts tests: network namespaces joined by an emulated switch.

Every topology a test makes is destroyed when the test ends, passed or failed (namespaces,
veth pairs, the switch and any process left inside), so a failing flight leaves nothing behind.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence

import pytest
from netns_topology import Topology


@pytest.fixture
def topology_factory() -> Iterator[Callable[..., Topology]]:
    """``make(hosts, seed=None) -> Topology``; everything made is torn down after the test."""
    made: list[Topology] = []

    def make(hosts: Sequence[str], seed: int | None = None) -> Topology:
        topo = Topology.create(hosts, prefix=f"fns{os.getpid()}x{len(made)}", seed=seed)
        made.append(topo)
        return topo

    try:
        yield make
    finally:
        for topo in made:
            topo.destroy()
