"""How ``formation launch`` secures a run: a keystore per run, each process given only its keys.

By default the launcher writes a fresh keystore (``formation_ros.keys``) into a private
temporary directory, gives every process ``FORMATION_ROSTER`` (the public roster) and
``FORMATION_KEYS`` (the private keys of the nodes that process hosts, no others), verifies in
its own monitor with the same roster, copies the roster next to the report (``roster.yaml``:
public keys only, so ``formation analyze`` can verify a bag) and deletes the private keys when
the run ends. ``--keys DIR`` flies with an existing keystore (``formation keys create``; needed
when processes run on other machines, ``--external``, and for ``formation obstacle``, which signs
with its operator key); ``--insecure`` signs and verifies nothing and says so loudly; ``--sros2
DIR`` adds DDS Security on a full install (:class:`Sros2Run`: the ``ROS_SECURITY_*`` variables and
each process's enclave), which this build cannot do: it stops at once with the measured reason.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from formation_ros.auth import ENV_INSECURE, ENV_KEYS, ENV_ROSTER
from formation_ros.keys import (
    OPERATOR,
    ROSTER_FILE,
    KeystoreError,
    create_keystore,
    key_paths,
    keys_for_process,
    load_roster,
    swarm_members,
)

from formation_bringup.processes import ProcessSpec
from formation_ros import auth, names

INSECURE_BANNER = (
    "formation launch: WARNING --insecure: messages are neither signed nor verified; any process on "
    "ROS_DOMAIN_ID={domain} can speak for any node (docs/reliability.md, 'Threat model')"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    p.add_argument(
        "--sros2",
        metavar="DIR",
        default=None,
        help="also DDS Security: the SROS2 keystore DIR (formation keys create KS --sros2 writes KS/sros2; its "
        "KS then signs the messages unless --keys or --insecure); needs a Fast DDS built with security",
    )
    g.add_argument(
        "--insecure",
        action="store_true",
        help="sign and verify nothing (today's behaviour before message authentication; experiments only)",
    )
    g.add_argument(
        "--keys",
        metavar="DIR",
        default=None,
        help="fly with this keystore (formation keys create DIR) instead of a fresh one per run",
    )


@dataclass
class RunKeys:
    """The keystore of one run (None when insecure) and whether the launcher owns it."""

    directory: Path | None
    owned: bool
    num_agents: int

    @property
    def secure(self) -> bool:
        return self.directory is not None

    def environment(self) -> dict[str, str]:
        """What every process (and the launcher's monitor) gets, before its own keys."""
        if self.directory is None:
            return {ENV_INSECURE: "1"}
        return {ENV_ROSTER: str(self.directory / ROSTER_FILE), ENV_INSECURE: "0"}

    def give_keys(self, specs: list[ProcessSpec]) -> list[ProcessSpec]:
        """Each spec with the environment above and the private keys of the nodes it runs."""
        base = self.environment()
        out = []
        for spec in specs:
            env = {**spec.env, **base}
            if self.directory is not None:
                env[ENV_KEYS] = os.pathsep.join(key_paths(self.directory, keys_for_process(spec.name, self.num_agents)))
            out.append(ProcessSpec(spec.name, spec.argv, env))
        return out

    def bag_meta(self) -> dict[str, str]:
        """The roster (public keys) for a recorded bag's custom data (formation_bringup.bag_auth)."""
        if self.directory is None:
            return {}
        from formation_bringup.bag_auth import ROSTER_META, roster_meta

        return {ROSTER_META: roster_meta(self.directory)}

    def keep_roster(self, out_dir: Path) -> None:
        if self.directory is not None:
            out_dir.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(self.directory / ROSTER_FILE, out_dir / ROSTER_FILE)

    def close(self) -> None:
        if self.owned and self.directory is not None:
            shutil.rmtree(self.directory, ignore_errors=True)


def prepare(args: argparse.Namespace, num_agents: int, scenario_name: str, domain: int, plant: str) -> RunKeys:
    """The run's keys from the launch options; KeystoreError (exit 2) for a keystore that does
    not fit the swarm. ``--sros2 KS/sros2`` without ``--keys`` flies with the keystore KS around
    it when it has a roster (``formation keys create KS --sros2``). On this build ``--sros2`` is
    refused earlier, by :func:`refuse_sros2`."""
    if getattr(args, "insecure", False):
        print(INSECURE_BANNER.format(domain=domain), file=sys.stderr)
        return RunKeys(None, False, num_agents)
    bridges = plant == "mavlink"
    keys = getattr(args, "keys", None)
    sros2 = getattr(args, "sros2", None)
    if not keys and sros2 and (Path(sros2).resolve().parent / ROSTER_FILE).exists():
        keys = str(Path(sros2).resolve().parent)  # formation keys create KS --sros2: KS/sros2's own roster
    if keys:
        directory = Path(keys).resolve()
        roster = load_roster(directory)
        # the operator is optional: a keystore without one lets nobody call the swarm's services
        needed = {m.name for m in swarm_members(num_agents, bridges) if m.name != OPERATOR}
        missing = sorted(needed - set(roster.members))
        if missing:
            raise KeystoreError(f"keystore {directory}: roster lacks {', '.join(missing)} (made for another swarm?)")
        return RunKeys(directory, False, num_agents)
    directory = Path(tempfile.mkdtemp(prefix="formation-keys-"))
    create_keystore(directory, swarm_members(num_agents, bridges), scenario=scenario_name, overwrite=True)
    return RunKeys(directory, True, num_agents)


#: What the PyPI Fast DDS answers to ROS_SECURITY_ENABLE=true (measured, docs/reliability.md).
SROS2_UNAVAILABLE = (
    "This Fast DDS version doesn't have the security libraries. Please compile Fast DDS using the -DSECURITY=ON"
)


def dds_security_available() -> bool:
    """Whether this install's Fast DDS has the DDS Security plugins compiled in: a build with
    ``-DSECURITY=ON`` carries the builtin authentication plugin's name in ``libfastrtps``."""
    for directory in (Path(sys.prefix) / "lib", *map(Path, os.environ.get("LD_LIBRARY_PATH", "").split(os.pathsep))):
        lib = directory / "libfastrtps.so"
        if lib.exists():
            try:
                return b"builtin.PKI-DH" in lib.resolve().read_bytes()
            except OSError:
                return False
    return False


def refuse_sros2(directory: str) -> str | None:
    """Why ``--sros2`` cannot run on this install (the measured reason), for the exit-2 message;
    None where the Fast DDS has security."""
    if dds_security_available():
        return None
    return (
        f"--sros2 {directory}: DDS Security is not available with this ROS 2 install: its Fast DDS fails with "
        f"'{SROS2_UNAVAILABLE}' (measured with ROS_SECURITY_ENABLE=true, Enforce and Permissive, and a complete "
        "keystore). Fly with the default signed messages, or use the Docker image of a full ROS 2 install "
        "(docker/README.md)."
    )


#: ROS 2's variables of DDS Security (sros2): where the keystore is, on, and refuse without an enclave.
ENV_SROS2_KEYSTORE = "ROS_SECURITY_KEYSTORE"
ENV_SROS2_ENABLE = "ROS_SECURITY_ENABLE"
ENV_SROS2_STRATEGY = "ROS_SECURITY_STRATEGY"
#: rcl's per-process enclave from the environment: for the processes whose command line is not a
#: node's (the recorder, the view) and the launcher's own monitor.
ENV_SROS2_ENCLAVE = "ROS_SECURITY_ENCLAVE_OVERRIDE"
#: The enclaves of the processes that only watch (formation_bringup.sros2.OBSERVERS).
MONITOR_ENCLAVE = "/formation_monitor"
PROCESS_ENCLAVES = {
    "planner": "/affine_planner",
    "virtual_leader": "/virtual_leader",
    "obstacles": "/obstacle_server",
    "recorder": "/formation_recorder",
    "view": "/formation_view",
}
#: Launcher processes without ROS (the MAVLink simulated vehicles): no enclave.
NO_ROS_PREFIXES = ("vehicle",)


@dataclass
class Sros2Run:
    """DDS Security for a full install (``formation launch --sros2 DIR``): every process gets
    ``ROS_SECURITY_KEYSTORE=DIR``, ``ROS_SECURITY_ENABLE=true``, ``ROS_SECURITY_STRATEGY=Enforce``
    and its enclave, the one of the node it runs (``formation keys create --sros2`` writes one
    per node of the roster, plus the observers'): ``--ros-args --enclave /<node>`` on a node's
    command line, ``ROS_SECURITY_ENCLAVE_OVERRIDE`` for the recorder, the view and the monitor.
    An enclave is per process (rcl's context), so a process hosting several agents or bridges
    (``--agents-per-process`` / ``--bridges-per-process`` other than 1) has none that grants all
    of them: refused (KeystoreError), as is a keystore without the enclave a process needs."""

    keystore: Path

    def environment(self) -> dict[str, str]:
        return {ENV_SROS2_KEYSTORE: str(self.keystore), ENV_SROS2_ENABLE: "true", ENV_SROS2_STRATEGY: "Enforce"}

    def enclave(self, process: str) -> str | None:
        """The enclave of the launcher process ``process`` (None: it does not use ROS)."""
        if process.startswith(NO_ROS_PREFIXES):
            return None
        base, sep, letter = process.rpartition("_")
        if sep and base in ("planner", "virtual_leader") and len(letter) == 1:
            process = base  # a replica: the same node, so the same enclave
        if process in PROCESS_ENCLAVES:
            return PROCESS_ENCLAVES[process]
        for prefix, node in (("uav", names.AGENT_NODE), ("bridge", names.BRIDGE_NODE)):
            rest = process[len(prefix) :]
            if process.startswith(prefix) and rest.isdigit():
                return f"/uav{int(rest)}/{node}"
        raise KeystoreError(
            f"--sros2: process {process} hosts several nodes, and an SROS2 enclave is one per process: "
            "fly with --agents-per-process 1 --bridges-per-process 1"
        )

    def check(self, enclave: str) -> None:
        """KeystoreError unless the keystore holds ``enclave`` (its certificate and permissions)."""
        directory = self.keystore / "enclaves" / enclave.strip("/")
        missing = [
            f for f in ("cert.pem", "key.pem", "permissions.p7s", "governance.p7s") if not (directory / f).exists()
        ]
        if missing:
            raise KeystoreError(
                f"--sros2 {self.keystore}: enclave {enclave} lacks {', '.join(missing)} "
                "(formation keys create DIR --sros2 for this swarm writes it)"
            )

    def apply(self, spec: ProcessSpec) -> ProcessSpec:
        """``spec`` with its enclave: after the first ``--ros-args`` of a node's command line, else
        in the environment (idempotent: a restarted process keeps its one enclave)."""
        enclave = self.enclave(spec.name)
        if enclave is None or "--enclave" in spec.argv or ENV_SROS2_ENCLAVE in spec.env:
            return spec
        self.check(enclave)
        if "--ros-args" in spec.argv:
            at = spec.argv.index("--ros-args") + 1
            return ProcessSpec(spec.name, [*spec.argv[:at], "--enclave", enclave, *spec.argv[at:]], spec.env)
        return ProcessSpec(spec.name, spec.argv, {**spec.env, ENV_SROS2_ENCLAVE: enclave})

    def monitor_environment(self) -> dict[str, str]:
        """The launcher's own process (its monitor's participant), before ``rclpy.init``."""
        self.check(MONITOR_ENCLAVE)
        return {**self.environment(), ENV_SROS2_ENCLAVE: MONITOR_ENCLAVE}


def sros2_run(directory: str) -> Sros2Run:
    """The ``--sros2 DIR`` of a run; KeystoreError when DIR is not an SROS2 keystore."""
    root = Path(directory).resolve()
    if not (root / "enclaves" / "governance.p7s").exists() or not (root / "public" / "ca.cert.pem").exists():
        raise KeystoreError(
            f"--sros2 {root}: not an SROS2 keystore (no enclaves/governance.p7s or public/ca.cert.pem; "
            "formation keys create DIR --sros2 writes one in DIR/sros2)"
        )
    return Sros2Run(root)


def reset_context() -> None:
    """Make this process (the launcher's monitor) re-read the signing environment."""
    auth.configure(None)


def forget(keys: RunKeys) -> None:
    """After a run: drop the run's variables from this process's environment and context."""
    for name in keys.environment():
        os.environ.pop(name, None)
    auth.configure(None)
