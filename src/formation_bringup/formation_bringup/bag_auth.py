"""Signed samples in a bag: ``formation analyze`` verifies them as the live receivers do.

The recorder stores every message as the exact bytes it received, so a bag keeps each sample's
signature verifiable. ``formation launch --record`` stores the run's roster (public keys only)
in the bag's custom data (:data:`ROSTER_META`); :class:`BagVerifier` then drops unsigned,
forged, role-violating and replayed samples before the flight log sees them. The age window
does not apply to a bag (its stamps are as old as the recording). The alarms the swarm raised
during the flight are recorded on ``/formation/alarms`` and summarised as the monitor does.
"""

from __future__ import annotations

import base64
import os
import re
from pathlib import Path
from typing import Any

from formation_ros.auth import Guard
from formation_ros.keys import ROSTER_FILE, Roster, parse_roster
from rclpy.serialization import deserialize_message

from formation_msgs.msg import (
    AffineTransform,
    AgentState,
    Alarm,
    ManeuverPlan,
    NominalFormation,
    ObstacleArray,
    VirtualLeaderState,
)
from formation_ros import names

#: custom data key of the roster (base64 of roster.yaml) in a bag recorded by formation launch
ROSTER_META = "auth.roster_b64"
_STATE = re.compile(r"^/uav\d+/(state|vehicle_state)$")
_TYPES = {
    names.NOMINAL: NominalFormation,
    names.MANEUVER: ManeuverPlan,
    names.AFFINE: AffineTransform,
    names.VIRTUAL_LEADER: VirtualLeaderState,
    names.OBSTACLES: ObstacleArray,
}


def roster_meta(directory: str | os.PathLike) -> str:
    """The value of :data:`ROSTER_META` for the keystore (or roster file) at ``directory``."""
    p = Path(directory)
    p = p / ROSTER_FILE if p.is_dir() else p
    return base64.b64encode(p.read_bytes()).decode()


def roster_from_custom(custom: dict[str, str]) -> Roster | None:
    """The roster a bag carries, or None (a bag of an --insecure run, or not from formation launch)."""
    text = custom.get(ROSTER_META)
    if not text:
        return None
    return parse_roster(base64.b64decode(text).decode(), f"bag custom data {ROSTER_META}")


class _Counts:
    """An AlarmSink stand-in: counts per topic, sender and reason."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}

    def report(self, topic: str, sender: str, reason: int, detail: str, gid: str, expected=frozenset()) -> None:
        from formation_ros.auth import REASON_NAMES

        key = f"{topic} {sender or '?'} {REASON_NAMES[reason]}"
        self.counts[key] = self.counts.get(key, 0) + 1


class BagVerifier:
    """``accept(topic, raw)``: whether a recorded sample is signed by a sender allowed on its topic."""

    def __init__(self, roster: Roster) -> None:
        self.roster = roster
        self.sink = _Counts()
        self.guards: dict[str, tuple[Guard, type]] = {}

    def _guard(self, topic: str) -> tuple[Guard, type] | None:
        g = self.guards.get(topic)
        if g is None:
            cls = AgentState if _STATE.match(topic) else _TYPES.get(topic)
            if cls is None:
                return None
            # latched=True: no age check (a bag's stamps are as old as the recording)
            g = self.guards[topic] = (Guard(topic, self.roster, self.sink, latched=True, max_future=1e9), cls)
        return g

    def accept(self, topic: str, raw: bytes) -> bool:
        g = self._guard(topic)
        if g is None:
            return True
        guard, cls = g
        return guard.admit(deserialize_message(raw, cls), bytes(raw))


def recorded_alarms(bag: Any) -> tuple[dict, dict, dict]:
    """(latest Alarm per key, first log time per key [s], earliest stamp per key: when the
    receiver raised it [s]) of an open bag's ``/formation/alarms``."""
    alarms: dict = {}
    first: dict = {}
    raised: dict = {}
    if names.ALARMS not in bag.topics:
        return alarms, first, raised
    for _, ts, raw in bag.messages([names.ALARMS]):
        m = deserialize_message(raw, Alarm)
        key = (m.receiver, m.topic, m.sender, int(m.reason))
        alarms[key] = m
        first.setdefault(key, ts * 1e-9)
        stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
        raised[key] = min(raised.get(key, stamp), stamp)
    return alarms, first, raised
