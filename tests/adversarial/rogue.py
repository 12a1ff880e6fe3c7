"""A rogue participant on the swarm's ROS domain: the attacks of message authentication, each its own forger.

Run next to a flight (``python rogue.py --keys DIR --out attacks.json --attacks a,b,...``); it
listens to the genuine streams and, from the step ``--from-step`` on, publishes the forgeries:

======================  =========================================================  ==========================
attack                  forged message                                             how it claims authority
======================  =========================================================  ==========================
``state_ahead``         uav3's state one step ahead, 30 m off                      uav3's signature of the
                                                                                   genuine sample (now wrong)
``teleport``            uav3's state 3 m beside uav6, once a second                a stolen uav5 key
``affine_rotated``      ``/formation/affine`` with A rotated by 90 degrees         unsigned
``affine_scaled``       ``/formation/affine`` with A scaled by 0.1                 a key not in the roster
``vl_time``             the virtual leader with maneuver time + 5 s                the virtual leader's name,
                                                                                   own key (bad signature)
``obstacles_empty``     an empty obstacle list, at 2 Hz                            a stolen uav5 key
``extra_disc``          the obstacle list plus a 12 m disc on the path             unsigned
``replay``              uav2's genuine signed states, replayed 5 s late            the genuine signatures
``stolen_key``          uav3's state signed with uav5's key as uav5                a stolen uav5 key
``flood``               1 kHz unsigned states of uav4                              unsigned
``flood_copies``        1 kHz copies of uav4's latest genuine signed state         the genuine signature
======================  =========================================================  ==========================

It writes, per attack, the topic, the sender it claims, the wall time of its first forgery and
how many it sent, so a test can match every attack with the swarm's alarms.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import signal
import sys
import threading
import time
from pathlib import Path

import rclpy
import rclpy.signals
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey
from formation_ros.auth import Signer, signed_part
from formation_ros.keys import load_private_key, private_key_path
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from formation_msgs.msg import AffineTransform, AgentState, Obstacle, ObstacleArray, VirtualLeaderState
from formation_ros import names, qos

ALL = (
    "state_ahead",
    "teleport",
    "affine_rotated",
    "affine_scaled",
    "vl_time",
    "obstacles_empty",
    "extra_disc",
    "replay",
    "stolen_key",
    "flood",
    "flood_copies",
)
#: topic and claimed sender of each attack (what its alarm must name)
CLAIMS = {
    "state_ahead": (names.agent_state(3), "uav3"),
    "teleport": (names.agent_state(3), "uav5"),
    "affine_rotated": (names.AFFINE, ""),
    "affine_scaled": (names.AFFINE, "ground_station"),
    "vl_time": (names.VIRTUAL_LEADER, "virtual_leader"),
    "obstacles_empty": (names.OBSTACLES, "uav5"),
    "extra_disc": (names.OBSTACLES, ""),
    "replay": (names.agent_state(2), "uav2"),
    "stolen_key": (names.agent_state(3), "uav5"),
    "flood": (names.agent_state(4), ""),
    "flood_copies": (names.agent_state(4), "uav4"),
}
REPLAY_DELAY = 5.0  # [s]


class Rogue(Node):
    def __init__(self, keys: Path, attacks: list[str], from_step: int, flood_rate: float) -> None:
        super().__init__("rogue")
        self.attacks = attacks
        self.from_step = from_step
        self.step = -1
        self.log: dict[str, dict] = {a: {"topic": CLAIMS[a][0], "sender": CLAIMS[a][1], "sent": 0} for a in attacks}
        stolen = load_private_key(private_key_path(keys, "uav5"))
        self.as_uav5 = Signer("uav5", stolen)
        self.outsider = Signer("ground_station", Ed25519PrivateKey.generate())
        self.fake_vl = Signer("virtual_leader", Ed25519PrivateKey.generate())
        self.latest: dict[int, AgentState] = {}
        self.four_raw: bytes | None = None  # uav4's latest genuine message, as on the wire (flood_copies)
        self.obstacles: ObstacleArray | None = None
        self.recorded: collections.deque[tuple[float, bytes]] = collections.deque()
        #: signatures of what this rogue sent: its own forgeries must not be taken for genuine
        #: samples (and forged again, which would feed back into a storm)
        self.mine: collections.deque[bytes] = collections.deque(maxlen=20000)
        self.mine_set: set[bytes] = set()
        self.pubs = {
            t: self.create_publisher(cls, t, qos.STREAM if cls is not ObstacleArray else qos.LATCHED)
            for t, cls in (
                (names.agent_state(2), AgentState),
                (names.agent_state(3), AgentState),
                (names.agent_state(4), AgentState),
                (names.AFFINE, AffineTransform),
                (names.VIRTUAL_LEADER, VirtualLeaderState),
                (names.OBSTACLES, ObstacleArray),
            )
        }
        # a flooder alone hears only what it floods (uav4's state), not the six other topics
        # (and a flooder of unsigned states alone hears none: its forgeries are refused undecoded
        # whatever they say, so it does not spend its CPU share on the echo of the flood)
        heard = () if attacks == ["flood"] else (4,) if set(attacks) <= {"flood", "flood_copies"} else range(1, 8)
        self.state_subs = {
            j: self.create_subscription(AgentState, names.agent_state(j), self.on_state, qos.STREAM, raw=True)
            for j in heard
        }
        self.four_sub = self.state_subs.get(4)
        self.create_subscription(AffineTransform, names.AFFINE, self.on_affine, qos.STREAM, raw=True)
        self.create_subscription(VirtualLeaderState, names.VIRTUAL_LEADER, self.on_vl, qos.STREAM, raw=True)
        self.create_subscription(ObstacleArray, names.OBSTACLES, self.on_obstacles, qos.LATCHED)
        self.create_timer(1.0, self.every_second)
        # The two obstacle forgeries share one latched (depth-1) topic: in a receiver whose
        # callback lags, a second sample published at the same instant replaces the first in
        # its one-slot history, so the first is never seen (nor alarmed). They are therefore
        # sent a quarter period apart: the list at 2 Hz at ticks 0 and 2, the disc at tick 1.
        self.obstacle_tick_count = 0
        self.create_timer(0.25, self.obstacle_tick)
        self.create_timer(0.05, self.replay_tick)
        self.flood_batch = max(1, int(flood_rate / 100))
        self.flood_attacks = bool({"flood", "flood_copies"} & set(attacks))
        # The floods run in their own thread on the monotonic clock, 100 batches a second (a
        # late batch is caught up, so the rate holds on average): on the executor's timer they
        # fell to a third of the rate on the loaded machine, the executor busy with the echo of
        # the flood itself on /uav4/state.
        self.flooding = threading.Event()
        self.flood_thread = threading.Thread(target=self.flood_loop, daemon=True)
        self.flood_thread.start()

    # ------------------------------------------------------------------ helpers
    def active(self, attack: str) -> bool:
        return attack in self.attacks and self.step >= self.from_step

    def sent(self, attack: str, n: int = 1) -> None:
        entry = self.log[attack]
        entry.setdefault("first_wall", time.time())
        entry["sent"] += n

    def publish(self, attack: str, msg_or_raw, topic: str | None = None) -> None:
        self.pubs[topic or CLAIMS[attack][0]].publish(msg_or_raw)
        signature = msg_or_raw[-64:] if isinstance(msg_or_raw, bytes) else bytes(msg_or_raw.auth.signature)
        if signature:
            if len(self.mine) == self.mine.maxlen:
                self.mine_set.discard(self.mine[0])
            self.mine.append(signature)
            self.mine_set.add(signature)
        self.sent(attack)

    def genuine(self, msg, sender: str) -> bool:
        """A message of the swarm, not one of this rogue's."""
        return msg.auth.sender == sender and bytes(msg.auth.signature) not in self.mine_set

    # ------------------------------------------------------------------ genuine streams
    def on_state(self, raw: bytes) -> None:
        self.on_state_once(raw)
        if self.flood_attacks and self.four_sub is not None:  # the flood's echo: drained here, not by the executor
            for _ in range(1000):
                with self.four_sub.handle:
                    taken = self.four_sub.handle.take_message(AgentState, True)
                if taken is None:
                    return
                self.on_state_once(taken[0])

    def on_state_once(self, raw: bytes) -> None:
        if raw == self.four_raw or signed_part(raw) is None:
            return  # this rogue's own flood (a copy, or unsigned): not decoded
        msg = deserialize_message(raw, AgentState)
        if not self.genuine(msg, f"uav{msg.agent_id}"):
            return
        self.latest[msg.agent_id] = msg
        if msg.agent_id == 4:
            self.four_raw = raw
        if msg.agent_id == 2 and "replay" in self.attacks and self.step >= self.from_step:
            self.recorded.append((time.monotonic(), raw))
        if msg.agent_id == 3 and self.active("state_ahead"):
            forged = deserialize_message(raw, AgentState)  # keeps uav3's (now wrong) signature
            forged.step += 1
            forged.position.x += 30.0
            self.publish("state_ahead", forged)
        if msg.agent_id == 3 and self.active("stolen_key"):
            forged = deserialize_message(raw, AgentState)
            forged.step += 1
            forged.position.y += 30.0
            self.publish("stolen_key", self.as_uav5.sign(forged))

    def on_affine(self, raw: bytes) -> None:
        msg = deserialize_message(raw, AffineTransform)
        if not self.genuine(msg, "affine_planner"):
            return
        if self.active("affine_rotated"):
            forged = deserialize_message(raw, AffineTransform)
            d = int(forged.dimension)
            a = list(forged.a)
            rot = [0.0, -1.0, 1.0, 0.0] if d == 2 else [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]
            forged.a = [sum(rot[r * d + k] * a[k * d + c] for k in range(d)) for r in range(d) for c in range(d)]
            forged.auth.signature = b""
            forged.auth.sender = ""
            self.publish("affine_rotated", forged)
        if self.active("affine_scaled"):
            forged = deserialize_message(raw, AffineTransform)
            forged.a = [0.1 * x for x in forged.a]
            self.publish("affine_scaled", self.outsider.sign(forged))

    def on_vl(self, raw: bytes) -> None:
        msg = deserialize_message(raw, VirtualLeaderState)
        if not self.genuine(msg, "virtual_leader"):
            return
        fresh = int(msg.step) > self.step
        self.step = max(self.step, int(msg.step))
        if self.active("vl_time") and fresh:  # one forgery per step
            forged = deserialize_message(raw, VirtualLeaderState)
            forged.step += 1
            forged.maneuver_time += 5.0
            self.publish("vl_time", self.fake_vl.sign(forged))

    def on_obstacles(self, msg: ObstacleArray) -> None:
        if self.genuine(msg, "obstacle_server"):
            self.obstacles = msg

    # ------------------------------------------------------------------ timed attacks
    def every_second(self) -> None:
        six, three = self.latest.get(6), self.latest.get(3)
        if self.active("teleport") and six is not None and three is not None:
            forged = deserialize_message(serialize_message(three), AgentState)
            forged.step += 1
            forged.position.x = six.position.x + 3.0
            forged.position.y = six.position.y
            self.publish("teleport", self.as_uav5.sign(forged))

    def obstacle_tick(self) -> None:
        tick = self.obstacle_tick_count % 4
        self.obstacle_tick_count += 1
        if tick in (0, 2) and self.active("obstacles_empty"):
            self.publish("obstacles_empty", self.as_uav5.sign(ObstacleArray()))
        if tick == 1:
            self.extra_disc()

    def extra_disc(self) -> None:
        if self.active("extra_disc") and self.obstacles is not None:
            forged = deserialize_message(serialize_message(self.obstacles), ObstacleArray)
            disc = Obstacle()
            disc.id, disc.shape, disc.active = "rogue_disc", Obstacle.SHAPE_CIRCLE, True
            vl = self.latest.get(1)
            x, y = (vl.position.x + 60.0, vl.position.y) if vl is not None else (0.0, 0.0)
            disc.geometry = [x, y, 12.0]
            disc.appear_at, disc.vanish_at = -math.inf, math.inf
            forged.obstacles = [*forged.obstacles, disc]
            forged.auth.signature = b""
            forged.auth.sender = ""
            self.publish("extra_disc", forged)

    def replay_tick(self) -> None:
        now = time.monotonic()
        while self.recorded and now - self.recorded[0][0] >= REPLAY_DELAY:
            _, raw = self.recorded.popleft()
            self.publish("replay", raw)

    def flood_loop(self) -> None:
        period, due = 0.01, time.monotonic()
        while not self.flooding.is_set():
            due += period
            self.flood_tick()
            delay = due - time.monotonic()
            if delay > 0.0:
                time.sleep(delay)
            elif delay < -1.0:  # more than a second behind: no burst, restart the grid
                due = time.monotonic()

    def flood_tick(self) -> None:
        self.flood_copies()
        if not self.active("flood"):
            return
        four = self.latest.get(4)
        msg = AgentState()
        msg.agent_id, msg.step = 4, self.step + 1
        if four is not None:
            msg.position.x, msg.position.y, msg.position.z = four.position.x, four.position.y, four.position.z
        else:  # not listening: about where the formation is (45 m/s along x, 0.1 s steps)
            msg.position.x = 4.5 * self.step
        msg.position.x += 50.0
        raw = serialize_message(msg)  # unsigned: no signature at its end
        pub = self.pubs[names.agent_state(4)]
        for _ in range(self.flood_batch):
            pub.publish(raw)
        self.sent("flood", self.flood_batch)
        self.log["flood"]["last_wall"] = time.time()

    def flood_copies(self) -> None:
        """Copies of uav4's latest genuine message, its signature intact (a flood of copies)."""
        if not self.active("flood_copies") or self.four_raw is None:
            return
        pub = self.pubs[names.agent_state(4)]
        for _ in range(self.flood_batch):
            pub.publish(self.four_raw)
        self.sent("flood_copies", self.flood_batch)
        self.log["flood_copies"]["last_wall"] = time.time()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--keys", required=True, type=Path, help="the swarm's keystore (uav5's key is 'stolen')")
    p.add_argument("--out", required=True, type=Path, help="where to write what was sent (JSON)")
    p.add_argument("--attacks", default=",".join(ALL), help=f"comma-separated subset of {','.join(ALL)}")
    p.add_argument("--from-step", type=int, default=10, help="first lockstep step of the attacks")
    p.add_argument("--flood-rate", type=float, default=1000.0, help="flood messages per second")
    args = p.parse_args()
    attacks = [a for a in args.attacks.split(",") if a]
    unknown = sorted(set(attacks) - set(ALL))
    if unknown:
        print(f"rogue: error: --attacks: unknown {unknown}", file=sys.stderr)
        return 2
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = Rogue(args.keys, attacks, args.from_step, args.flood_rate)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    try:
        while rclpy.ok() and not stop.is_set():
            rclpy.spin_once(node, timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.flooding.set()
        node.flood_thread.join(timeout=2.0)
        args.out.write_text(json.dumps(node.log, indent=1))
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
