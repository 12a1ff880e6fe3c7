"""Signed service requests without DDS (formation_ros.signed_services): the canonical bytes a
signature covers survive the wire, and the server's guard refuses by reason. The oracle of a
valid signature is ``cryptography``'s own Ed25519 verification of the canonical bytes."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PublicKey
from formation_ros.auth import Signer
from formation_ros.keys import create_keystore, load_private_key, load_roster, private_key_path, swarm_members
from formation_ros.signed_services import ServiceGuard, canonical_bytes, sign_request, signed_bytes
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import ColorRGBA

from formation_msgs.msg import AffineKeyframe, Alarm
from formation_msgs.srv import AddObstacle, ListObstacles, SetManeuver
from formation_ros import names


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("keys")
    create_keystore(d, swarm_members(3))
    return d


def signer(store: Path, name: str) -> Signer:
    return Signer(name, load_private_key(private_key_path(store, name)))


def over_the_wire(msg):
    return deserialize_message(serialize_message(msg), type(msg))


def maneuver() -> SetManeuver.Request:
    return SetManeuver.Request(keyframes=[AffineKeyframe(t=0.1, a=[1.0, 0.2, 0.0, 1.0], b=[1e-9, -3.0])], relative=True)


def test_canonical_bytes_are_what_the_receiver_recomputes() -> None:
    # a float32 field set from a Python double: the receiver sees the float32 the wire carried
    color = ColorRGBA(r=0.1, g=1.0 / 3.0, b=-0.0, a=1e-40)
    received = over_the_wire(color)
    assert received.r != 0.1  # the field really is narrower than the caller's value
    assert canonical_bytes(received) == canonical_bytes(color)
    req = maneuver()
    assert canonical_bytes(over_the_wire(req)) == canonical_bytes(req)
    other = maneuver()
    other.keyframes[0].b = [1e-9, -3.0000001]
    assert canonical_bytes(other) != canonical_bytes(req)


def test_signature_is_the_callers_ed25519_over_service_and_canonical_request(store: Path) -> None:
    req = sign_request(maneuver(), names.SET_MANEUVER, signer(store, "operator"))
    received = over_the_wire(req)
    assert received.auth.sender == "operator" and len(received.auth.signature) == 64
    public = Ed25519PublicKey.from_public_bytes(load_roster(store).get("operator").public_key)
    public.verify(bytes(received.auth.signature), signed_bytes(names.SET_MANEUVER, received))
    with pytest.raises(InvalidSignature):  # bound to the service it was signed for
        public.verify(bytes(received.auth.signature), signed_bytes(names.ADD_OBSTACLE, received))


def test_guard_refuses_by_reason(store: Path) -> None:
    roster = load_roster(store)
    g = ServiceGuard(names.SET_MANEUVER, roster)
    op = signer(store, "operator")
    assert g.refuse(over_the_wire(maneuver()))[0] == Alarm.REASON_UNSIGNED
    good = over_the_wire(sign_request(maneuver(), names.SET_MANEUVER, op))
    assert g.refuse(good) is None and g.accepted == 1
    assert g.refuse(good)[0] == Alarm.REASON_REPLAY
    forged = over_the_wire(sign_request(maneuver(), names.SET_MANEUVER, op))
    forged.relative = False
    assert g.refuse(forged)[0] == Alarm.REASON_BAD_SIGNATURE
    assert g.refuse(over_the_wire(sign_request(maneuver(), names.SET_MANEUVER, signer(store, "uav1"))))[0] == (
        Alarm.REASON_ROLE
    )
    ghost = Signer("ghost", load_private_key(private_key_path(store, "operator")))
    unknown = over_the_wire(sign_request(maneuver(), names.SET_MANEUVER, ghost))
    assert g.refuse(unknown)[0] == Alarm.REASON_UNKNOWN_SENDER
    late = over_the_wire(sign_request(maneuver(), names.SET_MANEUVER, op))
    assert g.refuse(late, now_ns=time.time_ns() + 11 * 10**9)[0] == Alarm.REASON_STALE
    early = over_the_wire(sign_request(maneuver(), names.SET_MANEUVER, op))
    assert g.refuse(early, now_ns=time.time_ns() - 10**9)[0] == Alarm.REASON_FUTURE
    assert g.refuse(early) is None  # the same call, judged at its time, is fine
    assert g.accepted == 2


def test_only_the_operator_may_call_and_list_stays_open(store: Path) -> None:
    roster = load_roster(store)
    for service in (names.ADD_OBSTACLE, names.REMOVE_OBSTACLE, names.SET_MANEUVER):
        assert ServiceGuard(service, roster).expected == frozenset({"/formation_operator"})
    assert "auth" not in ListObstacles.Request.get_fields_and_field_types()  # it only reads
    assert "auth" in AddObstacle.Request.get_fields_and_field_types()
