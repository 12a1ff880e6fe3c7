"""The swarm's keys and roster: who may speak, as whom, on which topics (ROS-free).

A keystore is a directory written by ``formation keys create DIR`` (and by ``formation launch``
for every run unless ``--insecure``)::

    DIR/roster.yaml              public: every node's Ed25519 public key, role, topics and services
    DIR/private/<name>.pem       one PKCS#8 private key per node, mode 0600 (directory 0700)

Each node signs what it publishes with its own private key (``formation_ros.auth``); every
receiver checks the signature against the roster's public key of the claimed sender and that
the sender's role allows the topic. A holder of one agent's key can therefore speak only as
that agent, on that agent's topics. Ed25519 (RFC 8032) through the ``cryptography`` package.

The roster is derived from the launcher's node specs (:func:`swarm_members`): the planner,
the virtual leader, the obstacle server, one agent per UAV and, with ``--plant mavlink``, one
bridge per UAV, each with exactly the topics it publishes (``formation_ros.names``), and the
``operator``, the only member that may call the services the swarm acts on (add / remove
obstacle, set maneuver: ``formation_ros.signed_services``); the launcher gives its key to no
process (``formation obstacle --keys DIR`` loads it).
"""

from __future__ import annotations

import base64
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from formation_ros import names

ROSTER_FILE = "roster.yaml"
PRIVATE_DIR = "private"
ROSTER_VERSION = 1

ROLE_PLANNER = "planner"
ROLE_VIRTUAL_LEADER = "virtual_leader"
ROLE_OBSTACLE_SERVER = "obstacle_server"
ROLE_AGENT = "agent"
ROLE_BRIDGE = "bridge"
#: Whoever edits the flying swarm through its services (``formation obstacle``): publishes nothing.
ROLE_OPERATOR = "operator"
ROLES = (ROLE_PLANNER, ROLE_VIRTUAL_LEADER, ROLE_OBSTACLE_SERVER, ROLE_AGENT, ROLE_BRIDGE, ROLE_OPERATOR)
#: The roster name and ROS node of the operator (the CLI's node when it calls a service).
OPERATOR = "operator"
OPERATOR_NODE = "/formation_operator"
#: The services the swarm acts on: a call must be signed by a member whose ``calls`` lists it
#: (``formation_ros.signed_services``). ``list_obstacles`` only reads and stays unsigned.
SIGNED_SERVICES = (names.ADD_OBSTACLE, names.REMOVE_OBSTACLE, names.SET_MANEUVER)


class KeystoreError(ValueError):
    """A keystore or roster that cannot be used; the message names the file and the reason."""


@dataclass(frozen=True)
class Member:
    """One node of the swarm as the roster lists it.

    Attributes:
        name: roster name, also ``Auth.sender`` (``uav3``, ``affine_planner``, ``bridge3``, ...).
        role: one of :data:`ROLES`.
        node: the fully qualified ROS node name that holds the key (``/uav3/agent``).
        publishes: the topics this node may publish on.
        subscribes: the topics it reads (the SROS2 permissions need them).
        agent_id: the UAV an agent or bridge speaks for (0 for the swarm-wide nodes).
        serves: the services this node offers (the SROS2 permissions need them).
        calls: the services this node may call; a signed call from a member that may not is
            refused (role violation).
    """

    name: str
    role: str
    node: str
    publishes: tuple[str, ...]
    subscribes: tuple[str, ...] = ()
    agent_id: int = 0
    public_key: bytes = field(default=b"", repr=False)  # 32 raw bytes
    serves: tuple[str, ...] = ()
    calls: tuple[str, ...] = ()

    def may_publish(self, topic: str) -> bool:
        return topic in self.publishes

    def may_call(self, service: str) -> bool:
        return service in self.calls


def swarm_members(num_agents: int, bridges: bool = False) -> list[Member]:
    """The nodes ``formation launch`` starts for ``num_agents`` UAVs (with ``bridges``: ``--plant
    mavlink``), with the topics each publishes and reads and the services each offers, and the
    operator, who may call the swarm's services (its key goes to no launched process) — no keys yet."""
    if num_agents < 1:
        raise KeystoreError(f"num_agents: need at least 1 agent, got {num_agents}")
    states = [names.agent_state(j) for j in range(1, num_agents + 1)]
    swarm_in = [*states, names.AGENT_STATES]
    out = [
        Member(
            "affine_planner",
            ROLE_PLANNER,
            f"/{names.PLANNER_NODE}",
            (names.NOMINAL, names.MANEUVER, names.AFFINE, names.METRICS, names.ALARMS),
            (names.VIRTUAL_LEADER, names.OBSTACLES, *swarm_in),
            serves=(names.SET_MANEUVER,),
        ),
        Member(
            "virtual_leader",
            ROLE_VIRTUAL_LEADER,
            f"/{names.VIRTUAL_LEADER_NODE}",
            (names.VIRTUAL_LEADER, names.CLOCK, names.ALARMS),
            (names.MANEUVER, *swarm_in),
        ),
        Member(
            "obstacle_server",
            ROLE_OBSTACLE_SERVER,
            f"/{names.OBSTACLE_SERVER_NODE}",
            (names.OBSTACLES, names.MARKERS, names.ALARMS),
            tuple(swarm_in),
            serves=(names.ADD_OBSTACLE, names.REMOVE_OBSTACLE, names.LIST_OBSTACLES),
        ),
        Member(
            OPERATOR,
            ROLE_OPERATOR,
            OPERATOR_NODE,
            (),
            (names.OBSTACLES, names.ALARMS),
            calls=(*SIGNED_SERVICES, names.LIST_OBSTACLES),
        ),
    ]
    for i in range(1, num_agents + 1):
        inputs = [names.NOMINAL, names.OBSTACLES, names.VIRTUAL_LEADER, names.AFFINE, names.CLOCK, *swarm_in]
        if bridges:
            inputs.append(names.vehicle_state(i))
        out.append(
            Member(
                f"uav{i}",
                ROLE_AGENT,
                f"/uav{i}/{names.AGENT_NODE}",
                (names.agent_state(i), names.agent_command(i), names.AGENT_STATES, names.ALARMS),
                tuple(t for t in inputs if t != names.agent_state(i)),
                agent_id=i,
            )
        )
    if bridges:
        for i in range(1, num_agents + 1):
            out.append(
                Member(
                    f"bridge{i}",
                    ROLE_BRIDGE,
                    f"/uav{i}/{names.BRIDGE_NODE}",
                    (names.vehicle_state(i), names.attitude_setpoint(i), names.ALARMS),
                    (names.agent_command(i), names.CLOCK),
                    agent_id=i,
                )
            )
    return out


@dataclass
class Roster:
    """The public half of a keystore: members by name, and by fully qualified node name."""

    members: dict[str, Member]
    scenario: str = ""

    def __post_init__(self) -> None:
        self.by_node = {m.node: m for m in self.members.values()}

    def get(self, name: str) -> Member | None:
        return self.members.get(name)

    def for_node(self, fully_qualified_name: str) -> Member | None:
        return self.by_node.get(fully_qualified_name)

    def verify(self, sender: str, signature: bytes, data: bytes) -> bool:
        """Whether ``signature`` is ``sender``'s Ed25519 signature of ``data``."""
        member = self.members.get(sender)
        if member is None or len(signature) != 64:
            return False
        try:
            _public(member).verify(signature, data)
        except InvalidSignature:
            return False
        return True


_PUBLIC_CACHE: dict[bytes, Ed25519PublicKey] = {}


def _public(member: Member) -> Ed25519PublicKey:
    key = _PUBLIC_CACHE.get(member.public_key)
    if key is None:
        key = _PUBLIC_CACHE[member.public_key] = Ed25519PublicKey.from_public_bytes(member.public_key)
    return key


def _raw_public(private: Ed25519PrivateKey) -> bytes:
    return private.public_key().public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)


def private_key_path(directory: str | os.PathLike, name: str) -> Path:
    return Path(directory) / PRIVATE_DIR / f"{name}.pem"


def create_keystore(
    directory: str | os.PathLike, members: Sequence[Member], scenario: str = "", overwrite: bool = False
) -> Roster:
    """Write a fresh key pair per member and the roster into ``directory``; returns the roster.

    Private keys are PKCS#8 PEM files created with mode 0600 (never readable by others, not even
    for an instant: ``os.open`` with the mode), the private directory 0700.
    """
    root = Path(directory)
    roster_path = root / ROSTER_FILE
    if roster_path.exists() and not overwrite:
        raise KeystoreError(f"{roster_path}: a keystore already exists there (choose another directory)")
    private_dir = root / PRIVATE_DIR
    private_dir.mkdir(parents=True, exist_ok=True)
    os.chmod(private_dir, 0o700)
    keyed: dict[str, Member] = {}
    for m in members:
        if m.role not in ROLES:
            raise KeystoreError(f"member {m.name}: role {m.role!r} is not one of {ROLES}")
        if m.name in keyed:
            raise KeystoreError(f"member {m.name}: listed twice")
        private = Ed25519PrivateKey.generate()
        pem = private.private_bytes(
            serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
        )
        path = private_key_path(root, m.name)
        if path.exists():
            path.unlink()
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "wb") as fh:
            fh.write(pem)
        keyed[m.name] = Member(**{**m.__dict__, "public_key": _raw_public(private)})
    roster = Roster(keyed, scenario)
    write_roster(roster_path, roster)
    return roster


def write_roster(path: str | os.PathLike, roster: Roster) -> None:
    doc = {
        "version": ROSTER_VERSION,
        "scenario": roster.scenario,
        "scheme": "ed25519",
        "members": [
            {
                "name": m.name,
                "role": m.role,
                "node": m.node,
                "agent_id": m.agent_id,
                "public_key": base64.b64encode(m.public_key).decode(),
                "publishes": list(m.publishes),
                "subscribes": list(m.subscribes),
                "serves": list(m.serves),
                "calls": list(m.calls),
            }
            for m in roster.members.values()
        ],
    }
    Path(path).write_text(yaml.safe_dump(doc, sort_keys=False))


def load_roster(path: str | os.PathLike) -> Roster:
    """Read ``roster.yaml`` (a keystore directory or the file itself); clear errors on bad content."""
    p = Path(path)
    if p.is_dir():
        p = p / ROSTER_FILE
    try:
        text = p.read_text()
    except OSError as exc:
        raise KeystoreError(f"{p}: cannot read the roster ({exc.strerror})") from None
    return parse_roster(text, str(p))


def parse_roster(text: str, p: str = "roster") -> Roster:
    """A roster from its YAML text (``p`` names it in errors)."""
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise KeystoreError(f"{p}: not YAML ({exc})") from None
    if not isinstance(doc, dict) or doc.get("version") != ROSTER_VERSION:
        raise KeystoreError(f"{p}: version: expected {ROSTER_VERSION}")
    members: dict[str, Member] = {}
    for k, entry in enumerate(doc.get("members") or []):
        where = f"{p}: members[{k}]"
        try:
            key = base64.b64decode(entry["public_key"], validate=True)
            m = Member(
                name=str(entry["name"]),
                role=str(entry["role"]),
                node=str(entry["node"]),
                publishes=tuple(str(t) for t in entry.get("publishes") or ()),
                subscribes=tuple(str(t) for t in entry.get("subscribes") or ()),
                agent_id=int(entry.get("agent_id", 0)),
                public_key=key,
                serves=tuple(str(t) for t in entry.get("serves") or ()),
                calls=tuple(str(t) for t in entry.get("calls") or ()),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise KeystoreError(f"{where}: {exc!r} (need name, role, node, public_key)") from None
        if len(key) != 32:
            raise KeystoreError(f"{where}.public_key: an Ed25519 public key is 32 bytes, got {len(key)}")
        if m.role not in ROLES:
            raise KeystoreError(f"{where}.role: {m.role!r} is not one of {ROLES}")
        if m.name in members:
            raise KeystoreError(f"{where}.name: {m.name!r} listed twice")
        members[m.name] = m
    if not members:
        raise KeystoreError(f"{p}: members: empty")
    return Roster(members, str(doc.get("scenario", "")))


def load_private_key(path: str | os.PathLike) -> Ed25519PrivateKey:
    """A node's private key; refuses a key file others can read (as ssh does)."""
    p = Path(path)
    try:
        mode = p.stat().st_mode & 0o777
        data = p.read_bytes()
    except OSError as exc:
        raise KeystoreError(f"{p}: cannot read the private key ({exc.strerror})") from None
    if mode & 0o077:
        raise KeystoreError(f"{p}: mode {mode:o}: a private key must not be readable by others (chmod 600)")
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except ValueError as exc:
        raise KeystoreError(f"{p}: not a PEM private key ({exc})") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise KeystoreError(f"{p}: not an Ed25519 key")
    return key


def keys_for_process(process: str, num_agents: int) -> list[str]:
    """Roster names whose private keys the launcher's process ``process`` gets (and no others).

    ``planner`` / ``virtual_leader`` / ``obstacles``, ``uav<i>``, ``agents<a>-<b>`` (an agent
    host), ``bridge<i>``, ``bridges<a>-<b>``; anything else (vehicles, the recorder) none.
    A replica (``planner_b``, ``virtual_leader_c``, ...: ``formation launch --replicas``) is the
    same roster member as its first: the same node, so the same key."""
    fixed = {"planner": ["affine_planner"], "virtual_leader": ["virtual_leader"], "obstacles": ["obstacle_server"]}
    base, sep, letter = process.rpartition("_")
    if sep and base in ("planner", "virtual_leader") and len(letter) == 1 and "b" <= letter <= "z":
        process = base
    if process in fixed:
        return fixed[process]
    for prefix, key in (("agents", "uav"), ("bridges", "bridge"), ("uav", "uav"), ("bridge", "bridge")):
        if process.startswith(prefix):
            rest = process[len(prefix) :]
            lo, _, hi = rest.partition("-")
            if lo.isdigit() and (not hi or hi.isdigit()):
                return [f"{key}{i}" for i in range(int(lo), int(hi or lo) + 1) if 1 <= i <= num_agents]
    return []


def key_paths(directory: str | os.PathLike, key_names: Iterable[str]) -> list[str]:
    return [str(private_key_path(directory, n)) for n in key_names]
