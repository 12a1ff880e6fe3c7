"""Plausibility checks of validly signed samples (formation_ros.plausibility): a genuine track
at the flight limits passes, a forged jump, speed, acceleration, step or clock does not."""

from __future__ import annotations

from formation_ros.plausibility import ClockPlausibility, StatePlausibility

from formation_msgs.msg import AgentState, VirtualLeaderState


def state(agent_id: int, t: float, x: float, vx: float = 80.0, ax: float = 0.0, step: int = 0) -> AgentState:
    m = AgentState()
    m.agent_id, m.step = agent_id, step
    m.header.stamp.sec, m.header.stamp.nanosec = int(t), round((t - int(t)) * 1e9)
    m.position.x, m.velocity.x, m.acceleration.x = x, vx, ax
    return m


def test_a_track_at_v_max_passes_and_a_30m_jump_does_not() -> None:
    check = StatePlausibility(v_max=80.0, u_max=20.0)
    for k in range(20):  # 80 m/s for 2 s, 0.1 s steps: 8 m per step
        assert check(state(3, 0.1 * k, 8.0 * k, step=k), 0) is None
    assert check(state(3, 1.9, 8.0 * 19), 0) is None  # the same step re-sent
    why = check(state(3, 2.0, 8.0 * 20 + 30.0), 0)
    assert why is not None and "moved" in why
    assert check(state(3, 2.0, 8.0 * 20), 0) is None  # the genuine sample still passes after it


def test_speed_and_acceleration_beyond_the_limits_are_refused() -> None:
    check = StatePlausibility(v_max=80.0, u_max=20.0)
    assert "speed" in check(state(1, 0.0, 0.0, vx=200.0), 0)
    assert "acceleration" in check(state(1, 0.0, 0.0, ax=60.0), 0)
    assert check(state(1, 0.0, 0.0, vx=80.0, ax=20.0), 0) is None


def test_lockstep_step_more_than_one_ahead_is_refused() -> None:
    check = StatePlausibility(v_max=80.0, u_max=20.0, current_step=lambda: 10)
    assert check(state(2, 1.1, 0.0, step=11), 0) is None
    assert "ahead" in check(state(4, 1.2, 0.0, step=12), 0)


def test_virtual_leader_clock_may_not_run_ahead_of_time() -> None:
    check = ClockPlausibility()

    def vl(t: float, tau: float) -> VirtualLeaderState:
        m = VirtualLeaderState()
        m.header.stamp.sec, m.header.stamp.nanosec = int(t), round((t - int(t)) * 1e9)
        m.maneuver_time = tau
        return m

    assert check(vl(1.0, 1.0), 0) is None
    assert check(vl(1.1, 1.05), 0) is None  # slowed down (speed scale 0.5)
    assert check(vl(1.1, 1.05), 0) is None  # re-sent
    why = check(vl(1.2, 6.15), 0)  # +5 s
    assert why is not None and "ahead" in why
    assert check(vl(1.2, 1.15), 0) is None
