"""formation_ros.epoch: replica terms and the newest-term gate."""

from __future__ import annotations

import pytest
from formation_ros.epoch import EpochGate, next_epoch, takeover_rank


@pytest.mark.parametrize("replicas", [1, 2, 3, 5])
def test_next_epoch_is_the_smallest_term_of_the_rank_above_every_term_heard(replicas: int) -> None:
    for heard in range(-1, 12):
        for rank in range(replicas):
            got = next_epoch(heard, replicas, rank)
            brute = min(e for e in range(heard + 1, heard + 2 + replicas) if e % replicas == rank)
            assert got == brute, (heard, rank)


def test_two_ranks_taking_over_at_once_never_share_a_term() -> None:
    assert next_epoch(0, 3, 1) != next_epoch(0, 3, 2)


def test_next_epoch_refuses_a_rank_outside_the_replicas() -> None:
    with pytest.raises(ValueError, match="rank"):
        next_epoch(0, 2, 2)


def test_gate_keeps_the_newest_term_and_refuses_older_ones_with_a_line_each() -> None:
    lines: list[str] = []
    gate = EpochGate("/formation/virtual_leader", lines.append)
    assert [gate.accept(e) for e in (0, 0, 3, 1, 3, 0, 4)] == [True, True, True, False, True, False, True]
    assert gate.newest == 4 and gate.stale == 2
    assert len(lines) == 2 and "term 1, older than the current term 3" in lines[0]


@pytest.mark.parametrize("replicas", [2, 3, 4])
def test_takeover_rank_orders_the_standbys_after_the_active_and_gives_each_its_own_wait(replicas: int) -> None:
    for heard in range(0, 9):
        active = heard % replicas
        waits = [takeover_rank(heard, replicas, r) for r in range(replicas)]
        standbys = [r for r in range(replicas) if r != active]
        assert sorted(waits[r] for r in standbys) == list(range(1, replicas)), (heard, waits)
        assert waits[(active + 1) % replicas] == 1
