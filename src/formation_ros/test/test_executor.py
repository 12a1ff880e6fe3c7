"""formation_ros.executor: the choice of executor, the callbacks it is given, the signal handlers it leaves."""

from __future__ import annotations

import os
import signal

import pytest
from rclpy.executors import SingleThreadedExecutor

from formation_ros import executor as ex


def test_the_variable_chooses_the_executor_and_a_bad_value_is_named(monkeypatch):
    monkeypatch.setenv(ex.EXECUTOR_ENV, "single")
    assert ex.executor_kind() == "single"
    monkeypatch.setenv(ex.EXECUTOR_ENV, "Events")
    assert ex.executor_kind() == ("events" if ex._events_class() is not None else "single")
    monkeypatch.setenv(ex.EXECUTOR_ENV, "multi")
    with pytest.raises(ValueError, match="FORMATION_EXECUTOR='multi': expected one of events, single"):
        ex.executor_kind()


def test_under_the_events_executor_a_two_argument_callback_is_given_as_one_passing_no_info(monkeypatch):
    got = []

    def with_info(msg, info):
        got.append((msg, info))

    def message_only(msg):
        got.append(msg)

    monkeypatch.setenv(ex.EXECUTOR_ENV, "single")
    assert ex.registered(with_info) is with_info
    monkeypatch.setenv(ex.EXECUTOR_ENV, "events")
    if ex._events_class() is None:
        pytest.skip("this rclpy has no EventsExecutor")
    assert ex.registered(message_only) is message_only
    wrapped = ex.registered(with_info)
    assert not ex.takes_info(wrapped)
    wrapped("m")
    assert got == [("m", None)]


def test_takes_info_counts_required_positional_parameters():
    assert ex.takes_info(lambda m, i: None)
    assert not ex.takes_info(lambda m, i=None: None)
    assert not ex.takes_info(lambda m: None)
    assert not ex.takes_info(print)  # no signature: treated as message-only


def test_the_events_executor_leaves_the_signal_handlers_it_found():
    """The EventsExecutor installs an asio SIGINT/SIGTERM handler that shuts the context down;
    the stack's handler (a stop request, formation_ros.run) must stay in force."""
    import rclpy

    if ex._events_class() is None:
        pytest.skip("this rclpy has no EventsExecutor")

    seen = []

    def mine(signum, frame):
        seen.append(signum)

    before = {sig: signal.signal(sig, mine) for sig in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init()
    try:
        executor = ex.make_executor("events")
        assert not isinstance(executor, SingleThreadedExecutor)
        assert signal.getsignal(signal.SIGINT) is mine and signal.getsignal(signal.SIGTERM) is mine
        os.kill(os.getpid(), signal.SIGINT)  # asio's handler would shut the context down at it
        executor.spin_once(timeout_sec=0.05)
        assert seen == [signal.SIGINT] and rclpy.ok()
        executor.shutdown()
        assert isinstance(ex.make_executor("single"), SingleThreadedExecutor)
    finally:
        rclpy.try_shutdown()
        for sig, handler in before.items():
            signal.signal(sig, handler)
