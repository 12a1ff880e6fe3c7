"""``formation launch --sros2 DIR`` on a full install: the process specs it would start, without
flying (this build has no DDS Security). The oracle of each process's enclave is the roster:
the node of the key the launcher gives that process (``keys_for_process``), whose enclave
``formation keys create --sros2`` wrote."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest
from formation_bringup.cli import main
from formation_bringup.commands.launch import node_specs
from formation_bringup.processes import ProcessGroup, ProcessSpec
from formation_bringup.security import (
    ENV_SROS2_ENCLAVE,
    RunKeys,
    Sros2Run,
    prepare,
    sros2_run,
)
from formation_ros.keys import KeystoreError, keys_for_process, load_roster

ROOT = Path(__file__).resolve().parents[3]
SCENARIO = ROOT / "scenarios" / "contrast.yaml"  # 7 agents


@pytest.fixture(scope="module")
def keystore(tmp_path_factory) -> Path:
    ks = tmp_path_factory.mktemp("sros2") / "ks"
    assert main(["keys", "create", str(ks), "--agents", "7", "--plant", "mavlink", "--sros2"]) == 0
    return ks


def enclave_of(spec: ProcessSpec) -> str | None:
    """The ``--enclave`` argument of a node's command line (inside its ``--ros-args``)."""
    argv = spec.argv
    if "--enclave" not in argv:
        return None
    at = argv.index("--enclave")
    assert argv[at - 1] == "--ros-args" or "--ros-args" in argv[:at], argv
    return argv[at + 1]


def test_every_node_process_gets_the_security_variables_and_its_own_nodes_enclave(keystore: Path) -> None:
    run = sros2_run(str(keystore / "sros2"))
    assert run.environment() == {
        "ROS_SECURITY_KEYSTORE": str((keystore / "sros2").resolve()),
        "ROS_SECURITY_ENABLE": "true",
        "ROS_SECURITY_STRATEGY": "Enforce",
    }
    roster = load_roster(keystore)
    specs = node_specs(str(SCENARIO), 7, "proposed", "lockstep", replicas=2)
    specs = RunKeys(keystore, False, 7).give_keys(specs)
    secured = [run.apply(s) for s in specs]
    assert len(secured) == 2 + 2 + 1 + 7  # planners, virtual leaders, obstacle server, agents
    for before, spec in zip(specs, secured, strict=True):
        (member,) = keys_for_process(spec.name, 7)  # the one node this process runs
        node = roster.get(member).node
        assert enclave_of(spec) == node, spec.argv
        assert (keystore / "sros2" / "enclaves" / node.strip("/") / "cert.pem").exists()
        # nothing else changed: the enclave is inserted into the node's own --ros-args section
        assert [a for a in spec.argv if a not in ("--enclave", node)] == before.argv
        assert spec.env == before.env
        assert run.apply(spec) == spec  # a restarted process keeps its one enclave
    assert enclave_of(secured[1]) == "/affine_planner"  # planner_b: a replica is the same node


def test_processes_without_a_node_command_line_get_the_enclave_in_the_environment(keystore: Path) -> None:
    run = sros2_run(str(keystore / "sros2"))
    recorder = run.apply(ProcessSpec("recorder", ["python", "-m", "formation_bringup.recorder", "-o", "bag"]))
    assert recorder.env[ENV_SROS2_ENCLAVE] == "/formation_recorder" and recorder.argv[-1] == "bag"
    assert run.monitor_environment()[ENV_SROS2_ENCLAVE] == "/formation_monitor"
    bridge = run.apply(ProcessSpec("bridge4", ["python", "-m", "mavlink_bridge.node", "--ros-args", "-r", "x"]))
    assert enclave_of(bridge) == "/uav4/mavlink_bridge"
    vehicle = ProcessSpec("vehicle4", ["python", "-m", "mavlink_bridge.vehicle"])
    assert run.apply(vehicle) == vehicle  # no ROS in a simulated vehicle


def test_a_process_group_applies_the_enclave_to_every_process_it_starts() -> None:
    seen: list[ProcessSpec] = []
    group = ProcessGroup({}, log=None)
    group.prepare = lambda spec: seen.append(spec) or ProcessSpec(spec.name, ["true"], spec.env)
    group.start(ProcessSpec("view", ["false"]))
    group.procs[0].proc.wait(timeout=10)
    assert [s.name for s in seen] == ["view"] and group.procs[0].proc.returncode == 0  # ran "true"


def test_multi_node_processes_and_foreign_keystores_are_refused_by_name(keystore: Path, tmp_path: Path) -> None:
    run = sros2_run(str(keystore / "sros2"))
    for host in ("agents1-3", "bridges1-7"):
        with pytest.raises(KeystoreError, match="one per process"):
            run.apply(ProcessSpec(host, ["python", "--ros-args"]))
    small = tmp_path / "small"
    assert main(["keys", "create", str(small), "--agents", "2", "--sros2"]) == 0
    with pytest.raises(KeystoreError, match=r"enclave /uav3/agent lacks cert\.pem"):
        sros2_run(str(small / "sros2")).apply(ProcessSpec("uav3", ["python", "--ros-args"]))
    with pytest.raises(KeystoreError, match="not an SROS2 keystore"):
        sros2_run(str(small))  # the message keystore, not its sros2 directory
    assert isinstance(sros2_run(str(small / "sros2")), Sros2Run)


def test_sros2_keystore_brings_its_message_keystore(keystore: Path) -> None:
    args = argparse.Namespace(insecure=False, keys=None, sros2=str(keystore / "sros2"))
    keys = prepare(args, 7, "contrast", 0, "ideal")
    assert keys.directory == keystore.resolve() and not keys.owned  # KS signs, and stays after the run
    from formation_bringup.security import dds_security_available

    if dds_security_available():
        return  # a full install would fly here
    out = keystore.parent / "run"
    code = main(
        ["launch", str(SCENARIO), "--keys", str(keystore), "--sros2", str(keystore / "sros2"), "--out", str(out)]
    )
    assert code == 2 and not out.exists()  # combinable with --keys; on this build refused at once
