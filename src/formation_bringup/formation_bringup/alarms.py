"""The security part of a flight report, from the swarm's alarms (``formation_msgs/Alarm``).

Shared by the launcher's monitor (alarms heard live on ``/formation/alarms``) and ``formation
analyze`` (alarms recorded in a bag, whose signed samples it also verifies with the roster the
launcher stored in the bag), so both write the same ``metrics.json`` keys.
"""

from __future__ import annotations

from typing import Any

from formation_ros.auth import REASON_NAMES

AlarmKey = tuple[str, str, str, int]  # (receiver, topic, sender, reason)


def alarm_report(
    authentication: str,
    alarms: dict[AlarmKey, Any],
    first_heard: dict[AlarmKey, float],
    own: dict[str, int],
    first_raised: dict[AlarmKey, float] | None = None,
) -> dict:
    """``authentication`` ("ed25519" / "insecure"); ``refused_messages``: per topic and claimed
    sender, the largest count any receiver reported (every receiver of a topic refuses the same
    forged stream); ``refused_by_monitor``: the reporter's own refusals; ``alarms``: one entry
    per receiver, topic, sender and reason (the latest Alarm message of each), with the wall
    time the reporter first heard it (``first_heard_wall``) and the receiver's wall time in the
    stamp of the first one (``first_raised_wall``: when the receiver raised it) [s]."""
    raised = first_raised or {}
    per_stream: dict[str, int] = {}
    for (_, topic, sender, _), m in alarms.items():
        key = f"{topic} {sender or '(unsigned)'}"
        per_stream[key] = max(per_stream.get(key, 0), int(m.count))
    return {
        "authentication": authentication,
        "refused_messages": per_stream,
        "refused_by_monitor": dict(own),
        "alarms": [
            {
                "receiver": r,
                "topic": t,
                "sender": s,
                "reason": REASON_NAMES.get(reason, str(reason)),
                "count": int(m.count),
                "publisher_gid": m.publisher_gid,
                "detail": m.detail,
                "first_heard_wall": first_heard.get((r, t, s, reason)),
                "first_raised_wall": raised.get((r, t, s, reason)),
            }
            for (r, t, s, reason), m in sorted(alarms.items())
        ],
    }
