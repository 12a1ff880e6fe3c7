"""Signed service calls: add / remove obstacle and set maneuver only from a roster member allowed to.

Topics are signed over their exact wire bytes (``formation_ros.auth``); rclpy hands a service
only the deserialised request, and Fast CDR leaves alignment padding undefined, so a request is
signed over a canonical encoding of its fields instead (:func:`canonical_bytes`): every field
in declaration order, numbers little endian at their declared width (a float32 is signed as the
float32 the wire carries, not the Python double the caller wrote), strings and sequences
length-prefixed. The signed bytes also name the service, so a signed call is valid for that
service only. The signature is Ed25519 by the caller's roster key (the ``cryptography``
package), carried in the request's last field ``auth`` (``formation_msgs/Auth``), as on topics.

A server made with :func:`service` refuses, before its callback runs, a call that is

* unsigned, from a sender not in the roster, or badly signed;
* from a member whose roster entry does not list the service in ``calls`` (role violation:
  only the ``operator`` may add / remove obstacles and set the maneuver;
  ``formation_ros.keys.swarm_members``);
* replayed: its sequence is not above the last call accepted from that sender on that service;
* signed longer than ``FORMATION_AUTH_MAX_AGE`` (10 s) ago or more than 0.5 s in the future on the
  server's clock (services are never latched: an old call is stale even at first contact).

A refused call gets ``success: false`` and ``message: "refused (<reason>): <detail>"``, and the
refusal is alarmed like a refused message (log line, ``/formation/alarms`` with the service
name as the topic; ``formation_ros.auth.AlarmSink``). ``--insecure`` (no roster) serves
unsigned calls as before. The caller signs with :func:`sign_request` (``formation obstacle``
loads the operator key from the run's keystore: :func:`operator_signer`).
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rosidl_parser import definition

from formation_msgs.msg import Alarm
from formation_ros import auth
from formation_ros.keys import OPERATOR, Roster, load_private_key, private_key_path

#: Domain separation: the signed bytes of a call start with this and the service name.
DOMAIN = b"formation_ros.signed_services/1\0"

_FORMATS = {
    "boolean": "?",
    "octet": "B",
    "char": "B",
    "int8": "b",
    "uint8": "B",
    "int16": "h",
    "short": "h",
    "uint16": "H",
    "unsigned short": "H",
    "int32": "i",
    "long": "i",
    "uint32": "I",
    "unsigned long": "I",
    "int64": "q",
    "long long": "q",
    "uint64": "Q",
    "unsigned long long": "Q",
    "float": "f",
    "double": "d",
    "long double": "d",
}


def _basic(typename: str, value: Any) -> bytes:
    fmt = _FORMATS.get(typename)
    if fmt is None:  # wchar
        return _text(str(value))
    if isinstance(value, (bytes, bytearray)):  # an octet element: rclpy gives bytes of length 1
        value = value[0]
    elif isinstance(value, str):  # a char element
        value = ord(value)
    return struct.pack("<" + fmt, value)


def _text(value: str) -> bytes:
    data = value.encode("utf-8")
    return struct.pack("<I", len(data)) + data


def _encode(slot: Any, value: Any) -> bytes:
    if isinstance(slot, definition.BasicType):
        return _basic(slot.typename, value)
    if isinstance(slot, definition.AbstractGenericString):
        return _text(value)
    if isinstance(slot, definition.NamespacedType):
        return canonical_bytes(value)
    if isinstance(slot, definition.AbstractNestedType):  # Array, bounded and unbounded sequences
        items = list(value)
        return struct.pack("<I", len(items)) + b"".join(_encode(slot.value_type, v) for v in items)
    raise TypeError(f"{slot!r}: not a ROS 2 interface type")


def canonical_bytes(msg: Any) -> bytes:
    """The fields of ``msg`` (a ROS 2 message or service request), encoded deterministically:
    equal field values give equal bytes, whichever process serialised or deserialised them."""
    fields = type(msg).get_fields_and_field_types()
    return b"".join(_encode(slot, getattr(msg, name)) for name, slot in zip(fields, type(msg).SLOT_TYPES, strict=True))


def signed_bytes(service: str, request: Any) -> bytes:
    """What the signature of a call of ``service`` covers: the service name and the canonical
    request with ``auth.signature`` empty (the caller's sender, sequence and stamp included)."""
    signature = request.auth.signature
    request.auth.signature = b""
    try:
        return DOMAIN + service.encode() + b"\0" + canonical_bytes(request)
    finally:
        request.auth.signature = signature


def sign_request(request: Any, service: str, signer: auth.Signer) -> Any:
    """Sign ``request`` in place as ``signer`` for a call of ``service``; returns it."""
    signer.sign_detached(request, lambda r: signed_bytes(service, r))
    return request


def operator_signer(keystore: str) -> auth.Signer:
    """The operator's signer from a keystore directory (``formation keys create``); KeystoreError
    naming the file when the key is missing or readable by others."""
    return auth.Signer(OPERATOR, load_private_key(private_key_path(keystore, OPERATOR)))


class ServiceGuard:
    """The checks of one service server (module docstring), cheap before costly."""

    def __init__(
        self,
        service: str,
        roster: Roster,
        sink: auth.AlarmSink | None = None,
        max_age: float = auth.MAX_AGE,
        max_future: float = auth.MAX_FUTURE,
    ) -> None:
        self.service = service
        self.roster = roster
        self.sink = sink
        self.max_age_ns = int(max_age * 1e9)
        self.max_future_ns = int(max_future * 1e9)
        #: the nodes the roster lets call the service (an alarm names the other callers)
        self.expected = frozenset(m.node for m in roster.members.values() if m.may_call(service))
        self.last: dict[str, int] = {}  # sender -> sequence of its last accepted call
        self.accepted = 0

    def refuse(self, request: Any, now_ns: int | None = None) -> tuple[int, str] | None:
        """(reason, detail) if the call ``request`` must be refused, else None (and its sequence
        is recorded: the same call again is a replay)."""
        a = request.auth
        sender, signature = a.sender, bytes(a.signature)
        if not signature:
            return Alarm.REASON_UNSIGNED, "no signature (sign with the operator key: formation obstacle --keys DIR)"
        member = self.roster.get(sender)
        if member is None:
            return Alarm.REASON_UNKNOWN_SENDER, f"sender {sender!r} is not in the roster"
        if not self.roster.verify(sender, signature, signed_bytes(self.service, request)):
            return Alarm.REASON_BAD_SIGNATURE, f"signature does not verify under {sender}'s key for {self.service}"
        if not member.may_call(self.service):
            return Alarm.REASON_ROLE, f"{sender} ({member.role}) may not call {self.service}"
        previous = self.last.get(sender)
        if previous is not None and a.sequence <= previous:
            return Alarm.REASON_REPLAY, f"sequence {a.sequence} not above {previous} already accepted"
        age = (time.time_ns() if now_ns is None else now_ns) - a.stamp_ns
        if age < -self.max_future_ns:
            return Alarm.REASON_FUTURE, f"signed {-age * 1e-9:.3f} s in the future"
        if age > self.max_age_ns:
            return Alarm.REASON_STALE, f"signed {age * 1e-9:.3f} s ago (window {self.max_age_ns * 1e-9:g} s)"
        self.last[sender] = int(a.sequence)
        self.accepted += 1
        return None

    def callers(self) -> str:
        """The service's clients the roster does not list for it, as ``node gid=<hex>`` (the
        request writers of the graph: ``rq<service>Request``)."""
        if self.sink is None:
            return ""
        return self.sink.suspects(f"rq{self.service}Request", self.expected, no_mangle=True)

    def admit(self, request: Any, response: Any) -> bool:
        """Whether the call may reach the server's logic; if not, ``response`` says why and the
        refusal is reported."""
        refused = self.refuse(request)
        if refused is None:
            return True
        reason, detail = refused
        response.success = False
        response.message = f"refused ({auth.REASON_NAMES[reason]}): {detail}"
        if self.sink is not None:
            self.sink.report(
                self.service, request.auth.sender, reason, detail, self.callers(), self.expected, self.callers
            )
        return False


def service_guard(node: Node, service: str) -> ServiceGuard | None:
    """The guard of ``node``'s server of ``service`` from the process's auth context; None when insecure."""
    ctx = auth.context()
    auth._warn_insecure(node)
    if ctx.insecure:
        return None
    assert ctx.roster is not None
    return ServiceGuard(service, ctx.roster, auth.alarm_sink(node), ctx.max_age, ctx.max_future)


def service(node: Node, srv_type: type, name: str, callback: Callable[[Any, Any], Any], **kwargs: Any) -> Any:
    """``node.create_service`` whose ``callback`` runs only for admitted calls (module docstring);
    a plain server when the process is insecure. ``srv_type``'s request must end with ``auth``
    and its response have ``success`` and ``message``."""
    g = service_guard(node, name)
    if g is None:
        return node.create_service(srv_type, name, callback, **kwargs)

    def on_call(request: Any, response: Any) -> Any:
        if not g.admit(request, response):  # logged and alarmed by the node's AlarmSink
            return response
        return callback(request, response)

    server = node.create_service(srv_type, name, on_call, **kwargs)
    server.guard = g  # for tests and introspection
    return server
