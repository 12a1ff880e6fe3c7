"""StepInbox: de-duplication by step, freshness of re-sending sources."""

from __future__ import annotations

from formation_ros.inbox import StepInbox


def test_first_copy_per_step_wins_and_duplicates_are_counted() -> None:
    box = StepInbox()
    assert box.put(3, "a", "first", 0.0)
    assert not box.put(3, "a", "second", 0.1)
    assert box.get(3, "a") == "first" and box.duplicates == 1
    assert box.have_all(3, ["a"]) and box.missing(3, ["a", "b"]) == ["b"]
    box.forget_before(4)
    assert box.get(3, "a") is None


def test_a_source_that_keeps_resending_stays_fresh() -> None:
    box = StepInbox()
    box.put(0, "a", "s0", arrival=0.0)
    box.put(0, "b", "s0", arrival=0.0)
    box.put(0, "a", "s0 again", arrival=5.0)  # a re-send while waiting for the first step
    fresh = box.fresh(now=5.5, max_age=1.0)
    assert set(fresh) == {"a"} and fresh["a"] == "s0"
    box.put(1, "b", "s1", arrival=5.4)
    assert set(box.fresh(now=5.5, max_age=1.0)) == {"a", "b"}
