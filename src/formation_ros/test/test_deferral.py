"""formation_ros.auth.Deferral: a standby's inputs held undecoded, handed on at a takeover."""

from __future__ import annotations

import time

from formation_ros.auth import Deferral


def test_held_messages_keep_only_the_newest_per_publisher_and_reach_their_handler_at_release() -> None:
    seen: list[tuple[bytes, float]] = []
    d = Deferral(deferring=True)

    def handle(wire: bytes, info: object) -> None:
        seen.append((wire, d.arrival_time()))

    d.hold(("/uav1/state", "a"), handle, b"old-1", None)
    d.hold(("/uav2/state", "b"), handle, b"only-2", None)
    t_before_newest = time.monotonic()
    d.hold(("/uav1/state", "a"), handle, b"new-1", None)  # replaces old-1: nothing decoded for it
    assert seen == [] and d.held_total == 3
    time.sleep(0.01)
    released_at = time.monotonic()
    assert d.release() == 2 and not d.deferring
    # oldest arrival first; each with its own arrival time, not the release's
    assert [w for w, _ in seen] == [b"only-2", b"new-1"]
    assert seen[0][1] <= t_before_newest <= seen[1][1] < released_at
    assert d.release() == 0  # nothing held twice
    now = time.monotonic()
    assert d.arrival_time() >= now  # outside a release: now


def test_hold_again_drops_what_was_held_and_defers_anew() -> None:
    seen: list[bytes] = []
    d = Deferral(deferring=True)
    d.hold(("/t", ""), lambda w, i: seen.append(w), b"x", None)
    d.hold_again()
    assert d.deferring and d.release() == 0 and seen == []
