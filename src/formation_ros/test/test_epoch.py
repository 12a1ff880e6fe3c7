"""formation_ros.epoch: replica terms and the newest-term gate."""

from __future__ import annotations

import pytest
from formation_core.errors import FormationError
from formation_ros.epoch import FIRST_SAMPLE_TAKEOVER, EpochGate, ReplicaNode, next_epoch, takeover_rank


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


class _Logger:
    def __init__(self) -> None:
        self.lines: list[tuple[str, float]] = []

    def warning(self, line: str, throttle_duration_sec: float = 0.0) -> None:
        self.lines.append((line, throttle_duration_sec))


class _Replica(ReplicaNode):
    """ReplicaNode on a stand-in for rclpy's Node (only get_logger is used)."""

    def __init__(self) -> None:
        self.logger = _Logger()

    def get_logger(self) -> _Logger:
        return self.logger


def test_replica_node_ranks_takes_over_in_its_own_turn_and_term() -> None:
    node = _Replica()
    node.init_replica(3, 2, 1.0)
    assert not node.active and node.epoch == 0 and node.role == "standby"
    assert node.replica_banner() == "replica 2 of 3 (standby)"
    # active rank 0 (term 0): rank 2 waits two timeouts, as takeover_rank says
    assert not node.takeover_due(0, 1.9) and node.takeover_due(0, 2.0)
    # before the active's first sample each turn lasts at least FIRST_SAMPLE_TAKEOVER
    quick = _Replica()
    quick.init_replica(3, 1, 0.3)
    assert quick.takeover_due(-1, 0.3) and not quick.takeover_due(-1, 0.3, first_sample=True)
    assert not quick.takeover_due(-1, FIRST_SAMPLE_TAKEOVER - 0.01, first_sample=True)
    assert quick.takeover_due(-1, FIRST_SAMPLE_TAKEOVER, first_sample=True)
    # the later rank waits its turns of it; a longer timeout stands
    assert not node.takeover_due(-1, 2 * FIRST_SAMPLE_TAKEOVER - 0.01, first_sample=True)
    assert node.takeover_due(-1, 2 * FIRST_SAMPLE_TAKEOVER, first_sample=True)
    slow = _Replica()
    slow.init_replica(2, 1, 2.0)
    assert not slow.takeover_due(-1, 1.9, first_sample=True) and slow.takeover_due(-1, 2.0, first_sample=True)
    assert node.become_active(4) == next_epoch(4, 3, 2) == 5 and node.active and node.role == "active"
    gate = node.epoch_gate("/formation/affine")
    assert gate.accept(5) and not gate.accept(3)
    assert node.logger.lines and "term 3, older than the current term 5" in node.logger.lines[0][0]
    single = _Replica()
    single.init_replica(1, 0, 1.0)
    assert single.active and single.replica_banner() == ""
    with pytest.raises(FormationError, match="parameter replica: 2 must be below replicas"):
        _Replica().init_replica(2, 2, 1.0)
