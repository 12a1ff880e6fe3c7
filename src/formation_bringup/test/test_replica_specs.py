"""``formation launch --replicas N``: the processes, their ranks, their keys (no ROS run)."""

from __future__ import annotations

from formation_bringup.commands.launch import node_specs
from formation_ros.keys import keys_for_process


def _param(argv: list[str], name: str) -> str | None:
    values = [a.split(":=", 1)[1] for a in argv if a.startswith(f"{name}:=")]
    return values[-1] if values else None


def test_one_replica_is_the_single_nodes_without_replica_parameters() -> None:
    specs = {s.name: s.argv for s in node_specs("s.yaml", 7, "proposed", "lockstep", observers=1)}
    assert {"planner", "virtual_leader"} <= specs.keys()
    assert not any(name.endswith("_b") for name in specs)
    for argv in (specs["planner"], specs["virtual_leader"]):
        assert _param(argv, "replicas") is None and _param(argv, "replica") is None
    # 7 agents + the planner + the monitor, as before replication
    assert _param(specs["virtual_leader"], "wait_for_subscribers") == "9"


def test_three_replicas_are_ranked_and_the_clock_waits_for_every_listener() -> None:
    specs = {s.name: s.argv for s in node_specs("s.yaml", 7, "proposed", "lockstep", observers=1, replicas=3)}
    for base in ("planner", "virtual_leader"):
        names = [base, f"{base}_b", f"{base}_c"]
        assert all(n in specs for n in names), sorted(specs)
        assert [_param(specs[n], "replica") for n in names] == ["0", "1", "2"]
        assert {_param(specs[n], "replicas") for n in names} == {"3"}
    # 7 agents + 3 planners + 3 virtual leaders (each hears the others) + the monitor
    assert {_param(specs[n], "wait_for_subscribers") for n in specs if n.startswith("virtual_leader")} == {"14"}


def test_a_replica_holds_its_first_ones_key_and_no_other() -> None:
    assert keys_for_process("planner_b", 7) == ["affine_planner"]
    assert keys_for_process("virtual_leader_c", 7) == ["virtual_leader"]
    assert keys_for_process("obstacles_b", 7) == []
    assert keys_for_process("planner_bb", 7) == []
    assert keys_for_process("uav3", 7) == ["uav3"]


def test_pause_is_a_stop_then_a_continue_and_bad_items_name_the_option() -> None:
    import signal

    import pytest
    from formation_bringup.commands.launch import _parse_pauses, signal_events

    known = ["planner", "virtual_leader", "virtual_leader_b"]
    pauses = _parse_pauses(["virtual_leader@4+3"], known)
    assert pauses == [("virtual_leader", 4.0, 3.0)]
    assert signal_events([("planner", 5.0)], pauses) == [
        ("virtual_leader", 4.0, signal.SIGSTOP),
        ("planner", 5.0, signal.SIGKILL),
        ("virtual_leader", 7.0, signal.SIGCONT),
    ]
    for bad in ("virtual_leader@4", "virtual_leader@4+0", "virtual_leader@-1+2", "virtual_leader@x+1"):
        with pytest.raises(ValueError, match=r"--pause: .*SECONDS"):
            _parse_pauses([bad], known)
    with pytest.raises(ValueError, match="--pause: no process 'uav9'"):
        _parse_pauses(["uav9@1+1"], known)


def test_real_time_through_mavlink_the_clock_also_waits_for_every_bridge_process() -> None:
    """Each bridge process releases its aircraft on the clock's first sample (one subscription per
    process, mavlink_bridge.clock_start): the clock must not start before all of them match, or
    one hears it late and its aircraft leave late. Lockstep bridges do not subscribe; nothing
    does on the ideal plant."""

    def waited(mode: str, plant: str, bridges_per_process: int = 0) -> str | None:
        specs = node_specs(
            "s.yaml", 7, "proposed", mode, plant=plant, observers=1, bridges_per_process=bridges_per_process
        )
        return _param({s.name: s.argv for s in specs}["virtual_leader"], "wait_for_subscribers")

    # 7 agents + the planner + the monitor, + 1 bridge host of 7 / 7 bridges / 3 hosts (3 + 3 + 1)
    assert waited("realtime", "mavlink") == "10"
    assert waited("realtime", "mavlink", bridges_per_process=1) == "16"
    assert waited("realtime", "mavlink", bridges_per_process=3) == "12"
    assert waited("lockstep", "mavlink") == "9"
    assert waited("realtime", "ideal") == "9"
