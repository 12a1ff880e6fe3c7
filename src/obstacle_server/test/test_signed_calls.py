"""Signed service calls at node level: a secure obstacle server (and planner) serve the operator's
signed calls and refuse, with the reason in the response and an alarm on /formation/alarms,
unsigned, badly signed, wrong-role and replayed ones (formation_ros.signed_services).

The servers are real processes given the roster and their own key, as ``formation launch``
gives them; the test process calls through DDS like ``formation obstacle`` does. The oracle of
"refused" is the server's own state afterwards (``list_obstacles``), not only its answer.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from formation_ros.auth import Signer  # noqa: E402
from formation_ros.keys import create_keystore, key_paths, load_private_key, private_key_path, swarm_members  # noqa: E402
from formation_ros.signed_services import sign_request  # noqa: E402
from formation_ros.testing import ProcessProbe, probe_processes, start_logged  # noqa: E402

from formation_msgs.msg import AffineKeyframe, Alarm, Obstacle  # noqa: E402
from formation_msgs.srv import AddObstacle, ListObstacles, RemoveObstacle, SetManeuver  # noqa: E402
from formation_ros import auth, names, qos  # noqa: E402

pytestmark = pytest.mark.ros

DOMAIN_ID = int(os.environ["ROS_DOMAIN_ID"])
WAIT = 60.0  # s, longest wait for any one event (start-up and discovery on a loaded machine; 15 s was too short)
ROOT = Path(__file__).resolve().parents[3]
SCENARIO = """\
name: signed_calls_test
dt: 0.1
duration: 10
formation:
  nominal: [[20, 0], [10, 10], [10, -10], [0, 10], [0, -10], [-10, 10], [-10, -10]]
  edges: [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]
  leaders: [1, 2, 3]
initial:
  positions: [[-60, -50], [-54, -50], [-48, -50], [-42, -50], [-36, -50], [-30, -50], [-24, -50]]
maneuver: [{t: 0}, {t: 10, b: [50, 0]}]
obstacles:
  - {rect: [-10, -5, 60, 6], id: wall}
"""


def secure_env(store: Path, member: str) -> dict[str, str]:
    """A server's environment as the launcher writes it: the roster and its own key only."""
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(DOMAIN_ID),
        FASTDDS_BUILTIN_TRANSPORTS="UDPv4",
        PYTHONUNBUFFERED="1",
        FORMATION_ROSTER=str(store / "roster.yaml"),
        FORMATION_KEYS=os.pathsep.join(key_paths(store, [member])),
        FORMATION_INSECURE="0",
    )
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return env


@dataclass
class Harness(ProcessProbe):
    store: Path = Path()
    alarms: list[Alarm] = field(default_factory=list)

    def spin_until(self, done: Callable[[], bool], timeout: float = WAIT, every=None) -> bool:
        return super().spin_until(done, timeout, every)

    def call(self, srv_type, name: str, request, signer: Signer | None = None):
        """Call ``name`` with ``request`` (signed by ``signer`` right before, when given). One
        client per service for the module, as a caller keeps it: an alarm that names a caller
        the server's graph did not yet know is completed once it does, which needs the caller's
        request writer still there."""
        sign = None if signer is None else (lambda: sign_request(request, name, signer))
        return super().call(srv_type, name, request, WAIT, before=sign)

    def ids(self) -> list[str]:
        return [o.id for o in self.call(ListObstacles, names.LIST_OBSTACLES, ListObstacles.Request()).obstacles]

    def signer(self, name: str) -> Signer:
        return Signer(name, load_private_key(private_key_path(self.store, name)))

    def alarm(self, service: str, reason: int, sender: str, naming: str = "") -> Alarm:
        """The first alarm of ``service``, ``reason`` and ``sender`` whose publishers include
        ``naming`` (an alarm is published again once the graph knows a caller's node name)."""

        def seen() -> Alarm | None:
            return next(
                (
                    a
                    for a in self.alarms
                    if a.topic == service and a.reason == reason and a.sender == sender and naming in a.publisher_gid
                ),
                None,
            )

        assert self.spin_until(lambda: seen() is not None), [(a.topic, a.sender, a.reason) for a in self.alarms]
        return seen()


@pytest.fixture(scope="module")
def harness(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Harness]:
    tmp = tmp_path_factory.mktemp("signed_calls")
    store = tmp / "keys"
    create_keystore(store, swarm_members(7), scenario="signed_calls_test")
    scenario = tmp / "scenario.yaml"
    scenario.write_text(SCENARIO)
    procs = []
    for module, member in (("obstacle_server.node", "obstacle_server"), ("affine_planner_node.node", "affine_planner")):
        cmd = [sys.executable, "-m", module, "--ros-args", "-p", f"scenario:={scenario}"]
        log = tmp / f"{member}.log"
        procs.append((start_logged(cmd, secure_env(store, member), log), log))
    # not the operator's node name: an alarm names the callers the roster does not list
    with probe_processes(procs, DOMAIN_ID, "intruder") as probe:
        h = Harness(probe.procs, probe.node, probe.executor, store=store)
        probe.node.create_subscription(Alarm, names.ALARMS, h.alarms.append, qos.ALARMS_OBSERVED)
        yield h


def disc(ident: str, x: float) -> AddObstacle.Request:
    req = AddObstacle.Request()
    req.obstacle = Obstacle(
        id=ident, shape=Obstacle.SHAPE_CIRCLE, geometry=[x, 0.1, 2.5], appear_at=-float("inf"), vanish_at=float("inf")
    )
    return req


def test_the_operators_signed_call_is_served_and_a_replay_of_it_refused(harness: Harness) -> None:
    req = disc("signed", 100.0)
    res = harness.call(AddObstacle, names.ADD_OBSTACLE, req, harness.signer("operator"))
    assert res.success, res.message
    assert res.message == "added signed" and "signed" in harness.ids()
    assert harness.call(RemoveObstacle, names.REMOVE_OBSTACLE, RemoveObstacle.Request(id="signed")).success is False
    # the very call again (a recorded request replayed): refused, and the obstacle stays removed
    removed = harness.call(
        RemoveObstacle, names.REMOVE_OBSTACLE, RemoveObstacle.Request(id="signed"), harness.signer("operator")
    )
    assert removed.success, removed.message
    replayed = harness.call(AddObstacle, names.ADD_OBSTACLE, req)  # signed above, not re-signed
    assert not replayed.success and replayed.message.startswith("refused (replay)"), replayed.message
    assert "signed" not in harness.ids()
    harness.alarm(names.ADD_OBSTACLE, Alarm.REASON_REPLAY, "operator")


def test_unsigned_call_is_refused_with_the_reason_and_alarmed(harness: Harness) -> None:
    res = harness.call(AddObstacle, names.ADD_OBSTACLE, disc("unsigned", 120.0))
    assert not res.success and res.message.startswith("refused (unsigned)"), res.message
    assert "unsigned" not in harness.ids()
    alarm = harness.alarm(names.ADD_OBSTACLE, Alarm.REASON_UNSIGNED, "")
    assert alarm.receiver == "/obstacle_server"
    # the unsigned remove of a scenario obstacle (an attacker clearing the path) is refused too
    res = harness.call(RemoveObstacle, names.REMOVE_OBSTACLE, RemoveObstacle.Request(id="wall"))
    assert not res.success and res.message.startswith("refused (unsigned)"), res.message
    assert "wall" in harness.ids()


def test_badly_signed_call_is_refused(harness: Harness) -> None:
    req = sign_request(disc("tampered", 140.0), names.ADD_OBSTACLE, harness.signer("operator"))
    req.obstacle.geometry = [140.0, 0.1, 40.0]  # a bigger disc than the operator signed
    res = harness.call(AddObstacle, names.ADD_OBSTACLE, req)
    assert not res.success and res.message.startswith("refused (bad signature)"), res.message
    # a signature for another service does not carry over either
    other = RemoveObstacle.Request(id="wall")
    sign_request(other, names.ADD_OBSTACLE, harness.signer("operator"))
    res = harness.call(RemoveObstacle, names.REMOVE_OBSTACLE, other)
    assert not res.success and res.message.startswith("refused (bad signature)"), res.message
    assert "tampered" not in harness.ids() and "wall" in harness.ids()
    harness.alarm(names.ADD_OBSTACLE, Alarm.REASON_BAD_SIGNATURE, "operator")


def test_a_swarm_members_key_may_not_call_and_the_alarm_names_the_caller(harness: Harness) -> None:
    res = harness.call(AddObstacle, names.ADD_OBSTACLE, disc("stolen", 160.0), harness.signer("uav3"))
    assert not res.success, res.message
    assert res.message == f"refused (role violation): uav3 (agent) may not call {names.ADD_OBSTACLE}"
    assert "stolen" not in harness.ids()
    first = harness.alarm(names.ADD_OBSTACLE, Alarm.REASON_ROLE, "uav3")
    # the caller is named at once, or (its node not yet discovered by the server) in the same
    # alarm published again (formation_ros.auth.AlarmSink._rename_later)
    assert "/intruder gid=" in first.publisher_gid or auth.UNKNOWN_NODE in first.publisher_gid, first.publisher_gid
    alarm = harness.alarm(names.ADD_OBSTACLE, Alarm.REASON_ROLE, "uav3", naming="/intruder gid=")
    assert alarm.count == first.count


def test_set_maneuver_serves_the_operator_only(harness: Harness) -> None:
    def request() -> SetManeuver.Request:
        frame = AffineKeyframe(t=30.0, a=[1.0, 0.0, 0.0, 1.0], b=[80.0, 0.1])
        return SetManeuver.Request(keyframes=[frame], relative=True)

    refused = harness.call(SetManeuver, names.SET_MANEUVER, request(), harness.signer("virtual_leader"))
    assert refused.message.startswith("refused (role violation)"), refused.message
    unsigned = harness.call(SetManeuver, names.SET_MANEUVER, request())
    assert unsigned.message.startswith("refused (unsigned)"), unsigned.message
    signed = request()
    res = harness.call(SetManeuver, names.SET_MANEUVER, signed, harness.signer("operator"))
    assert res.success and res.message.startswith("maneuver revision 1"), res.message
    replayed = harness.call(SetManeuver, names.SET_MANEUVER, signed)
    assert replayed.message.startswith("refused (replay)"), replayed.message
    harness.alarm(names.SET_MANEUVER, Alarm.REASON_ROLE, "virtual_leader")


def test_formation_obstacle_cli_signs_with_the_keystores_operator_key(harness: Harness, capsys) -> None:
    from formation_bringup.cli import main

    common = ["--domain", str(DOMAIN_ID), "--wait", str(WAIT)]
    add = ["obstacle", "add", "--id", "from_cli", "--circle", "180", "0.1", "3", *common]
    assert main([*add, "--insecure"]) == 1
    assert "refused (unsigned)" in capsys.readouterr().out
    assert main([*add, "--keys", str(harness.store)]) == 0
    assert capsys.readouterr().out.strip() == "added from_cli"
    assert "from_cli" in harness.ids()
    assert main(["obstacle", "remove", "from_cli", *common, "--keys", str(harness.store)]) == 0
    assert "from_cli" not in harness.ids()
    assert main(["obstacle", "list", *common, "--keys", str(harness.store)]) == 0
    assert "wall" in capsys.readouterr().out
    assert main(["obstacle", "add", "--circle", "1", "2", "3", *common, "--keys", str(harness.store / "nowhere")]) == 2
    assert "operator.pem" in capsys.readouterr().err
