"""``formation launch --netns NAME=NETNS`` and ``--external NAME``: where each process of
a swarm runs. No root needed: only the argvs are checked (the flights are in test_multihost.py)."""

from __future__ import annotations

import pytest
from formation_bringup.commands.launch import node_specs, place_specs


def _specs():
    return node_specs("/tmp/contrast.yaml", 3, "proposed", "realtime")


def test_netns_prefixes_only_the_named_processes() -> None:
    placed = {s.name: s.argv for s in place_specs(_specs(), ["uav1=fnsX-uav1", "uav3=fnsX-uav3"], [])}
    assert placed["uav1"][:4] == ["ip", "netns", "exec", "fnsX-uav1"]
    assert placed["uav1"][4:] == next(s.argv for s in _specs() if s.name == "uav1")
    assert placed["uav3"][3] == "fnsX-uav3"
    assert placed["planner"][0] != "ip" and placed["uav2"][0] != "ip"  # the launcher's own namespace


def test_external_processes_are_not_started() -> None:
    placed = [s.name for s in place_specs(_specs(), [], ["uav1,uav2", "uav3"])]
    assert placed == ["planner", "virtual_leader", "obstacles"]


@pytest.mark.parametrize(
    ("netns", "external", "match"),
    [(["uav9=ns"], [], "--netns"), (["uav1"], [], "--netns"), (["uav1="], [], "--netns"), ([], ["uav9"], "--external")],
)
def test_unknown_names_are_refused(netns: list[str], external: list[str], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        place_specs(_specs(), netns, external)


def test_the_launcher_spins_the_events_executor_unless_told():
    """Both modes spin the EventsExecutor (docs/architecture.md, "Executors"); a
    FORMATION_EXECUTOR already in the environment wins."""
    from formation_bringup.commands.launch import choose_executor

    default, told = {}, {"FORMATION_EXECUTOR": "single"}
    choose_executor(default)
    choose_executor(told)
    assert default == {"FORMATION_EXECUTOR": "events"}
    assert told == {"FORMATION_EXECUTOR": "single"}
