"""QoS profiles of the formation stack, each chosen on purpose (docs/architecture.md, "QoS").

* ``LATCHED`` — configuration (nominal formation, stress, obstacles, markers): reliable +
  transient-local, depth 1, so a node that starts late or restarts gets the current value
  at once, as ROS 1 latched topics did.
* ``STREAM`` — per-step data published by agents, the virtual leader and the planner:
  reliable, transient-local, keep-last 100. Reliable so that lockstep runs lose no step on
  loopback; transient-local with a 100-step history so that a subscriber matched a little late
  (discovery of ten processes takes seconds) still gets the first steps — the launcher's
  recorder needs every step. A lockstep run nevertheless never *waits* on one message:
  publishers re-send the current sample while a step is pending and receivers de-duplicate by
  step number, so a message dropped on a lossy link only costs one resend period.
* ``STREAM_OBSERVED`` — what the launcher's monitor reads the stream topics with: ``STREAM``
  with a reader history of 1000. A keep-last reader's history holds every writer's samples,
  forged ones included, until its callback takes them, and a signature is checked only then:
  a monitor busy refusing a flood of forgeries (hundreds a second on one topic) fell more than
  100 samples behind on a loaded machine and lost genuine steps from its record. 1000 samples
  of every topic cost a few MB.
* ``STREAM_RECEIVED`` — what lockstep subscribers of the stream topics read with: ``STREAM``
  with a reader history of 1000. The topics are keyless, so a reader's one history holds every
  writer's samples: a rogue flooding ``/uav4/state`` at 2 kHz pushed genuine
  samples out of a 100-deep history whenever the receiver was not scheduled for 50 ms, common on
  the loaded two-core machine; 1000 is half a second of such a flood (the receivers drain the
  history in one callback, formation_ros.auth.DRAIN, so it empties whenever they run). The
  writers keep ``STREAM``'s 100: the depth of what a late joiner gets.
* ``STREAM_FRESHEST`` — what real-time subscribers use for the same topics: best effort,
  keep-last 1. Compatible with the reliable publishers; on a lossy radio link the freshest
  sample wins and a stale retransmission is never waited for.
* ``AGGREGATE_FRESHEST`` — what real-time subscribers of ``/formation/agent_states`` use (one
  message per agent host and tick, the host's K states): best effort and volatile like
  ``STREAM_FRESHEST``, but keep-last 10, not 1 — every host publishes on the one topic, so a
  depth of 1 would let one host's message overwrite another's of the same tick before the
  callback takes it; 10 covers ten hosts per tick (a backlog is still bounded to about one
  period). The hosts publish it with ``STREAM``, as the per-agent states.
* ``CLOCK`` — ``/clock`` in lockstep mode: reliable keep-last 1 (each tick supersedes the
  last; a best-effort subscriber such as rclpy's TimeSource still matches).
* ``ALARMS`` — ``/formation/alarms`` (formation_ros.auth): reliable, transient-local, keep-last
  100, so the launcher's monitor and a recorder that match late still get the first alarms of
  an attack; alarms are rate-limited per topic, sender and reason, so 100 is minutes of them.
  Every node of a secure swarm creates its alarm publisher when it starts, not at its first
  alarm: a writer created mid-attack took seconds of discovery to match the monitor.
* ``ALARMS_OBSERVED`` — what the launcher's monitor reads ``/formation/alarms`` with: ``ALARMS``
  with a reader history of 10000. The reader's history is shared by every node's writer: in the
  attack suite twenty receivers raised nine kinds at 2 Hz each (360 alarms a second), so a
  monitor one second behind on a loaded machine lost the first alarms from a 100-deep history
  and reported attacks seconds late.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

STREAM = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

STREAM_OBSERVED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

STREAM_RECEIVED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

STREAM_FRESHEST = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)

AGGREGATE_FRESHEST = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)

CLOCK = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

ALARMS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

ALARMS_OBSERVED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def stream_subscription(realtime: bool) -> QoSProfile:
    """QoS a subscriber of per-step data uses in the given time mode."""
    return STREAM_FRESHEST if realtime else STREAM_RECEIVED


def aggregate_subscription(realtime: bool) -> QoSProfile:
    """QoS a subscriber of ``/formation/agent_states`` uses in the given time mode."""
    return AGGREGATE_FRESHEST if realtime else STREAM
