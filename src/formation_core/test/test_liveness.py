"""formation_core.liveness: when the planner declares agents lost and plans them back in."""

from __future__ import annotations

import numpy as np
import pytest
from formation_core.liveness import SilenceWatch


def _alive(n: int, dead: tuple[int, ...] = ()) -> np.ndarray:
    alive = np.ones(n, dtype=bool)
    alive[list(dead)] = False
    return alive


def test_an_agent_unheard_and_unlisted_past_the_timeout_is_lost() -> None:
    watch = SilenceWatch(3, timeout=1.0)
    heard = {0: 0.0, 1: 0.0, 2: 0.0}
    for k in range(1, 12):  # the watch runs at 10 Hz; agent 1 stops at t = 0
        now = 0.1 * k
        heard[0] = heard[2] = now
        silent, back = watch.check(now, heard, {0, 2}, _alive(3))
        if silent:
            break
    assert silent == [1] and back == []
    assert now == pytest.approx(1.1)  # first run with more than 1 s of silence


def test_a_listed_agent_is_never_lost_and_a_never_heard_one_counts_from_the_first_run() -> None:
    watch = SilenceWatch(2, timeout=1.0)
    assert watch.check(10.0, {}, {0}, _alive(2)) == ([], [])
    assert watch.check(10.5, {}, {0}, _alive(2)) == ([], [])
    assert watch.check(10.9, {}, {0}, _alive(2)) == ([], [])
    assert watch.check(11.3, {}, {0}, _alive(2)) == ([1], [])


def test_a_stalled_watch_judges_nobody_on_the_round_it_wakes_up() -> None:
    watch = SilenceWatch(3, timeout=1.0)
    watch.check(0.0, {0: 0.0, 1: 0.0, 2: 0.0}, {0, 1, 2}, _alive(3))
    # The process slept 1.5 s; the states that arrived meanwhile are still queued.
    assert watch.check(1.5, {0: 0.0, 1: 0.0, 2: 0.0}, set(), _alive(3)) == ([], [])
    # Next round, 0.1 s later, the queue has drained except for agent 2, which is truly silent.
    assert watch.check(1.6, {0: 1.55, 1: 1.58, 2: 0.0}, {0, 1}, _alive(3)) == ([2], [])


def test_a_silent_agent_heard_again_is_back_unless_it_crashed() -> None:
    watch = SilenceWatch(3, timeout=1.0)
    watch.crashed[2] = True
    silent, back = watch.check(5.0, {0: 5.0, 1: 5.0, 2: 5.0}, {0, 1, 2}, _alive(3, dead=(1, 2)))
    assert silent == [] and back == [1]


def test_the_timeout_must_be_positive() -> None:
    with pytest.raises(ValueError, match="timeout"):
        SilenceWatch(3, timeout=0.0)
