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
