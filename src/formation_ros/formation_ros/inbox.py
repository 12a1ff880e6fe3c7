"""Per-step message inboxes: what a lockstep node has received for each step, de-duplicated.

Publishers re-send their current sample while a step is pending (so a dropped message never
stalls the swarm); an inbox keeps the first copy per (step, source) and forgets steps that are
done. In real-time mode the same class keeps the freshest sample per source with its arrival
time, so stale neighbours can be aged out.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable
from dataclasses import dataclass, field
from typing import Any


@dataclass
class StepInbox:
    """``step -> source -> item`` for lockstep, plus the latest item per source for real time."""

    by_step: dict[int, dict[Hashable, Any]] = field(default_factory=dict)
    latest: dict[Hashable, tuple[int, float, Any]] = field(default_factory=dict)  # source -> (step, arrival, item)
    duplicates: int = 0

    def put(self, step: int, source: Hashable, item: Any, arrival: float) -> bool:
        """Store ``item``; False when it is a duplicate of one already held for that step."""
        bucket = self.by_step.setdefault(step, {})
        if source in bucket:
            self.duplicates += 1
            prev = self.latest.get(source)
            if prev is not None and prev[0] == step:  # a re-send: the source is alive, keep it fresh
                self.latest[source] = (step, arrival, prev[2])
            return False
        bucket[source] = item
        prev = self.latest.get(source)
        if prev is None or step >= prev[0]:
            self.latest[source] = (step, arrival, item)
        return True

    def get(self, step: int, source: Hashable) -> Any | None:
        return self.by_step.get(step, {}).get(source)

    def have_all(self, step: int, sources: Iterable[Hashable]) -> bool:
        bucket = self.by_step.get(step, {})
        return all(s in bucket for s in sources)

    def missing(self, step: int, sources: Iterable[Hashable]) -> list[Hashable]:
        bucket = self.by_step.get(step, {})
        return [s for s in sources if s not in bucket]

    def at(self, step: int) -> dict[Hashable, Any]:
        return self.by_step.get(step, {})

    def forget_before(self, step: int) -> None:
        for old in [k for k in self.by_step if k < step]:
            del self.by_step[old]

    def fresh(self, now: float, max_age: float) -> dict[Hashable, Any]:
        """Latest item of every source that arrived within ``max_age`` of ``now``."""
        return {s: item for s, (_, arrival, item) in self.latest.items() if now - arrival <= max_age}

    def drop_source(self, source: Hashable) -> None:
        self.latest.pop(source, None)
        for bucket in self.by_step.values():
            bucket.pop(source, None)
