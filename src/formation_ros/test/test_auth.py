"""Keystore, roster, signing and the receiver's checks (formation_ros.keys, formation_ros.auth).

No DDS: messages are signed and checked in process; the oracle for a signature is the
``cryptography`` package's own Ed25519 verification of the CDR bytes, and each refusal is
asserted by reason, so a check that lets a forgery through fails its test."""

from __future__ import annotations

import os
import stat
import time
from pathlib import Path

import pytest
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PublicKey
from formation_ros.auth import Guard, Signer, signed_part
from formation_ros.keys import (
    KeystoreError,
    create_keystore,
    keys_for_process,
    load_private_key,
    load_roster,
    private_key_path,
    swarm_members,
)
from rclpy.serialization import deserialize_message, serialize_message

from formation_msgs.msg import AffineTransform, AgentState, AgentStateArray, Alarm, ObstacleArray
from formation_ros import auth as auth_module
from formation_ros import names


class Sink:
    """Stands in for a node's AlarmSink: records every report."""

    def __init__(self) -> None:
        self.reports: list[tuple[str, str, int, str]] = []

    def report(self, topic: str, sender: str, reason: int, detail: str, gid: str, expected=frozenset()) -> None:
        self.reports.append((topic, sender, reason, detail))


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("keys")
    create_keystore(d, swarm_members(7, bridges=True), scenario="contrast")
    return d


def signer(store: Path, name: str) -> Signer:
    return Signer(name, load_private_key(private_key_path(store, name)))


def state(agent_id: int, step: int = 3) -> AgentState:
    m = AgentState()
    m.agent_id, m.step = agent_id, step
    m.position.x = 10.0 * agent_id
    return m


def wire(sig: Signer, msg):
    """What a receiver gets: (the deserialised message, its raw bytes) of ``msg`` signed by ``sig``."""
    raw = sig.sign(msg)
    return deserialize_message(raw, type(msg)), raw


def unsigned(msg):
    raw = serialize_message(msg)
    return deserialize_message(raw, type(msg)), raw


def admit(g: Guard, pair) -> bool:
    return g.admit(pair[0], pair[1])


def guard(store: Path, topic: str, **kw) -> tuple[Guard, Sink]:
    sink = Sink()
    return Guard(topic, load_roster(store), sink, **kw), sink


def test_keystore_has_one_private_key_per_node_mode_0600_and_a_roster_of_their_public_keys(store: Path) -> None:
    roster = load_roster(store)
    expected = {"affine_planner", "virtual_leader", "obstacle_server", "operator"} | {f"uav{i}" for i in range(1, 8)}
    expected |= {f"bridge{i}" for i in range(1, 8)}
    assert set(roster.members) == expected
    assert stat.S_IMODE(os.stat(store / "private").st_mode) == 0o700
    for name, member in roster.members.items():
        path = private_key_path(store, name)
        assert stat.S_IMODE(os.stat(path).st_mode) == 0o600, path
        key = load_private_key(path)
        # the roster's public key is the private key's own (raw bytes through cryptography)
        Ed25519PublicKey.from_public_bytes(member.public_key).verify(key.sign(b"x"), b"x")
    assert roster.get("uav3").publishes[0] == names.agent_state(3)
    assert roster.get("uav3").node == "/uav3/agent"
    assert names.AFFINE in roster.get("affine_planner").publishes
    assert names.OBSTACLES not in roster.get("affine_planner").publishes
    assert names.vehicle_state(4) in roster.get("bridge4").publishes
    # only the operator may call the services the swarm acts on; it publishes nothing
    callers = {m.name for m in roster.members.values() if m.may_call(names.ADD_OBSTACLE)}
    assert callers == {"operator"} and roster.get("operator").publishes == ()
    assert names.SET_MANEUVER in roster.get("affine_planner").serves


def test_private_key_readable_by_others_is_refused(store: Path, tmp_path: Path) -> None:
    leaked = tmp_path / "uav1.pem"
    leaked.write_bytes(private_key_path(store, "uav1").read_bytes())
    leaked.chmod(0o644)
    with pytest.raises(KeystoreError, match="mode 644"):
        load_private_key(leaked)


def test_an_existing_keystore_is_not_overwritten(store: Path) -> None:
    with pytest.raises(KeystoreError, match="already exists"):
        create_keystore(store, swarm_members(2))


def test_roster_with_bad_public_key_names_the_field(tmp_path: Path, store: Path) -> None:
    text = (store / "roster.yaml").read_text().replace("public_key: ", "public_key: AAAA", 1)
    (tmp_path / "roster.yaml").write_text(text)
    with pytest.raises(KeystoreError, match=r"members\[0\]"):
        load_roster(tmp_path)


def test_each_launcher_process_gets_only_its_own_keys() -> None:
    assert keys_for_process("uav3", 7) == ["uav3"]
    assert keys_for_process("agents1-3", 7) == ["uav1", "uav2", "uav3"]
    assert keys_for_process("bridges5-7", 7) == ["bridge5", "bridge6", "bridge7"]
    assert keys_for_process("planner", 7) == ["affine_planner"]
    assert keys_for_process("obstacles", 7) == ["obstacle_server"]
    assert keys_for_process("recorder", 7) == []
    assert keys_for_process("vehicles1-7", 7) == []
    # no launched process holds the operator's key
    assert not any("operator" in keys_for_process(p, 7) for p in ("planner", "obstacles", "agents1-7", "monitor"))


def test_signature_covers_the_wire_bytes_with_the_signature_empty(store: Path) -> None:
    original = state(3)
    msg, raw = wire(signer(store, "uav3"), original)
    assert len(msg.auth.signature) == 64 and msg.auth.sender == "uav3"
    assert bytes(original.auth.signature) == bytes(msg.auth.signature)  # the publisher's copy is signed too
    assert raw[-64:] == bytes(msg.auth.signature)
    part = signed_part(raw)
    assert part is not None and len(part) == len(raw) - 64
    public = load_roster(store).get("uav3").public_key
    Ed25519PublicKey.from_public_bytes(public).verify(bytes(msg.auth.signature), part)
    blank = deserialize_message(part, AgentState)  # the signed bytes are the message without signature
    assert len(blank.auth.signature) == 0 and blank.auth.sequence == msg.auth.sequence
    assert blank.position.x == 30.0 and blank.agent_id == 3
    assert signed_part(serialize_message(state(3))) is None  # an unsigned message has nothing to verify


def test_genuine_state_passes_and_every_forgery_is_refused_with_its_reason(store: Path) -> None:
    g, sink = guard(store, names.agent_state(3))
    uav3, uav5 = signer(store, "uav3"), signer(store, "uav5")
    assert admit(g, wire(uav3, state(3)))
    assert not admit(g, unsigned(state(3)))
    msg, raw = wire(uav3, state(3))
    tampered = bytearray(raw)
    tampered[30] ^= 0x01  # one bit of the position flipped in transit / by a forger
    assert not g.admit(deserialize_message(bytes(tampered), AgentState), bytes(tampered))
    msg, raw = wire(uav3, state(3))
    msg.auth.sender = "uav9"
    assert not g.admit(msg, raw)
    assert not admit(g, wire(uav5, state(3)))  # stolen uav5 key speaking for uav3
    assert not admit(g, wire(uav5, state(5)))  # uav5's own state, on uav3's topic
    assert not admit(g, wire(signer(store, "affine_planner"), state(3)))
    reasons = [r[2] for r in sink.reports]
    assert reasons == [
        Alarm.REASON_UNSIGNED,
        Alarm.REASON_BAD_SIGNATURE,
        Alarm.REASON_UNKNOWN_SENDER,
        Alarm.REASON_ROLE,
        Alarm.REASON_ROLE,
        Alarm.REASON_ROLE,
    ]
    assert all(r[0] == names.agent_state(3) for r in sink.reports)


def test_replay_and_stamps_outside_the_window_are_refused(store: Path) -> None:
    g, sink = guard(store, names.agent_state(3), max_age=2.0, max_future=0.5)
    uav3 = signer(store, "uav3")
    first = wire(uav3, state(3, step=1))
    assert admit(g, first)
    assert admit(g, wire(uav3, state(3, step=2)))
    assert not admit(g, first)  # a recorded genuine message played back
    assert sink.reports[-1][2] == Alarm.REASON_REPLAY
    # signed correctly, but with a clock 5 s behind / 1 s ahead of the receiver's
    late = wire(uav3, state(3, step=3))
    real_ns = time.time_ns
    try:
        time.time_ns = lambda: real_ns() - 5_000_000_000
        old = wire(uav3, state(3, step=4))
        time.time_ns = lambda: real_ns() + 1_000_000_000
        ahead = wire(uav3, state(3, step=5))
    finally:
        time.time_ns = real_ns
    assert not admit(g, old) and sink.reports[-1][2] == Alarm.REASON_STALE
    assert not admit(g, ahead) and sink.reports[-1][2] == Alarm.REASON_FUTURE
    assert admit(g, late)


def test_old_history_at_first_contact_is_dropped_without_alarm_and_latched_topics_keep_old_samples(
    store: Path,
) -> None:
    uav3, server = signer(store, "uav3"), signer(store, "obstacle_server")
    real_ns = time.time_ns
    try:
        time.time_ns = lambda: real_ns() - 30_000_000_000
        old_state, old_obstacles = wire(uav3, state(3)), wire(server, ObstacleArray())
    finally:
        time.time_ns = real_ns
    g, sink = guard(store, names.agent_state(3))
    assert not admit(g, old_state) and sink.reports == []  # transient-local backlog of a late joiner
    latched, sink2 = guard(store, names.OBSTACLES, latched=True)
    assert admit(latched, old_obstacles)
    assert not admit(latched, old_obstacles) and sink2.reports == []  # the same message again: silent
    forged, sink3 = guard(store, names.OBSTACLES, latched=True)
    assert not admit(forged, wire(signer(store, "uav2"), ObstacleArray()))
    assert sink3.reports[0][2] == Alarm.REASON_ROLE


def test_agent_state_array_elements_cannot_be_verified_so_a_signed_run_drops_them(store: Path) -> None:
    g, sink = guard(store, names.AGENT_STATES)
    arr = AgentStateArray()
    states = [state(1), state(4)]
    signer(store, "uav1").sign(states[0])
    arr.states = states
    assert not g.admit_array(arr)
    assert arr.states == []
    assert [r[2] for r in sink.reports] == [Alarm.REASON_BAD_SIGNATURE, Alarm.REASON_UNSIGNED]


def test_plausibility_check_sees_only_validly_signed_messages(store: Path) -> None:
    seen = []

    def check(msg, now_ns):
        seen.append(msg.step)
        return "jump" if msg.step == 9 else None

    g, sink = guard(store, names.AFFINE, check=check)
    planner = signer(store, "affine_planner")
    a = AffineTransform()
    a.step = 1
    assert admit(g, wire(planner, a))
    a2 = AffineTransform()
    a2.step = 9
    assert not admit(g, wire(planner, a2))
    assert not admit(g, unsigned(AffineTransform()))
    assert seen == [1, 9]
    assert [r[2] for r in sink.reports] == [Alarm.REASON_IMPLAUSIBLE, Alarm.REASON_UNSIGNED]


def test_staleness_is_judged_at_the_reception_time_not_when_the_callback_runs(store: Path) -> None:
    """A receiver whose queue lags behind a flood: a genuine message received 0.5 s after it was
    signed is admitted even when its callback runs 5 s later; one that arrived 5 s late (held
    back on the wire) is stale. The reception time is rclpy's message info's, system clock ns."""
    g, sink = guard(store, names.agent_state(3), max_age=2.0, max_future=0.5)
    uav3 = signer(store, "uav3")
    assert admit(g, wire(uav3, state(3, step=1)))  # first contact
    real_ns = time.time_ns
    signed_at = real_ns() - 5_000_000_000
    try:
        time.time_ns = lambda: signed_at
        queued = wire(uav3, state(3, step=2))
        held_back = wire(uav3, state(3, step=3))
    finally:
        time.time_ns = real_ns
    assert g.admit(*queued, {"received_timestamp": signed_at + 500_000_000})
    assert not g.admit(*held_back, {"received_timestamp": real_ns()})
    assert sink.reports[-1][2] == Alarm.REASON_STALE
    assert auth_module.reception_ns({"received_timestamp": 0}) is None  # no reception time: the callback's
    assert auth_module.reception_ns({"received_timestamp": real_ns() - 30_000_000_000}) is not None  # a long queue
    assert auth_module.reception_ns({"received_timestamp": real_ns() - 120_000_000_000}) is None  # a stepped clock


def test_only_the_agent_may_command_its_aircraft(store: Path) -> None:
    """/uav1/cmd_accel (the bridge's input): uav1's signed command passes; an unsigned one, one
    signed by another agent, by uav1's bridge or by a key outside the roster is refused."""
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

    from formation_msgs.msg import AccelCommand, Alarm

    def command(agent_id: int = 1) -> AccelCommand:
        m = AccelCommand(agent_id=agent_id)
        m.acceleration.x = 2.0
        return m

    g, sink = guard(store, names.agent_command(1))
    assert admit(g, wire(signer(store, "uav1"), command()))
    assert not admit(g, unsigned(command()))
    assert not admit(g, wire(signer(store, "uav2"), command(2)))
    assert not admit(g, wire(signer(store, "bridge1"), command()))
    assert not admit(g, wire(Signer("uav1", Ed25519PrivateKey.generate()), command()))
    reasons = [r for _, _, r, _ in sink.reports]
    assert reasons == [Alarm.REASON_UNSIGNED, Alarm.REASON_ROLE, Alarm.REASON_ROLE, Alarm.REASON_BAD_SIGNATURE]


def test_copies_of_accepted_messages_and_unsigned_ones_are_refused_undecoded(store: Path, monkeypatch) -> None:
    """A flood of copies of a genuine message or of unsigned states costs the receiver no
    decoding and no signature check; a copy whose bytes were altered is still verified."""
    g, sink = guard(store, names.agent_state(3))
    uav3 = signer(store, "uav3")
    decoded, verified = [], []
    real_decode, real_verify = auth_module.deserialize_message, g.roster.verify
    monkeypatch.setattr(auth_module, "deserialize_message", lambda raw, t: decoded.append(1) or real_decode(raw, t))
    monkeypatch.setattr(g.roster, "verify", lambda *a: verified.append(1) or real_verify(*a))
    got: list[int] = []
    on_message = auth_module.guarded(lambda m: got.append(int(m.step)), g, AgentState)
    first = uav3.sign(state(3, step=1))
    second = uav3.sign(state(3, step=2))
    on_message(first, {})
    on_message(second, {})
    assert got == [1, 2] and len(decoded) == len(verified) == 2
    for _ in range(100):
        on_message(second, {})  # the sender's latest again: a silent duplicate
        on_message(first, {})  # an older accepted one: a replay, alarmed
        on_message(serialize_message(state(3, step=3)), {})  # unsigned
    assert got == [1, 2] and len(decoded) == len(verified) == 2  # none decoded, none verified
    assert g.refused_undecoded == 300
    reasons = [r[2] for r in sink.reports]
    assert reasons.count(Alarm.REASON_REPLAY) == 100 and reasons.count(Alarm.REASON_UNSIGNED) == 100
    assert all(r[1] == "uav3" for r in sink.reports if r[2] == Alarm.REASON_REPLAY)
    # the genuine signature over other bytes (step + 1, as the state_ahead forger): verified, refused
    msg = deserialize_message(second, AgentState)
    msg.step += 1
    forged = serialize_message(msg)
    on_message(forged, {})
    assert got == [1, 2] and len(verified) == 3 and sink.reports[-1][2] == Alarm.REASON_BAD_SIGNATURE


def test_a_guarded_callback_drains_the_reader_history_and_finds_the_genuine_sample(store: Path) -> None:
    """One executor callback takes what the history holds (up to DRAIN more): a genuine state
    queued behind DRAIN - 1 unsigned ones reaches the node in the same callback."""
    g, _ = guard(store, names.agent_state(3))
    uav3 = signer(store, "uav3")
    junk = serialize_message(state(3, step=9))
    history = [(junk, {}) for _ in range(auth_module.DRAIN - 1)] + [(uav3.sign(state(3, step=7)), {})]
    history += [(junk, {}) for _ in range(10)]
    got: list[int] = []
    on_message = auth_module.guarded(
        lambda m: got.append(int(m.step)), g, AgentState, lambda: history.pop(0) if history else None
    )
    on_message(junk, {})  # what the executor took
    assert got == [7]
    assert len(history) == 10  # at most DRAIN taken per callback: the executor serves the others
    on_message(junk, {})
    assert not history and g.refused_undecoded == auth_module.DRAIN + 11


def test_an_unchanged_message_republished_soon_goes_out_as_the_same_bytes(store: Path, monkeypatch) -> None:
    """A lockstep re-send of an unchanged sample (the same key) within REUSE_MAX_AGE is the very
    signed message again (no new signature; a receiver that has it refuses it undecoded and
    silently); a changed sample, one without a key, or one republished later than REUSE_MAX_AGE
    is signed anew and accepted."""

    class Wire:
        def __init__(self) -> None:
            self.sent: list[bytes] = []

        def publish(self, raw: bytes) -> None:
            self.sent.append(raw)

    out = Wire()
    pub = auth_module.SignedPublisher(out, signer(store, "uav3"))
    g, sink = guard(store, names.agent_state(3))
    got: list[int] = []
    on_message = auth_module.guarded(lambda m: got.append(int(m.step)), g, AgentState)
    msg = state(3, step=1)
    pub.publish(msg, key=1)
    pub.publish(msg, key=1)  # the re-send, at once
    assert out.sent[0] == out.sent[1] and pub.reused == 1
    assert bytes(msg.auth.signature) == out.sent[0][-64:]
    msg.step = 2
    pub.publish(msg, key=2)  # changed: signed anew
    pub.publish(msg)  # no key: signed anew
    assert len(set(out.sent)) == 3 and pub.reused == 1
    pub.publish(msg, key=2)
    real_ns = time.time_ns
    later = real_ns() + int((auth_module.REUSE_MAX_AGE + 0.1) * 1e9)  # within MAX_FUTURE of the receiver
    monkeypatch.setattr(time, "time_ns", lambda: later)
    pub.publish(msg, key=2)  # unchanged, but its last signature is older than REUSE_MAX_AGE: a fresh one
    monkeypatch.setattr(time, "time_ns", real_ns)
    assert len(out.sent) == 6 and len(set(out.sent)) == 5 and pub.reused == 1
    for raw in out.sent:
        on_message(raw, {})
    assert got == [1, 2, 2, 2, 2] and sink.reports == [] and g.refused_undecoded == 1


def test_an_alarm_naming_an_unknown_node_is_published_again_once_the_graph_knows_it() -> None:
    """The graph may list a forger's endpoint before its node's name (a new service client under
    load): the alarm goes out at once with rclpy's unknown-node name and again, with the same
    count, once ``resolve`` names the node; an alarm that named its publisher is not repeated."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from formation_ros import qos

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "0")))
    try:
        node = rclpy.create_node("receiver", context=context)
        heard: list[Alarm] = []
        node.create_subscription(Alarm, names.ALARMS, heard.append, qos.ALARMS_OBSERVED)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        sink = auth_module.AlarmSink(node)
        unknown = f"_NODE_NAMESPACE_UNKNOWN_/{auth_module.UNKNOWN_NODE} gid=01"
        answers = iter([unknown, unknown, "/intruder gid=01"])
        sink.report("/formation/add_obstacle", "uav3", Alarm.REASON_ROLE, "no", unknown, resolve=lambda: next(answers))
        sink.report("/uav1/state", "uav9", Alarm.REASON_UNKNOWN_SENDER, "no", "/rogue gid=02")
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and len(heard) < 3:
            executor.spin_once(timeout_sec=0.05)
        for _ in range(20):  # nothing more comes
            executor.spin_once(timeout_sec=0.05)
        by_topic = {}
        for a in heard:
            by_topic.setdefault(a.topic, []).append(a.publisher_gid)
        assert by_topic == {"/formation/add_obstacle": [unknown, "/intruder gid=01"], "/uav1/state": ["/rogue gid=02"]}
        assert [a.count for a in heard if a.topic == "/formation/add_obstacle"] == [1, 1]
        assert not sink._renames  # the renaming timer is gone
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
