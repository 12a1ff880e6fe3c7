"""FlightLog: a distributed run's messages aligned on the virtual leader's steps.

Oracle: agents flying straight lines at constant velocity, so the exact position at any time
is known in closed form; the log must reproduce it from samples stamped at other times, hold
a late starter instead of losing it, and lose only an agent whose states end.
"""

from __future__ import annotations

import numpy as np
from formation_ros.convert import AffineMsgSample, AgentSample, NominalPlan, VirtualLeaderMsgSample
from formation_ros.flight_log import FlightLog

DT = 0.1
NOMINAL = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
VELOCITY = np.array([30.0, 5.0])


def _log(realtime: bool, steps: int) -> FlightLog:
    log = FlightLog(realtime=realtime)
    log.add_plan(
        NominalPlan(
            scenario="lines",
            method="proposed",
            agent_ids=[1, 2, 3],
            nominal=NOMINAL,
            edges=[(0, 1), (1, 2), (0, 2)],
            leaders=[0, 1, 2],
            stress=np.zeros((3, 3)),
            agent_radius=1.0,
            tracking_tolerance=5.0,
            dt=DT,
        )
    )
    eye, zero = np.eye(2), np.zeros(2)
    for k in range(steps):
        t = k * DT
        log.add_virtual_leader(VirtualLeaderMsgSample(k, t, t, 1.0, VELOCITY * t, VELOCITY, zero))
        log.add_affine(AffineMsgSample(k, t, t, 1.0, eye, VELOCITY * t, 0 * eye, VELOCITY, 0 * eye, zero))
    return log


def _exact(agent: int, t: float) -> np.ndarray:
    return NOMINAL[agent] + VELOCITY * t


def _state(agent: int, step: int, t: float) -> AgentSample:
    return AgentSample(agent + 1, 1, AgentState_OK, step, t, _exact(agent, t), VELOCITY.copy(), np.zeros(2), 0.0)


AgentState_OK = 0


def test_real_time_states_are_interpolated_to_the_virtual_leaders_steps() -> None:
    log = _log(realtime=True, steps=30)
    rng = np.random.default_rng(3)
    for agent in range(3):
        # Each agent ticks on its own clock, offset from the leader's by up to a period.
        offset = rng.uniform(0.0, DT)
        for j in range(-1, 31):
            log.add_state(_state(agent, j, j * DT + offset))
    record = log.record()
    assert record.p.shape == (30, 3, 2)
    for k, t in enumerate(record.t):
        for agent in range(3):
            np.testing.assert_allclose(record.p[k, agent], _exact(agent, t), atol=1e-9)
    assert not record.crashed.any()


def test_real_time_late_starter_is_held_not_lost_and_a_gap_is_bridged() -> None:
    log = _log(realtime=True, steps=40)
    for agent in range(3):
        first = 5 if agent == 2 else 0  # uav3's process came up half a second late
        for j in range(first, 41):
            if agent == 1 and 12 <= j <= 16:
                continue  # uav2: 0.5 s of states lost on the link
            log.add_state(_state(agent, j, j * DT))
    record = log.record()
    assert not record.crashed.any(), "a late start or a short gap is not a loss"
    np.testing.assert_allclose(record.p[:5, 2], np.repeat(_exact(2, 0.5)[None], 5, axis=0))
    np.testing.assert_allclose(record.p[14, 1], _exact(1, 1.4), atol=1e-9)  # inside the gap


def test_real_time_agent_whose_states_end_is_lost_from_then_on() -> None:
    log = _log(realtime=True, steps=40)
    for agent in range(3):
        last = 20 if agent == 0 else 41  # uav1 killed after t = 2.0 s
        for j in range(0, last + 1):
            log.add_state(_state(agent, j, j * DT))
    record = log.record()
    # Bridged for FlightLog.extrapolate (1 s) past its newest state, then lost for good.
    assert not record.crashed[: 20 + 10, 0].any()
    assert record.crashed[32:, 0].all()
    assert not record.crashed[:, 1:].any()


def test_lockstep_aligns_states_by_step() -> None:
    log = _log(realtime=False, steps=10)
    for agent in range(3):
        for k in range(11):
            log.add_state(_state(agent, k, k * DT))
    record = log.record()
    for k in range(10):
        np.testing.assert_array_equal(record.p[k], np.array([_exact(a, k * DT) for a in range(3)]))
