"""Authenticated swarm messages where DDS cannot do it: sign on publish, verify before any logic.

The PyPI Fast DDS of this stack has no DDS Security (``ROS_SECURITY_ENABLE=true`` fails with
"This Fast DDS version doesn't have the security libraries"), so any process on the domain can
publish anything. Every message the swarm acts on therefore carries a ``formation_msgs/Auth``
field: the sender's roster name, a per-sender sequence number, the sender's clock and an Ed25519
signature over the message's CDR bytes with the signature empty (``formation_ros.keys``).

The signed bytes are the very bytes on the wire. Fast CDR leaves alignment padding
uninitialised, so serialising the same message twice can give different bytes (measured: a
receiver's re-serialisation never matched); a signature over a re-serialisation would not
verify. ``auth`` is the last field of every signed message and ``signature`` the last field of
``Auth``, so the serialised message with an empty signature ends with the signature's length
0: the publisher signs those bytes, puts length 64 and the signature in their place and
publishes the result as a serialised message; the receiver takes the raw bytes, restores the
length 0, verifies, and only then deserialises.

Nodes create their publishers and subscriptions through :func:`publisher` and
:func:`subscription` (and :func:`formation_ros.agent_states.subscribe_agent_states`). A
subscription's :class:`Guard` drops, before the node's callback runs, a message that is

* unsigned, from a sender not in the roster, or badly signed;
* from a valid sender whose role does not allow it: a topic it may not publish, or an
  AgentState for another agent id (so a stolen uav5 key cannot speak for uav3);
* replayed: its sequence is not above the last accepted from that sender on that topic;
* stale or from the future against the receiver's clock (``FORMATION_AUTH_MAX_AGE``, default
  10 s, :data:`MAX_AGE`; future: 0.5 s; latched topics, which late joiners legitimately get
  old, are exempt from the age check);
* implausible for a validly signed sender (an optional per-subscription ``check``, e.g.
  :class:`formation_ros.plausibility.StatePlausibility` against a stolen key).

Each drop is counted per topic, sender and reason, logged (one line naming the topic, the
claimed sender and the publisher's DDS GID, then at most every 5 s per kind), and published
on ``/formation/alarms`` (``formation_msgs/Alarm``, the first at once, then at most every 2 s
per kind, with the running count), so a flood costs the receiver a dictionary look-up per
message, not a log line.

Configuration, read once per process from the environment (``formation launch`` sets it):

* ``FORMATION_ROSTER``: the run's ``roster.yaml``; ``FORMATION_KEYS``: this process's private
  key files (``os.pathsep``-separated), one per node it hosts — no other node's key;
* ``FORMATION_INSECURE=1``: sign and verify nothing (``formation launch --insecure``), logged
  as a warning by every node. Without a roster the node runs insecure the same way.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.serialization import deserialize_message, serialize_message

from formation_msgs.msg import AgentState, AgentStateArray, Alarm
from formation_ros import names
from formation_ros import qos as qos_profiles
from formation_ros.executor import registered, takes_info
from formation_ros.keys import ROLE_AGENT, ROLE_BRIDGE, KeystoreError, Roster, load_private_key, load_roster

ENV_ROSTER = "FORMATION_ROSTER"
ENV_KEYS = "FORMATION_KEYS"
ENV_INSECURE = "FORMATION_INSECURE"
ENV_MAX_AGE = "FORMATION_AUTH_MAX_AGE"

#: A signed stamp older than this on the receiver's clock is stale [s]. Loopback latency is
#: milliseconds, but on the loaded two-core test machine (load average 30) genuine lockstep
#: states arrived 2-6 s after signing, and a 2 s window dropped enough of them that the virtual
#: leader timed agents out. Replay within the window is caught by the sequence numbers; the
#: window bounds what a receiver that never heard the sender before accepts.
MAX_AGE = 10.0
#: A reception time this long before the callback is taken for a stepped clock, not a queue [s].
RECEPTION_MAX_LAG = 60.0
#: A signed stamp this far ahead of the receiver's clock is from the future [s].
MAX_FUTURE = 0.5
#: Per topic, sender and reason: a log line at most this often [s] ...
LOG_PERIOD = 5.0
#: ... and an Alarm message at most this often [s] (the first of a kind at once). Every receiver
#: of a forged topic raises its own: at 0.5 s, the attack suite's twenty receivers sent 360
#: alarms a second, more than the launcher's monitor drained on a loaded machine (it heard them
#: up to 27 s late). A count in the report may therefore be up to this period behind.
ALARM_PERIOD = 2.0
#: Per subscription: the accepted messages whose exact copies are refused undecoded. A
#: lockstep publisher re-sends every 0.25 s and every re-send is signed anew, so 64 covers the
#: last seconds of a topic's senders; an older copy is still refused, as a replay, after decoding.
RECENT = 64
#: Per executor callback of a guarded subscription: at most this many further messages taken
#: from the reader's history in the same callback (:func:`subscription`).
DRAIN = 500

REASON_NAMES = {
    Alarm.REASON_UNSIGNED: "unsigned",
    Alarm.REASON_UNKNOWN_SENDER: "unknown sender",
    Alarm.REASON_BAD_SIGNATURE: "bad signature",
    Alarm.REASON_ROLE: "role violation",
    Alarm.REASON_REPLAY: "replay",
    Alarm.REASON_STALE: "stale",
    Alarm.REASON_FUTURE: "future stamp",
    Alarm.REASON_IMPLAUSIBLE: "implausible",
}


# ====================================================================== process-wide configuration
@dataclass
class AuthContext:
    """What this process may sign as and whom it believes: the roster and its own private keys."""

    roster: Roster | None = None
    keys: dict[str, Ed25519PrivateKey] = field(default_factory=dict)
    insecure: bool = True
    max_age: float = MAX_AGE
    max_future: float = MAX_FUTURE
    signers: dict[str, Signer] = field(default_factory=dict)

    @property
    def secure(self) -> bool:
        return not self.insecure

    @classmethod
    def from_environment(cls, env: dict[str, str] | None = None) -> AuthContext:
        env = dict(os.environ if env is None else env)
        max_age = float(env.get(ENV_MAX_AGE) or MAX_AGE)
        if env.get(ENV_INSECURE, "") not in ("", "0") or not env.get(ENV_ROSTER):
            return cls(insecure=True, max_age=max_age)
        roster = load_roster(env[ENV_ROSTER])
        keys = {}
        for path in filter(None, env.get(ENV_KEYS, "").split(os.pathsep)):
            keys[Path(path).stem] = load_private_key(path)
        return cls(roster=roster, keys=keys, insecure=False, max_age=max_age)

    def signer_for(self, node: Node) -> Signer | None:
        """The signer of ``node`` (by its fully qualified name in the roster); None when insecure.

        Raises KeystoreError when secure and the node is not in the roster or its key was not
        given to this process."""
        if self.insecure:
            return None
        assert self.roster is not None
        fqn = node.get_fully_qualified_name()
        member = self.roster.for_node(fqn)
        if member is None:
            raise KeystoreError(f"node {fqn}: not in the roster {os.environ.get(ENV_ROSTER, '')}")
        if member.name not in self.keys:
            raise KeystoreError(f"node {fqn}: its private key ({member.name}) is not among {ENV_KEYS}")
        signer = self.signers.get(member.name)
        if signer is None:
            signer = self.signers[member.name] = Signer(member.name, self.keys[member.name])
        return signer


_CONTEXT: AuthContext | None = None
_CONTEXT_LOCK = threading.Lock()


def context() -> AuthContext:
    """This process's :class:`AuthContext` (read from the environment on first use)."""
    global _CONTEXT
    with _CONTEXT_LOCK:
        if _CONTEXT is None:
            _CONTEXT = AuthContext.from_environment()
        return _CONTEXT


def configure(ctx: AuthContext | None) -> None:
    """Replace the process's context (tests, the launcher's monitor); None: re-read the environment."""
    global _CONTEXT
    with _CONTEXT_LOCK:
        _CONTEXT = ctx


# ====================================================================== signing
def has_auth(msg_type: type) -> bool:
    """Whether messages of ``msg_type`` carry a ``formation_msgs/Auth`` field."""
    return "auth" in getattr(msg_type, "_fields_and_field_types", {})


#: A signed message's last bytes: the signature's uint32 length (64) and the signature.
SIGNATURE_TAIL = 4 + 64


def _length(wire: bytes, value: int) -> bytes:
    """``value`` as the CDR uint32 of ``wire``'s byte order (encapsulation 0x0001: little endian)."""
    return value.to_bytes(4, "little" if wire[1] & 1 else "big")


def _end(wire: bytes) -> int:
    """Where the CDR data of ``wire`` ends: the encapsulation options' last two bits count the
    padding bytes after it (XTypes 1.3, 7.6.3.1.2; their content is undefined)."""
    return len(wire) - (wire[3] & 0x3)


def signed_part(wire: bytes) -> bytes | None:
    """The bytes the signature of the serialised message ``wire`` covers: ``wire`` up to the end
    of its data with the trailing signature replaced by an empty one; None when ``wire`` does
    not end with a 64-byte signature."""
    end = _end(wire) if len(wire) >= 4 else 0
    if end < 4 + SIGNATURE_TAIL or wire[end - SIGNATURE_TAIL : end - 64] != _length(wire, 64):
        return None
    return wire[: end - SIGNATURE_TAIL] + _length(wire, 0)


def _signable(msg: Any) -> tuple[bytes, bytes, int]:
    """``(body, raw, pad)``: ``msg`` serialised with a fresh random placeholder signature (which
    ends the data: rmw_fastrtps sizes a serialised message by its size estimate, so the bytes
    after the data are undefined), and ``body``, the bytes the signature covers without the
    empty signature's length (the encapsulation's padding bits set for the 64-byte signature)."""
    placeholder = os.urandom(64)
    msg.auth.signature = placeholder
    raw = serialize_message(msg)
    at = raw.find(placeholder)
    if at < 8 or raw[at - 4 : at] != _length(raw, 64):
        raise ValueError(f"{type(msg).__name__}: auth.signature must be the message's last field")
    pad = (-(at + 64)) % 4
    return raw[:3] + bytes([(raw[3] & ~0x3) | pad]) + raw[4 : at - 4], raw, pad


def sign_wire(msg: Any, key: Ed25519PrivateKey) -> bytes:
    """Serialise ``msg`` (its ``auth`` filled but for the signature), sign, and return the wire
    bytes with the signature in place; ``msg.auth.signature`` is set to the same signature."""
    body, raw, pad = _signable(msg)
    signature = key.sign(body + _length(raw, 0))
    msg.auth.signature = signature
    return body + _length(raw, 64) + signature + bytes(pad)


#: A message its publisher marks unchanged (:meth:`SignedPublisher.publish` with the ``key`` of the
#: one before) goes out within this long of its signature as the very bytes signed then [s]: a
#: lockstep agent re-sends its current state every resend_period (0.25 s) while it waits, and a
#: receiver that already accepted those bytes refuses the copy with a dictionary look-up instead
#: of decoding and verifying it again. A copy is a silent duplicate there, so it does not count
#: as hearing its sender; the bound keeps a fresh signature at least every REUSE_MAX_AGE +
#: resend_period (0.55 s) from an agent that waits, below the stack's agent liveness timeouts
#: (the virtual leader's agent_timeout, 3 s).
REUSE_MAX_AGE = 0.3


class Signer:
    """Signs messages as one roster member. Sequence numbers are the microseconds since the epoch
    (or one above the last, when faster), so a restarted node, or a replica that took over from
    another holding the same key (``formation launch --replicas``), continues above what receivers
    already accepted from that member."""

    def __init__(self, name: str, key: Ed25519PrivateKey) -> None:
        self.name = name
        self._key = key
        self._sequence = time.time_ns() // 1000
        self._lock = threading.Lock()  # a bridge publishes from its ROS and its MAVLink thread

    def _stamp(self, auth: Any) -> None:
        """Fill ``auth``'s sender, next sequence and now (the caller holds the lock)."""
        self._sequence = max(self._sequence + 1, time.time_ns() // 1000)
        auth.sender = self.name
        auth.sequence = self._sequence
        auth.stamp_ns = time.time_ns()

    def sign(self, msg: Any) -> bytes:
        """Fill ``msg.auth`` in place (sender, next sequence, now, signature) and return the
        serialised signed message to publish."""
        with self._lock:
            self._stamp(msg.auth)
            return sign_wire(msg, self._key)

    def sign_detached(self, msg: Any, signed_bytes: Callable[[Any], bytes]) -> None:
        """Fill ``msg.auth`` in place: sender, next sequence, now, and the signature of
        ``signed_bytes(msg)`` (computed with the signature empty). For what is not published as
        signed wire bytes: service requests (``formation_ros.signed_services``)."""
        with self._lock:
            self._stamp(msg.auth)
            msg.auth.signature = b""
            msg.auth.signature = self._key.sign(signed_bytes(msg))


class SignedPublisher:
    """An rclpy publisher whose :meth:`publish` signs first (everything else is the publisher's)."""

    def __init__(self, publisher: Any, signer: Signer) -> None:
        self._publisher = publisher
        self._signer = signer
        #: the last message published: (its key, wire bytes, sequence, stamp_ns, signature)
        self._last: tuple[Hashable, bytes, int, int, bytes] | None = None
        self.reused = 0  # messages published as the bytes of the one before

    def publish(self, msg: Any, key: Hashable | None = None) -> None:
        """Sign ``msg`` and publish it. ``key``: what identifies its content (equal keys: equal
        messages, the caller's promise; the bytes cannot tell, since CDR alignment padding is
        left uninitialised). When it equals the last message's key and that one was signed
        within :data:`REUSE_MAX_AGE`, the last message's bytes go out again and ``msg.auth`` is
        set to its sender, sequence, stamp and signature: no new signature."""
        last = self._last
        if key is not None and last is not None and last[0] == key and time.time_ns() - last[3] <= REUSE_MAX_AGE * 1e9:
            auth = msg.auth
            auth.sender, auth.sequence, auth.stamp_ns, auth.signature = self._signer.name, last[2], last[3], last[4]
            self.reused += 1
            self._publisher.publish(last[1])
            return
        wire = self._signer.sign(msg)
        auth = msg.auth
        self._last = None if key is None else (key, wire, int(auth.sequence), int(auth.stamp_ns), bytes(auth.signature))
        self._publisher.publish(wire)  # the serialised, signed bytes

    def __getattr__(self, name: str) -> Any:
        return getattr(self._publisher, name)


def publish(pub: Any, msg: Any, key: Hashable | None = None) -> None:
    """``pub.publish(msg)``, with ``key`` (:meth:`SignedPublisher.publish`) when ``pub`` signs."""
    if key is not None and isinstance(pub, SignedPublisher):
        pub.publish(msg, key)
    else:
        pub.publish(msg)


def publisher(node: Node, msg_type: type, topic: str, qos_profile: QoSProfile) -> Any:
    """``node.create_publisher`` that signs every message of a type with an ``auth`` field when the
    process is secure (a plain publisher otherwise, and for types without the field)."""
    pub = node.create_publisher(msg_type, topic, qos_profile)
    signer = context().signer_for(node) if has_auth(msg_type) else None
    _warn_insecure(node)
    return SignedPublisher(pub, signer) if signer is not None else pub


_WARNED: set[str] = set()


def _warn_insecure(node: Node) -> None:
    ctx = context()
    fqn = node.get_fully_qualified_name()
    if ctx.insecure and fqn not in _WARNED:
        _WARNED.add(fqn)
        why = f"{ENV_INSECURE}=1" if os.environ.get(ENV_INSECURE, "") not in ("", "0") else f"no {ENV_ROSTER}"
        node.get_logger().warning(
            f"INSECURE ({why}): messages are neither signed nor verified; any process on this ROS domain "
            "can speak for any node (formation launch creates a keystore unless --insecure)"
        )


# ====================================================================== verifying
Check = Callable[[Any, int], "str | None"]  # (message, receive time ns) -> reason it is implausible, or None


@dataclass
class Drop:
    """One kind of refused message at one receiver: counts, and when it was last logged / alarmed."""

    count: int = 0
    logged: float = -1e18
    alarmed: float = -1e18
    pending: bool = False
    detail: str = ""  # of the last alarm
    gid: str = ""  # the publishers the last alarm named


#: rclpy's node name for an endpoint whose participant's node list has not been discovered yet
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"
#: [s] an alarm that could name only UNKNOWN_NODE is published again once the graph knows the
#: node, re-asked at this period, RENAME_TRIES times at most
RENAME_PERIOD = 0.25
RENAME_TRIES = 40


class AlarmSink:
    """A node's record of refused messages: counters, throttled log lines, ``/formation/alarms``."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.receiver = node.get_fully_qualified_name()
        self.drops: dict[tuple[str, str, int], Drop] = {}
        # Created now, not at the first alarm: a new writer takes the middleware's discovery
        # (1-2 s measured) before the launcher's monitor matches it, which delayed every first
        # alarm by as much (the attack suite's alarm latencies were 1.0-2.5 s).
        self._pub = node.create_publisher(Alarm, names.ALARMS, qos_profiles.ALARMS)
        self._msg = Alarm()
        self._renames: dict[tuple[str, str, int], Any] = {}  # alarm key -> its renaming timer
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)  # fires while /clock stands still

    def total(self) -> int:
        return sum(d.count for d in self.drops.values())

    def counts(self) -> dict[str, int]:
        """``"topic sender reason" -> count`` (the node's ``dropped`` figures)."""
        return {f"{t} {s or '?'} {REASON_NAMES[r]}": d.count for (t, s, r), d in self.drops.items()}

    def suspects(self, topic: str, expected: frozenset[str], no_mangle: bool = False) -> str:
        """The publishers of ``topic`` the roster does not list for it, as ``node gid=<hex>``
        (``;``-separated; rclpy's message info on this build carries no publisher GID, so the
        graph names the candidates). ``no_mangle``: ``topic`` is a DDS topic name (a service's
        ``rq<service>Request``)."""
        try:
            infos = self.node.get_publishers_info_by_topic(topic, no_mangle=no_mangle)
        except Exception:
            return ""
        out = []
        for i in infos:
            fqn = f"{i.node_namespace.rstrip('/')}/{i.node_name}"
            if fqn not in expected:
                out.append(f"{fqn} gid={bytes(i.endpoint_gid).hex()}")
        return "; ".join(out)

    def report(
        self,
        topic: str,
        sender: str,
        reason: int,
        detail: str,
        gid: str,
        expected: frozenset[str] = frozenset(),
        resolve: Callable[[], str] | None = None,
    ) -> None:
        """Count a refused message; log and alarm it (throttled). ``gid``: the publishers to
        name, or empty for :meth:`suspects` of ``topic``; ``resolve``: how to ask again (default
        :meth:`suspects`) when the graph does not know a publisher's node yet
        (:meth:`_rename_later`)."""
        key = (topic, sender, reason)
        drop = self.drops.get(key)
        if drop is None:
            drop = self.drops[key] = Drop()
        drop.count += 1
        now = time.monotonic()
        if (now - drop.logged >= LOG_PERIOD or now - drop.alarmed >= ALARM_PERIOD) and not gid:
            gid = self.suspects(topic, expected)
        if now - drop.logged >= LOG_PERIOD:
            drop.logged = now
            self.node.get_logger().warning(
                f"ALARM dropped {REASON_NAMES[reason]} message on {topic} from {sender or '(unsigned)'} "
                f"(publishers not in the roster: {gid or 'none seen'}): {detail} [{drop.count} so far]"
            )
        if now - drop.alarmed >= ALARM_PERIOD:
            drop.alarmed = now
            drop.detail, drop.gid = detail, gid
            self._publish(key, drop)
            if UNKNOWN_NODE in gid:
                self._rename_later(key, resolve or (lambda: self.suspects(topic, expected)))

    def _publish(self, key: tuple[str, str, int], drop: Drop) -> None:
        m = self._msg
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(time.time_ns(), 1_000_000_000)
        m.receiver, (m.topic, m.sender, m.reason) = self.receiver, key
        m.publisher_gid, m.detail, m.count = drop.gid, drop.detail, drop.count
        self._pub.publish(m)

    def _rename_later(self, key: tuple[str, str, int], resolve: Callable[[], str]) -> None:
        """The alarm of ``key`` named a publisher whose node the graph did not know yet (its
        endpoint was discovered before its participant's node list, seen under load for a new
        service client): ask ``resolve`` again every RENAME_PERIOD and publish the alarm once
        more when it names the node (the monitor and the recorder keep the latest of a key)."""
        if key in self._renames:
            return
        tries = [RENAME_TRIES]

        def again() -> None:
            tries[0] -= 1
            gid = resolve()
            if UNKNOWN_NODE in gid and tries[0] > 0:
                return
            self.node.destroy_timer(self._renames.pop(key))
            drop = self.drops[key]
            if gid and gid != drop.gid:
                drop.gid = gid
                self._publish(key, drop)

        self._renames[key] = self.node.create_timer(RENAME_PERIOD, again, clock=self._steady)


_SINKS: dict[int, AlarmSink] = {}


def alarm_sink(node: Node) -> AlarmSink:
    """The node's :class:`AlarmSink` (one per node, created on first use)."""
    sink = _SINKS.get(id(node))
    if sink is None or sink.node is not node:
        sink = _SINKS[id(node)] = AlarmSink(node)
    return sink


def gid_hex(info: Any) -> str:
    """The publisher GID of rclpy's message info, hex (empty when absent)."""
    gid = (info or {}).get("publisher_gid") if isinstance(info, dict) else None
    data = getattr(gid, "data", gid) if gid is not None else None
    if data is None:
        return ""
    try:
        return bytes(data).hex()
    except (TypeError, ValueError):
        return str(data)


class Guard:
    """The checks of one subscription (module docstring), in order: cheap before costly, the
    signature before anything that trusts the sender's name."""

    def __init__(
        self,
        topic: str,
        roster: Roster,
        sink: AlarmSink | None,
        latched: bool = False,
        check: Check | None = None,
        max_age: float = MAX_AGE,
        max_future: float = MAX_FUTURE,
    ) -> None:
        self.topic = topic
        self.roster = roster
        self.sink = sink
        self.latched = latched
        self.check = check
        self.max_age_ns = int(max_age * 1e9)
        self.max_future_ns = int(max_future * 1e9)
        #: the nodes the roster lets publish on the topic (an alarm names the others)
        self.expected = frozenset(m.node for m in roster.members.values() if m.may_publish(topic))
        self.last: dict[str, tuple[int, bytes]] = {}  # sender -> (sequence, signature) last accepted
        self.accepted = 0
        #: the data bytes of the last RECENT accepted messages -> (sender, sequence): an exact copy
        #: of one is refused by a dictionary look-up, neither decoded nor verified (a copy flood)
        self.recent: dict[bytes, tuple[str, int]] = {}
        self._last_wire: dict[str, bytes] = {}  # sender -> data bytes of its last accepted message
        #: messages refused before decoding (unsigned, or a copy of an accepted one)
        self.refused_undecoded = 0

    def refuse_undecoded(self, wire: bytes) -> tuple[int, str, str] | None:
        """(reason, detail, sender) if ``wire`` is refused without decoding it, else None: no
        64-byte signature at its end (unsigned), or the very bytes of a message this guard
        already accepted (a copy: the sender's last message again is a silent duplicate, an
        older one a replay). A refusal here costs a slice and a dictionary look-up, so a flood
        of either kind cannot outrun the receiver (docs/reliability.md, "Denial of service")."""
        if signed_part(wire) is None:
            self.refused_undecoded += 1
            return Alarm.REASON_UNSIGNED, "no signature", ""
        seen = self.recent.get(wire[: _end(wire)])
        if seen is None:
            return None
        self.refused_undecoded += 1
        sender, sequence = seen
        if self._last_wire.get(sender) == wire[: _end(wire)]:
            return -1, "duplicate", sender
        newest = self.last.get(sender, (sequence, b""))[0]
        return Alarm.REASON_REPLAY, f"copy of accepted sequence {sequence} (newest {newest})", sender

    def remember(self, wire: bytes, sender: str, sequence: int) -> None:
        """Record the accepted message ``wire`` (see :meth:`refuse_undecoded`)."""
        data = wire[: _end(wire)]
        self.recent[data] = (sender, sequence)
        self._last_wire[sender] = data
        while len(self.recent) > RECENT:
            del self.recent[next(iter(self.recent))]  # the oldest (dicts keep insertion order)

    def refuse(self, msg: Any, wire: bytes | None, received_ns: int | None = None) -> tuple[int, str] | None:
        """(reason, detail) if ``msg`` (deserialised from ``wire``) must be dropped, else None
        (and its sequence is recorded). Without the wire bytes no signature can be checked.

        The stamp's age is judged at ``received_ns`` (the middleware's reception time, system
        clock ns: :func:`reception_ns`), not when the callback runs: a receiver whose queue lags
        seconds behind a flood of forgeries must not refuse the genuine messages queued behind
        them as stale, while a message an attacker delays on the wire still arrives late."""
        auth = msg.auth
        sender = auth.sender
        signature = bytes(auth.signature)
        if not signature:
            return Alarm.REASON_UNSIGNED, "no signature"
        member = self.roster.get(sender)
        if member is None:
            return Alarm.REASON_UNKNOWN_SENDER, f"sender {sender!r} is not in the roster"
        if wire is None:
            return Alarm.REASON_BAD_SIGNATURE, "not verifiable: the element of an aggregate is not its signed bytes"
        part = signed_part(wire)
        if part is None or not self.roster.verify(sender, signature, part):
            return Alarm.REASON_BAD_SIGNATURE, f"signature does not verify under {sender}'s key"
        if not member.may_publish(self.topic):
            return Alarm.REASON_ROLE, f"{sender} ({member.role}) may not publish on {self.topic}"
        if isinstance(msg, AgentState) and (
            member.role not in (ROLE_AGENT, ROLE_BRIDGE) or int(msg.agent_id) != member.agent_id
        ):
            return Alarm.REASON_ROLE, f"{sender} signed the state of agent_id {msg.agent_id}"
        previous = self.last.get(sender)
        if previous is not None and auth.sequence <= previous[0]:
            if auth.sequence == previous[0] and signature == previous[1]:
                return -1, "duplicate"  # the very message again (a re-matched latched topic): silent
            return Alarm.REASON_REPLAY, f"sequence {auth.sequence} not above {previous[0]} already accepted"
        now = time.time_ns() if received_ns is None else received_ns
        age = now - auth.stamp_ns
        if age < -self.max_future_ns:
            return Alarm.REASON_FUTURE, f"signed {-age * 1e-9:.3f} s in the future"
        if age > self.max_age_ns and not self.latched:
            # At first contact an old message is the publisher's transient-local history: dropped
            # but not alarmed (its re-sends come fresh); after it, a late message is suspect.
            return (Alarm.REASON_STALE if previous is not None else -1), f"signed {age * 1e-9:.3f} s ago"
        if self.check is not None:
            why = self.check(msg, now)
            if why:
                return Alarm.REASON_IMPLAUSIBLE, why
        self.last[sender] = (auth.sequence, signature)
        self.accepted += 1
        if wire is not None:
            self.remember(wire, sender, int(auth.sequence))
        return None

    def admit(self, msg: Any, wire: bytes | None, info: Any = None) -> bool:
        """Whether ``msg``, received as ``wire``, may reach the node's logic (a refusal is reported)."""
        refused = self.refuse(msg, wire, reception_ns(info))
        if refused is None:
            return True
        reason, detail = refused
        if reason >= 0 and self.sink is not None:
            self.sink.report(self.topic, msg.auth.sender, reason, detail, gid_hex(info), self.expected)
        return False

    def admit_array(self, msg: AgentStateArray, info: Any = None) -> bool:
        """Keep the elements of an AgentStateArray that pass (each is its agent's own signed
        state); False when none is left."""
        kept = [s for s in msg.states if self.admit(s, None, info)]
        if len(kept) != len(msg.states):
            msg.states = kept
        return bool(kept)


def reception_ns(info: Any, now_ns: int | None = None) -> int | None:
    """The DDS reception time of the message of rclpy's message ``info`` (system clock, ns),
    or None without a usable one (none, or not within RECEPTION_MAX_LAG before now: a stepped
    clock; a callback that lags its reception by more than MAX_AGE is what this is for)."""
    try:
        stamp = int((info or {}).get("received_timestamp") or 0)
    except (AttributeError, TypeError, ValueError):
        return None
    now_ns = time.time_ns() if now_ns is None else now_ns
    if stamp <= 0 or not 0 <= now_ns - stamp <= int(RECEPTION_MAX_LAG * 1e9):
        return None
    return stamp


def guard(node: Node, topic: str, qos_profile: QoSProfile | None = None, check: Check | None = None) -> Guard | None:
    """The :class:`Guard` a subscription of ``node`` on ``topic`` uses; None when insecure."""
    ctx = context()
    _warn_insecure(node)
    if ctx.insecure:
        return None
    assert ctx.roster is not None
    latched = (
        qos_profile is not None
        and qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        and (qos_profile.depth == 1)
    )
    return Guard(topic, ctx.roster, alarm_sink(node), latched, check, ctx.max_age, ctx.max_future)


def guarded(
    callback: Callable[..., None], g: Guard, msg_type: type, take: Callable[[], Any] | None = None
) -> Callable[[bytes, Any], None]:
    """A raw (serialised) two-argument subscription callback that deserialises, runs ``g`` and
    calls ``callback`` (with the message info if it takes two arguments) for admitted messages.

    ``take`` (the subscription's own take: ``(wire, info)`` or None when its history is empty):
    after the message the executor gave, the callback takes and handles up to :data:`DRAIN`
    more from the reader's history itself. rclpy's executor hands a subscription one message
    per wait-set round (a rebuilt wait set, a task: hundreds of microseconds of Python each on
    the loaded test machine); under a flood on a keyless topic, whose one reader history all
    writers share, the receiver took 2-22 % of what arrived and the genuine samples in the
    history were pushed out as often (measured: docs/reliability.md, "Denial of service")."""
    with_info = takes_info(callback)

    def handle(wire: bytes, info: Any) -> None:
        early = g.refuse_undecoded(wire)
        if early is not None:  # unsigned or a copy: refused undecoded (a flood's cost)
            reason, detail, sender = early
            if reason >= 0 and g.sink is not None:
                g.sink.report(g.topic, sender, reason, detail, gid_hex(info), g.expected)
            return
        try:
            msg = deserialize_message(wire, msg_type)
        except Exception as exc:
            if g.sink is not None:
                g.sink.report(g.topic, "", Alarm.REASON_BAD_SIGNATURE, f"undecodable: {exc}", gid_hex(info), g.expected)
            return
        if not g.admit(msg, wire, info):
            return
        if with_info:
            callback(msg, info)
        else:
            callback(msg)

    if take is None:
        return handle

    def on_message(wire: bytes, info: Any) -> None:
        handle(wire, info)
        for _ in range(DRAIN):
            taken = take()
            if taken is None:
                return
            handle(*taken)

    return on_message


def _taker(holder: list[Any], msg_type: type) -> Callable[[], Any]:
    """The take of the subscription in ``holder`` (set once it exists): ``(wire, info)`` or None."""

    def take() -> Any:
        if not holder:
            return None
        sub = holder[0]
        try:
            with sub.handle:
                return sub.handle.take_message(msg_type, True)
        except InvalidHandle:  # destroyed meanwhile
            return None

    return take


def guarded_array(callback: Callable[..., None], g: Guard) -> Callable[[Any, Any], None]:
    """The subscription callback of ``/formation/agent_states``: only admitted elements pass."""
    with_info = takes_info(callback)

    def on_message(msg: AgentStateArray, info: Any) -> None:
        if not g.admit_array(msg, info):
            return
        if with_info:
            callback(msg, info)
        else:
            callback(msg)

    return on_message


class Deferral:
    """Receive now, check and decode later: what a standby replica does with inputs it needs only
    once it takes over (docs/reliability.md, "What a standby costs").

    While :attr:`deferring`, a subscription made with this deferral (:func:`subscription`'s
    ``defer``) keeps only the newest raw (serialised) message of each of its publishers: no
    deserialisation, no signature check, no callback; a delivery costs the executor's round and a
    dictionary store. :meth:`release` stops deferring and hands the held messages, oldest arrival
    first, to their subscription's ordinary path (the :class:`Guard`, then the callback), so
    nothing unverified ever reaches the node's logic; meanwhile :meth:`arrival_time` is the held
    message's arrival (monotonic), not the time of the release. :meth:`hold_again` defers anew (a
    replica that stands down)."""

    def __init__(self, deferring: bool = False) -> None:
        self.deferring = deferring
        self.held_total = 0  # messages held (and so neither decoded nor verified) so far
        self._arrival: float | None = None
        self._held: dict[tuple[str, str], tuple[float, Callable[[bytes, Any], None], bytes, Any]] = {}

    def hold(self, key: tuple[str, str], handle: Callable[[bytes, Any], None], wire: bytes, info: Any) -> None:
        """Keep ``wire`` as the newest of ``key`` (topic, publisher GID) in place of the one before."""
        self._held[key] = (time.monotonic(), handle, wire, info)
        self.held_total += 1

    def release(self) -> int:
        """Stop deferring; pass the held messages through their subscriptions (oldest first). Returns how many."""
        self.deferring = False
        held = sorted(self._held.values(), key=lambda entry: entry[0])
        self._held.clear()
        for arrival, handle, wire, info in held:
            self._arrival = arrival
            try:
                handle(wire, info)
            finally:
                self._arrival = None
        return len(held)

    def hold_again(self) -> None:
        """Defer from now on (held messages of before, if any, are dropped)."""
        self._held.clear()
        self.deferring = True

    def arrival_time(self) -> float:
        """When the message being handled arrived (monotonic s): a released one's arrival, else now."""
        return time.monotonic() if self._arrival is None else self._arrival


def _decoding(callback: Callable[..., None], g: Guard | None, msg_type: type) -> Callable[[bytes, Any], None]:
    """A raw subscription's handler: deserialise, check (``g``; none when insecure) and call ``callback``."""
    if g is not None and msg_type is not AgentStateArray:
        return guarded(callback, g, msg_type)
    checked = guarded_array(callback, g) if g is not None else None
    with_info = takes_info(callback)

    def handle(wire: bytes, info: Any) -> None:
        try:
            msg = deserialize_message(wire, msg_type)
        except Exception:  # an undecodable message is dropped, as the guard does
            return
        if checked is not None:
            checked(msg, info)
        elif with_info:
            callback(msg, info)
        else:
            callback(msg)

    return handle


def _deferred_subscription(
    node: Node,
    msg_type: type,
    topic: str,
    callback: Callable[..., None],
    qos_profile: QoSProfile,
    g: Guard | None,
    defer: Deferral,
) -> Any:
    """:func:`subscription` with a :class:`Deferral`: raw, held while deferring, else handled at once."""
    handle = _decoding(callback, g, msg_type)

    def on_raw(wire: bytes, info: Any) -> None:
        if defer.deferring:
            defer.hold((topic, gid_hex(info)), handle, wire, info)
        else:
            handle(wire, info)

    return node.create_subscription(msg_type, topic, registered(on_raw), qos_profile, raw=True)


def subscription(
    node: Node,
    msg_type: type,
    topic: str,
    callback: Callable[..., None],
    qos_profile: QoSProfile,
    check: Check | None = None,
    defer: Deferral | None = None,
) -> Any:
    """``node.create_subscription`` whose callback sees only admitted messages (module docstring).

    ``callback`` takes ``(msg)`` or ``(msg, info)`` as rclpy's own; ``check`` adds a plausibility
    test of validly signed messages. Types without an ``auth`` field (except AgentStateArray,
    whose elements are checked one by one) are passed through. ``defer``: while it is deferring,
    messages are held undecoded and unchecked (:class:`Deferral`)."""
    g = guard(node, topic, qos_profile, check) if has_auth(msg_type) or msg_type is AgentStateArray else None
    if defer is not None:
        return _deferred_subscription(node, msg_type, topic, callback, qos_profile, g, defer)
    if g is None:
        return node.create_subscription(msg_type, topic, registered(callback), qos_profile)
    if msg_type is AgentStateArray:
        return node.create_subscription(msg_type, topic, registered(guarded_array(callback, g)), qos_profile)
    holder: list[Any] = []
    sub = node.create_subscription(
        msg_type, topic, registered(guarded(callback, g, msg_type, _taker(holder, msg_type))), qos_profile, raw=True
    )
    holder.append(sub)
    return sub
