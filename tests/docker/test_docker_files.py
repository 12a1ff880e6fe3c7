"""Static checks of docker/ (no Docker engine needed): the files agree with the repository.

* Dockerfile: ``FROM ros:jazzy-ros-base``; installs setup.sh's prerequisites; copies the repo
  and runs ``ros2_ws/setup.sh`` with ``/opt/ros/jazzy`` sourced; its entry point sources
  ``ros2_ws/activate.sh``; the ignore file keeps host build outputs out of the context.
* compose.secure.yaml: the same swarm with signed messages and SROS2 (full installs): each
  container runs what ``formation launch --sros2`` starts for its process and mounts only its own
  keys and enclave, which the one-shot ``keys`` service writes.
* compose.yaml: services = planner + virtual_leader + obstacles + one per agent of the default
  scenario (7), each a separate container on the same user-defined network, all in one ROS
  domain taken from ``ROS_DOMAIN_ID``, real-time mode, distinct ``agent_id`` 1..7 and
  namespaces; every command is what ``formation launch --mode realtime`` runs
  (``launch.node_specs``), names an existing module with a ``main`` (or the ``formation``
  entry point and one of its subcommands), and sets only parameters the node declares.
"""

from __future__ import annotations

import itertools
import re
import shlex
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
DOCKER = ROOT / "docker"
DEFAULT_SCENARIO = "scenarios/contrast.yaml"
SWARM = {"planner", "virtual_leader", "obstacles"}
_VAR = re.compile(r"\$\{(\w+)(?::-([^}]*))?\}")


def expand(text: str, env: dict[str, str] | None = None) -> str:
    """Compose's ${VAR:-default} interpolation, with the defaults (or ``env``)."""
    env = env or {}
    return _VAR.sub(lambda m: env.get(m.group(1), m.group(2) or ""), text)


def dockerfile_instructions() -> list[tuple[str, str]]:
    text = (DOCKER / "Dockerfile").read_text()
    joined = re.sub(r"\\\n", " ", text)  # line continuations
    out = []
    for line in joined.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load((DOCKER / "compose.yaml").read_text())


def swarm_services(compose: dict) -> dict[str, dict]:
    return {name: svc for name, svc in compose["services"].items() if not svc.get("profiles")}


def test_dockerfile_base_setup_and_entrypoint():
    ins = dockerfile_instructions()
    assert ins[0] == ("FROM", "ros:jazzy-ros-base"), ins[0]
    runs = [rest for word, rest in ins if word == "RUN"]
    apt = next(r for r in runs if "apt-get install" in r)
    for pkg in ("python3-venv", "python3-pip", "python3-dev", "build-essential", "cmake"):
        assert pkg in apt.split(), pkg
    setup = [r for r in runs if "ros2_ws/setup.sh" in r]
    assert len(setup) == 1, "setup.sh runs once"
    assert re.search(r"source /opt/ros/jazzy/setup\.bash\s*&&\s*bash ros2_ws/setup\.sh", setup[0]), setup[0]
    copies = [rest for word, rest in ins if word == "COPY"]
    workdir = [rest for word, rest in ins if word == "WORKDIR"][-1]
    assert any(c.split() == [".", workdir] for c in copies), "the whole repository is copied to the workdir"
    assert (ROOT / "ros2_ws" / "setup.sh").is_file()
    entry = [rest for word, rest in ins if word == "ENTRYPOINT"]
    assert len(entry) == 1
    script = Path(yaml.safe_load(entry[0])[-1])
    assert script.parent == Path(workdir) / "docker"
    text = (DOCKER / script.name).read_text()
    assert f"source {workdir}/ros2_ws/activate.sh" in text
    assert 'exec "$@"' in text
    env = " ".join(rest for word, rest in ins if word == "ENV")
    assert "FASTDDS_BUILTIN_TRANSPORTS=UDPv4" in env


def test_setup_script_honours_a_system_ros():
    """The Dockerfile relies on setup.sh skipping the ROS wheels when /opt/ros/jazzy is sourced."""
    text = (ROOT / "ros2_ws" / "setup.sh").read_text()
    assert 'if [ "${ROS_DISTRO:-}" = "jazzy" ]' in text
    assert "--system-site-packages" in text
    req = (ROOT / "ros2_ws" / "requirements.txt").read_text()
    assert "--- ros-wheels begin ---" in req and "--- ros-wheels end ---" in req


def test_dockerignore_keeps_host_outputs_out():
    ignored = {line.strip() for line in (DOCKER / "Dockerfile.dockerignore").read_text().splitlines()}
    for path in ("ros2_ws/venv", "ros2_ws/build", "ros2_ws/install", "ros2_ws/log", "ros2_ws/activate.sh"):
        assert path in ignored, path


def test_compose_services_are_the_swarm(compose):
    from formation_core.scenario import load_scenario

    n = load_scenario(ROOT / DEFAULT_SCENARIO).num_agents
    assert n == 7
    services = swarm_services(compose)
    assert set(services) == SWARM | {f"uav{i}" for i in range(1, n + 1)}
    nets = compose["networks"]
    assert len(nets) == 1
    (net_name, net), *_ = nets.items()
    assert (net or {}).get("driver", "bridge") == "bridge" and not (net or {}).get("external")
    domains = set()
    for name, svc in compose["services"].items():
        assert svc.get("networks") == [net_name], name
        assert "network_mode" not in svc, name
        assert svc["image"] == "formation-swarm:jazzy"
        assert svc["build"]["dockerfile"] == "docker/Dockerfile"
        assert (DOCKER / svc["build"]["context"]).resolve() == ROOT
        env = svc["environment"]
        domains.add(env["ROS_DOMAIN_ID"])
        assert _VAR.fullmatch(env["ROS_DOMAIN_ID"]).group(1) == "ROS_DOMAIN_ID", "the domain comes from the env var"
        assert env["FASTDDS_BUILTIN_TRANSPORTS"] == "UDPv4"
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert len(domains) == 1, f"every service in the same domain, got {domains}"
    assert expand(domains.pop()).isdigit()


def _param(argv: list[str], name: str) -> str | None:
    for a, b in itertools.pairwise(argv):
        if a == "-p" and b.startswith(f"{name}:="):
            return b.split(":=", 1)[1]
    return None


def test_agents_have_distinct_ids_and_namespaces(compose):
    services = swarm_services(compose)
    ids, namespaces = [], []
    for name, svc in services.items():
        argv = [expand(a) for a in svc["command"]]
        if name != "obstacles":  # the obstacle server has no time mode
            assert _param(argv, "mode") == "realtime", name
        assert _param(argv, "use_sim_time") == "false", name
        if name.startswith("uav"):
            ids.append(int(_param(argv, "agent_id")))
            namespaces.append(argv[argv.index("-r") + 1])
            assert int(name[3:]) == ids[-1], f"{name} flies agent {ids[-1]}"
    assert sorted(ids) == list(range(1, 8))
    assert sorted(namespaces) == sorted(f"__ns:=/uav{i}" for i in range(1, 8))


def test_commands_are_what_launch_runs(compose):
    """Each swarm service runs launch.node_specs' argv for real time (python -m <module> ...)."""
    from formation_bringup.commands.launch import node_specs

    services = swarm_services(compose)
    workdir = "/formation"
    scenario_in_image = f"{workdir}/{DEFAULT_SCENARIO}"
    specs = {s.name: s.argv for s in node_specs(scenario_in_image, 7, "proposed", "realtime")}
    assert set(specs) == set(services)
    for name, svc in services.items():
        argv = [expand(a) for a in svc["command"]]
        assert argv[0] == "python", name
        assert argv[1:] == specs[name][1:], f"{name}: compose command drifted from launch.node_specs"
        scenario = _param(argv, "scenario")
        assert scenario.startswith(workdir + "/") and (ROOT / scenario[len(workdir) + 1 :]).is_file(), scenario


def _module_file(module: str) -> Path:
    pkg, _, mod = module.partition(".")
    path = ROOT / "src" / pkg / pkg / f"{mod}.py"
    assert path.is_file(), f"python -m {module}: {path} does not exist"
    return path


def _declared(module: str) -> set[str]:
    """The parameters a node module declares: the tables of its package's ``parameters`` module
    (formation_ros.params.node_parameters classes, declared by declare_all)."""
    import dataclasses
    import importlib

    from formation_ros.params import specs

    tables = importlib.import_module(f"{module.split('.')[0]}.parameters")
    classes = [c for c in vars(tables).values() if isinstance(c, type) and dataclasses.is_dataclass(c)]
    return {spec.name for cls in classes for spec in specs(cls)}


def test_commands_exist_and_set_declared_parameters(compose):
    for name, svc in compose["services"].items():
        argv = [expand(a) for a in svc["command"]]
        if argv[0] == "python":
            assert argv[1] == "-m"
            source = _module_file(argv[2]).read_text()
            assert "def main(" in source and '__name__ == "__main__"' in source, argv[2]
            params = [b.split(":=", 1)[0] for a, b in itertools.pairwise(argv) if a == "-p"]
            for p in params:
                if p == "use_sim_time":  # every rclpy node has it
                    continue
                assert p in _declared(argv[2]), f"{name}: {argv[2]} declares no {p!r}"
        elif argv[0] == "formation":
            setup = (ROOT / "src" / "formation_bringup" / "setup.py").read_text()
            assert "formation = formation_bringup.cli:main" in setup
            from formation_bringup.cli import SUBCOMMANDS, build_parser

            assert argv[1] in SUBCOMMANDS, f"{name}: no subcommand {argv[1]!r}"
            build_parser().parse_args(argv[1:])  # the options exist
        else:
            pytest.fail(f"{name}: unexpected command {shlex.join(argv)}")


def test_recorder_service_writes_to_a_mounted_volume(compose):
    rec = compose["services"]["recorder"]
    assert rec["profiles"] == ["record"]
    argv = [expand(a) for a in rec["command"]]
    assert argv[:2] == ["formation", "record"]
    out = argv[argv.index("-o") + 1]
    mounts = [v.split(":") for v in rec["volumes"]]
    assert any(out.startswith(target.rstrip("/") + "/") for _, target in mounts), (out, mounts)
    assert "mode=realtime" in argv


def test_readme_documents_build_run_and_record():
    text = (DOCKER / "README.md").read_text()
    for needle in (
        "docker compose -f docker/compose.yaml build",
        "--profile record",
        "formation record",
        "ROS_DOMAIN_ID",
    ):
        assert needle in text, needle


# ---------------------------------------------------------------- compose.secure.yaml
SECURE_ENV = {"ROS_SECURITY_KEYSTORE": "/keys/sros2", "ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": "Enforce"}


@pytest.fixture(scope="module")
def secure() -> dict:
    return yaml.safe_load((DOCKER / "compose.secure.yaml").read_text())


@pytest.fixture(scope="module")
def keystore(tmp_path_factory) -> Path:
    """What the one-shot keys service writes (the same command, run here): the oracle of the mounts."""
    from formation_bringup.cli import main

    ks = tmp_path_factory.mktemp("secure") / "keys"
    assert main(["keys", "create", str(ks), "--scenario", str(ROOT / DEFAULT_SCENARIO), "--sros2"]) == 0
    return ks


def _mounts(svc: dict) -> dict[str, tuple[str, str]]:
    """target -> (host path relative to docker/, mode) of a service's bind mounts."""
    out = {}
    for v in svc.get("volumes", []):
        host, target, *mode = v.split(":")
        out[target] = (host, mode[0] if mode else "rw")
    return out


def test_secure_compose_is_the_swarm_of_launch_sros2(secure, compose, keystore):
    """Each swarm container runs what ``formation launch --sros2`` starts for its process: the
    node's command with ``--enclave /<node>`` in its --ros-args, the security variables, and
    only its own node's key (FORMATION_KEYS) and enclave mounted, read-only."""
    from formation_bringup.commands.launch import node_specs
    from formation_bringup.security import Sros2Run
    from formation_ros.keys import keys_for_process, load_roster

    assert set(swarm_services(secure)) == set(swarm_services(compose))
    roster = load_roster(keystore)
    run = Sros2Run(keystore / "sros2")  # the enclaves must exist in what the keys service writes
    specs = {s.name: run.apply(s) for s in node_specs("/formation/" + DEFAULT_SCENARIO, 7, "proposed", "realtime")}
    nets = set()
    for name, svc in swarm_services(secure).items():
        argv = [expand(a) for a in svc["command"]]
        assert argv[0] == "python" and argv[1:] == specs[name].argv[1:], f"{name}: drifted from Sros2Run.apply"
        env = {k: expand(str(v)) for k, v in svc["environment"].items()}
        for key, value in SECURE_ENV.items():
            assert env[key] == value, (name, key)
        assert env["FORMATION_ROSTER"] == "/keys/roster.yaml" and env["FORMATION_INSECURE"] == "0"
        (member,) = keys_for_process(name, 7)
        assert env["FORMATION_KEYS"] == f"/keys/private/{member}.pem", name
        enclave = roster.get(member).node.strip("/")
        mounts = _mounts(svc)
        assert set(mounts) == {"/keys/roster.yaml", env["FORMATION_KEYS"], f"/keys/sros2/enclaves/{enclave}"}, name
        for target, (host, mode) in mounts.items():
            assert mode == "ro" and host == "./keys" + target[len("/keys") :], (name, target, host)
            assert (keystore / target[len("/keys/") :]).exists(), (name, target)  # written by the keys service
        nets.add(tuple(svc["networks"]))
        assert _VAR.fullmatch(svc["environment"]["ROS_DOMAIN_ID"]).group(1) == "ROS_DOMAIN_ID"
    assert len(nets) == 1


def test_secure_compose_keys_operator_and_recorder(secure, keystore):
    from formation_bringup.cli import build_parser
    from formation_bringup.security import ENV_SROS2_ENCLAVE
    from formation_bringup.sros2 import OBSERVERS
    from formation_ros.keys import OPERATOR_NODE

    services = secure["services"]
    keys = services["keys"]
    assert keys["profiles"] == ["keys"]
    argv = [expand(a) for a in keys["command"]]
    assert argv[:3] == ["formation", "keys", "create"] and "--sros2" in argv
    build_parser().parse_args(argv[1:])
    assert _mounts(keys) == {"/keys": ("./keys", "rw")} and argv[3] == "/keys"
    operator = services["operator"]
    assert operator["profiles"] == ["operator"]
    assert operator["environment"][ENV_SROS2_ENCLAVE] == OPERATOR_NODE
    assert "/keys/private/operator.pem" in _mounts(operator)
    build_parser().parse_args([expand(a) for a in operator["command"]][1:])
    recorder = services["recorder"]
    assert recorder["profiles"] == ["record"] and recorder["environment"][ENV_SROS2_ENCLAVE] in OBSERVERS
    for name in ("operator", "recorder"):
        for target, (_host, mode) in _mounts(services[name]).items():
            if target.startswith("/keys"):
                assert mode == "ro" and (keystore / target[len("/keys/") :]).exists(), (name, target)
                assert "private" not in target or target.endswith("operator.pem"), (name, target)
    ignored = {line.strip() for line in (DOCKER / "Dockerfile.dockerignore").read_text().splitlines()}
    assert "docker/keys" in ignored  # private keys never reach the image


def test_readme_documents_the_secured_swarm_and_that_it_was_not_run():
    text = " ".join((DOCKER / "README.md").read_text().split())
    for needle in ("docker compose -f docker/compose.secure.yaml run --rm keys", "no Docker daemon", "--enclave"):
        assert needle in text, needle
