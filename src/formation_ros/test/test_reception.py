"""formation_ros.reception: a message's age from the middleware's reception time."""

from __future__ import annotations

import time

import pytest
from formation_ros.reception import received_monotonic, with_reception


def test_a_message_received_200_ms_before_its_callback_is_dated_200_ms_back() -> None:
    info = {"received_timestamp": time.time_ns() - 200_000_000, "source_timestamp": 0}
    now = time.monotonic()
    assert received_monotonic(info, now) == pytest.approx(now - 0.2, abs=0.01)


@pytest.mark.parametrize(
    "info",
    [None, {}, {"received_timestamp": 0}, {"received_timestamp": None}, {"received_timestamp": time.time_ns() + 5e9}],
)
def test_without_a_usable_reception_time_the_callback_time_is_used(info) -> None:
    assert received_monotonic(info, 123.0) == 123.0


def test_a_stamp_older_than_the_plausible_age_is_not_trusted() -> None:
    assert received_monotonic({"received_timestamp": time.time_ns() - 60_000_000_000}, 5.0) == 5.0


def test_the_wrapper_is_a_two_argument_callback_that_passes_the_reception_time() -> None:
    import inspect

    seen = []
    cb = with_reception(lambda msg, arrival: seen.append((msg, arrival)))
    inspect.signature(cb).bind(object(), object())  # what rclpy checks to pass the message info
    with pytest.raises(TypeError):
        inspect.signature(cb).bind(object())
    cb("m", {"received_timestamp": time.time_ns() - 50_000_000})
    assert seen[0][0] == "m" and time.monotonic() - seen[0][1] == pytest.approx(0.05, abs=0.02)
