"""Replica terms (epochs): accept only the newest term heard on a topic (no split brain between ground replicas).

``formation launch --replicas N`` runs N planners and N virtual leaders; one of each is active.
What they publish on ``/formation/virtual_leader`` and ``/formation/affine`` carries an ``epoch``
(the term of the replica that published it). A replica that takes over publishes in a term above
every term it heard (:func:`next_epoch`); each replica's terms are distinct (``term = m N + rank``),
so two standbys that take over at once never share a term and the higher one wins. Receivers
(agents, the other replicas, the launcher's monitor) keep an :class:`EpochGate` per topic and
drop a message of an older term: a stale active that comes back (paused, partitioned) is ignored
and logged, and agents need no configuration change when a replica dies.
"""

from __future__ import annotations

from collections.abc import Callable

from formation_core.errors import FormationError


def next_epoch(newest_heard: int, replicas: int, rank: int) -> int:
    """The term a replica of rank ``rank`` (of ``replicas``) takes over in: the smallest
    ``m replicas + rank`` above ``newest_heard``."""
    if not 0 <= rank < replicas:
        raise ValueError(f"rank: {rank} is not in 0..{replicas - 1}")
    first = max(newest_heard, -1) + 1
    return first + (rank - first) % replicas


def takeover_rank(newest_heard: int, replicas: int, rank: int) -> int:
    """How many ``takeover_timeout`` periods the replica of rank ``rank`` waits for a silent active
    before it takes over: 1 for the next rank after the active's (``newest_heard mod replicas``),
    2 for the one after, ...: one replica takes over at a time, whichever rank was active."""
    if not 0 <= rank < replicas:
        raise ValueError(f"rank: {rank} is not in 0..{replicas - 1}")
    active = max(newest_heard, 0) % replicas
    return 1 + (rank - active - 1) % replicas


class EpochGate:
    """The newest term heard on one topic; :meth:`accept` refuses older ones.

    ``warn`` (e.g. a throttled logger call) gets one line per refused message: the topic, the
    stale term and the current one; ``stale`` counts them."""

    def __init__(self, topic: str, warn: Callable[[str], None] | None = None) -> None:
        self.topic = topic
        self.newest = -1
        self.stale = 0
        self._warn = warn

    def accept(self, epoch: int) -> bool:
        """True for a message of the newest term so far (or a newer one, which becomes it)."""
        epoch = int(epoch)
        if epoch >= self.newest:
            self.newest = epoch
            return True
        self.stale += 1
        if self._warn is not None:
            self._warn(
                f"{self.topic}: ignored a message of replica term {epoch}, older than the current term "
                f"{self.newest} ({self.stale} so far): a stale replica"
            )
        return False


#: A standby's shortest turn before the active's first sample [s]. Its silence is then counted
#: from when the standby could itself have started, which it judges by what it has heard, not
#: by what the active has: the active starts at its own next tick, once its own readiness
#: (its subscriptions matched, every agent heard OK) holds. With the real-time timeout (0.3 s)
#: a healthy active was replaced before its first sample in 5 of 18 quiet-machine flights
#: (2026-12-22, docs/reliability.md, "Real-time acceptance"); with this floor in 1 of 12, the
#: active starting 5 ms after the 1.5 s: its readiness can lag the standby's by more (the
#: active also waits for the standby's own subscription to match, which the standby does not
#: count). A dead active now costs the flight's start this much more, nothing in flight.
FIRST_SAMPLE_TAKEOVER = 1.5


class ReplicaNode:
    """What a replicated ground node (planner, virtual leader) adds to its :class:`rclpy.node.Node`:
    its rank among ``replicas``, whether it is active, the term it publishes in, the stale-term
    warning of its :class:`EpochGate` s and the takeover test. A mixin: ``class
    VirtualLeaderNode(ReplicaNode, Node)``; the node calls :meth:`init_replica` from its
    constructor, after declaring its parameters."""

    replicas: int
    replica: int
    takeover_timeout: float
    active: bool
    epoch: int

    def init_replica(self, replicas: int, replica: int, takeover_timeout: float) -> None:
        """Rank ``replica`` of ``replicas`` (rank 0 starts active, in term 0); a rank out of range
        is refused naming the parameter (FormationError)."""
        if not 0 <= replica < replicas:
            raise FormationError(f"parameter replica: {replica} must be below replicas ({replicas})")
        self.replicas, self.replica, self.takeover_timeout = replicas, replica, takeover_timeout
        self.active = replica == 0
        self.epoch = 0

    @property
    def role(self) -> str:
        return "active" if self.active else "standby"

    def replica_banner(self) -> str:
        """``replica r of N (active)`` for the start-up line; empty for a single node."""
        return "" if self.replicas == 1 else f"replica {self.replica} of {self.replicas} ({self.role})"

    def epoch_gate(self, topic: str) -> EpochGate:
        """An :class:`EpochGate` for ``topic`` that warns through this node's logger (throttled)."""
        return EpochGate(topic, self._warn_stale)

    def _warn_stale(self, line: str) -> None:
        self.get_logger().warning(line, throttle_duration_sec=2.0)  # type: ignore[attr-defined]

    def takeover_due(self, newest_heard: int, silent: float, first_sample: bool = False) -> bool:
        """Standby: has the active (of term ``newest_heard``) been silent ``silent`` seconds long
        enough for this replica's turn (:func:`takeover_rank` x ``takeover_timeout``)?

        ``first_sample``: the silence is the wait for the active's very first sample, counted
        from when this replica could itself have started; each turn then lasts at least
        :data:`FIRST_SAMPLE_TAKEOVER` (see there)."""
        turn = max(self.takeover_timeout, FIRST_SAMPLE_TAKEOVER) if first_sample else self.takeover_timeout
        return silent >= takeover_rank(newest_heard, self.replicas, self.replica) * turn

    def become_active(self, newest_heard: int) -> int:
        """Take over in the next term of this rank above ``newest_heard`` (:func:`next_epoch`)."""
        self.active = True
        self.epoch = next_epoch(newest_heard, self.replicas, self.replica)
        return self.epoch
